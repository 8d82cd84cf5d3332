"""Shared CLI glue: the error boundary (ReplayError -> one line, exit 2) and logging to stderr."""

from __future__ import annotations

import functools
import json
import logging
import math
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

import typer

from replay.config import Clock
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


class _Once(logging.Filter):
    """Drop a line already printed: a recording opened twice warns twice about one problem."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: set[str] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        text = f"{record.levelno}:{record.getMessage()}"
        if text in self.seen:
            return False
        self.seen.add(text)
        return True


def setup_logging(verbose: bool = False) -> None:
    """Warnings (skipped topics, truncated recordings) go to stderr as single lines, once each.

    The ``replay`` logger does not propagate, so a handler another library puts on the root
    logger (Ray and Optuna do) cannot print each line a second time.
    """
    logger = logging.getLogger("replay")
    logger.setLevel(logging.DEBUG if verbose else logging.INFO)
    for h in list(logger.handlers):
        if getattr(h, "_replay_cli", False):
            logger.removeHandler(h)
    handler = logging.StreamHandler()
    handler.setFormatter(_OneLine())
    handler.setLevel(logging.DEBUG if verbose else logging.WARNING)
    handler.addFilter(_Once())
    handler._replay_cli = True  # type: ignore[attr-defined]
    logger.addHandler(handler)
    logger.propagate = False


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


RigOpt = Annotated[str | None, typer.Option(
    "--rig", help="Rig profile name (tiago-webcam) or rig TOML file; replaces the sensor "
    "geometry read from tf_static, tf and camera_info. Default: the recording's, the "
    "tiago-webcam profile for what it lacks.", show_default=False)]
ClockOpt = Annotated[Clock | None, typer.Option(
    "--clock", help="Stamp frames by the scan's header stamp (header) or the log time (log). "
    "Default: header (or frames.clock of --config).", show_default=False)]


def frame_overrides(rig: str | None, clock: Clock | None) -> list[str]:
    """``--rig`` and ``--clock`` as ``frames.rig`` / ``frames.clock`` config overrides."""
    out = []
    if rig is not None:
        out.append(f"frames.rig={json.dumps(rig)}")
    if clock is not None:
        out.append(f"frames.clock={json.dumps(clock.value)}")
    return out


#: Seconds given on the command line stay below this (about 31 years): beyond any recording.
MAX_SECONDS = 1e9


def check_number(flag: str, value: float | None, *, lo: float | None = None,
                 hi: float | None = None, lo_open: bool = False) -> None:
    """ConfigError unless ``value`` (when given) is finite and within [lo, hi] (lo open)."""
    if value is None:
        return
    bad = not math.isfinite(value)
    if not bad and lo is not None:
        bad = value <= lo if lo_open else value < lo
    if not bad and hi is not None:
        bad = value > hi
    if bad:
        limits = []
        if lo is not None:
            limits.append(f"{'>' if lo_open else '>='} {lo:g}")
        if hi is not None:
            limits.append(f"<= {hi:g}")
        want = "".join(f" {' and '.join(limits)}" if limits else "")
        raise ConfigError(f"{flag} {value:g}: expected a finite number{want}")


def check_window(start: float | None, end: float | None) -> None:
    """``--start`` / ``--end`` in seconds from the recording's start: finite, >= 0, ordered."""
    check_number("--start", start, lo=0.0, hi=MAX_SECONDS)
    check_number("--end", end, lo=0.0, hi=MAX_SECONDS, lo_open=True)
    if start is not None and end is not None and end <= start:
        raise ConfigError(f"--end {end:g} must be after --start {start:g}")
