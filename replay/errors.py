"""One error family, so the CLI can turn any bad input into one line and exit code 2."""

from __future__ import annotations

import re
from pathlib import Path

#: A one-element tuple repr as libraries format their errors: ``('Header could not be read',)``.
_TUPLE_REPR = re.compile(r"""\((['"])(.*?)\1,\)""")


class ReplayError(Exception):
    """Base of every error a user can cause with bad input.

    The message always names the file (when there is one) and the reason, on one line.
    """

    def __init__(self, reason: str, *, path: str | Path | None = None) -> None:
        self.reason = " ".join(str(reason).split())
        self.path = None if path is None else str(path)
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}" if self.path else self.reason


class SourceError(ReplayError):
    """A recording cannot be opened or read (missing, not a recording, corrupt)."""


class DecodeError(ReplayError):
    """A message cannot be turned into numbers (bad encoding, empty image)."""


class RoleError(ReplayError):
    """A topic role is missing or ambiguous."""


class ConfigError(ReplayError):
    """A config file, override or rig profile is malformed."""


class AnnotationError(ReplayError):
    """An annotation file is malformed, mismatched or cannot be saved."""


class ScenarioError(ReplayError):
    """A simulator scenario file is malformed."""


class OutputError(ReplayError):
    """A run folder or output file is missing or unreadable."""


def plain(err: BaseException) -> str:
    """An exception's text for a one-line message: whitespace folded, no tuple reprs."""
    text = " ".join(str(err).split()) or type(err).__name__
    return _TUPLE_REPR.sub(lambda m: m.group(2), text)
