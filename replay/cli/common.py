"""Shared CLI glue: the error boundary (ReplayError -> one line, exit 2) and logging to stderr."""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from typing import Any, TypeVar

import typer

from replay.errors import ReplayError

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
