"""Shared CLI glue: the error boundary (ReplayError -> one line, exit 2) and logging to stderr."""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from typing import Any, TypeVar

import typer

from replay.errors import ConfigError, ReplayError

F = TypeVar("F", bound=Callable[..., Any])

EXIT_BAD_INPUT = 2


def handle_errors(fn: F) -> F:
    """Wrap a typer command so bad input prints one line and exits 2, never a traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except ReplayError as err:
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(EXIT_BAD_INPUT) from None

    return wrapper  # type: ignore[return-value]


class _OneLine(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"{record.levelname.lower()}: {' '.join(record.getMessage().split())}"


def setup_logging(verbose: bool = False) -> None:
    """Warnings (skipped topics, truncated recordings) go to stderr as single lines."""
    logger = logging.getLogger("replay")
    logger.setLevel(logging.DEBUG if verbose else logging.INFO)
    for h in list(logger.handlers):
        if getattr(h, "_replay_cli", False):
            logger.removeHandler(h)
    handler = logging.StreamHandler()
    handler.setFormatter(_OneLine())
    handler.setLevel(logging.DEBUG if verbose else logging.WARNING)
    handler._replay_cli = True  # type: ignore[attr-defined]
    logger.addHandler(handler)


TOPIC_HELP = (
    "Override a topic role: ROLE=TOPIC, ROLE one of scan, image, camera_info, odom, tf, "
    "tf_static, truth_target, truth_others (repeatable); truth_target=TOPIC#ID also picks "
    "the person."
)


def topic_overrides(texts: list[str] | None) -> list[str]:
    """Turn ``--topic ROLE=TOPIC`` flags into ``frames.topics.ROLE=TOPIC`` config overrides."""
    import dataclasses

    from replay.config import TopicsConfig

    roles = [f.name for f in dataclasses.fields(TopicsConfig)]
    out = []
    for text in texts or []:
        role, sep, topic = text.partition("=")
        role = role.strip()
        if not sep or role not in roles or not topic.strip():
            raise ConfigError(f"--topic {text!r}: expected ROLE=TOPIC with ROLE one of "
                              f"{', '.join(roles)}")
        out.append(f'frames.topics.{role}="{topic.strip()}"')
    return out
