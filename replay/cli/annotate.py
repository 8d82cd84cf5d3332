"""``replay annotate add|list|remove|suggest``: the sidecar annotation file of a recording.

Times (``--at``, ``--until``) are seconds from the recording's start (its first message, as for
``replay run --start``), or absolute nanoseconds on the frame-stamp clock written ``<int>ns``
(or a bare integer of 16 digits or more), as the Rerun ``ros_time`` timeline shows them.
A malformed annotation file is reported (exit 2) and never overwritten; a file made for other
recording bytes is refused unless ``--force``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from replay.annotations import (
    AnnotationEvent,
    Kind,
    add_annotations,
    is_absolute_time,
    load_annotations,
    new_event,
    parse_time_ns,
    remove_annotation,
    sidecar_path,
)
from replay.cli.common import ClockOpt, RigOpt, frame_overrides, handle_errors
from replay.errors import ConfigError, OutputError, ReplayError

annotate_app = typer.Typer(help="Add, list, remove and suggest annotations of a recording.",
                           no_args_is_help=True)

RecordingArg = Annotated[Path, typer.Argument(help="The recording (bag file or bag folder).")]
ForceOpt = Annotated[bool, typer.Option(
    "--force", help="Write even if the file was made for other recording bytes.")]
ConfigOpt = Annotated[Path | None, typer.Option(
    "--config", help="TOML config (topics) for opening the recording.", show_default=False)]


def recording_span_ns(recording: Path, config: Path | None = None,
                      overrides: list[str] | None = None) -> tuple[int, int]:
    """The recording's first and last message times: ``open_frames(...).meta``.

    ``overrides``: ``--rig`` / ``--clock`` as config overrides (``frame_overrides``), so the
    recording opens as ``replay run`` opens it."""
    from replay.config import load_config
    from replay.frames import open_frames

    cfg = load_config(config, overrides or [])
    with open_frames(recording, cfg.frames) as stream:
        return int(stream.meta.start_ns), int(stream.meta.end_ns)


def recording_start_ns(recording: Path, config: Path | None = None,
                       overrides: list[str] | None = None) -> int:
    """The recording's first-message time: ``open_frames(...).meta.start_ns``."""
    return recording_span_ns(recording, config, overrides)[0]


#: Absolute times may stray this far outside the recording's log-time span (header stamps).
ABSOLUTE_SLACK_NS = 1_000_000_000


def check_tracker(name: str) -> None:
    """ConfigError unless ``name`` is ``*``, a registered tracker or a ``module:Class`` one."""
    import replay.trackers as trackers

    if name == "*" or ":" in name or name in trackers.names():
        return
    raise ConfigError(f"--tracker {name!r}: unknown tracker (known: "
                      f"{', '.join(trackers.names())}, or * for every tracker)")


def check_times(at: str, t_ns: int, t_end: int | None, span: tuple[int, int],
                absolute: bool) -> None:
    """ConfigError when an event lies outside the recording (or ends before it starts)."""
    start, end = span
    slack = ABSOLUTE_SLACK_NS if absolute else 0
    for flag, t in (("--at", t_ns), ("--until", t_end)):
        if t is not None and not start - slack <= t <= end + slack:
            shown = f"{t}ns" if absolute else f"{(t - start) / 1e9:g} s"
            raise ConfigError(f"{flag} {shown} is outside the recording (0 .. "
                              f"{(end - start) / 1e9:.3f} s)")
    if t_end is not None and t_end < t_ns:
        raise ConfigError(f"--until must not be before --at {at}")


def _row(ev: AnnotationEvent, start_ns: int | None) -> list[str]:
    def t(v: int | None) -> str:
        if v is None:
            return "-"
        return f"{(v - start_ns) / 1e9:.3f}" if start_ns is not None else f"{v}ns"

    return [ev.id, ev.tracker, str(ev.kind), t(ev.t_ns), t(ev.t_end_ns), ev.source, ev.note]


def _print_events(events: list[AnnotationEvent], start_ns: int | None) -> None:
    table = Table(show_edge=False, pad_edge=False)
    for col in ("id", "tracker", "kind", "from s", "to s", "source", "note"):
        table.add_column(col)
    for e in events:
        table.add_row(*_row(e, start_ns))
    Console(soft_wrap=True).print(table)


@annotate_app.command("add")
@handle_errors
def add(
    path: RecordingArg,
    tracker: Annotated[str, typer.Option("--tracker", "-t", help="Tracker name, or * for all.")],
    at: Annotated[str, typer.Option("--at", help="Time: seconds from the start, or <int>ns.")],
    kind: Annotated[Kind, typer.Option("--kind", help="What happened.")] = Kind.FALSE_POSITIVE,
    until: Annotated[str | None, typer.Option(
        "--until", help="End of a span (same units as --at).", show_default=False)] = None,
    note: Annotated[str, typer.Option("--note", help="Free text.")] = "",
    force: ForceOpt = False,
    config: ConfigOpt = None,
    rig: RigOpt = None,
    clock: ClockOpt = None,
) -> None:
    """Add one event (a moment, or a span with --until)."""
    check_tracker(tracker)
    relative = not all(is_absolute_time(t) for t in (at, until) if t is not None)
    opened = frame_overrides(rig, clock)
    span: tuple[int, int] | None
    if relative:
        span = recording_span_ns(path, config, opened)
    else:  # absolute times need only the recording's bytes; its span is checked when readable
        try:
            span = recording_span_ns(path, config, opened)
        except ReplayError:
            span = None
    start_ns = span[0] if relative and span is not None else 0
    t_ns = parse_time_ns(at, start_ns)
    t_end = None if until is None else parse_time_ns(until, start_ns)
    if span is not None:
        check_times(at, t_ns, t_end, span, absolute=not relative)
    ev = new_event(tracker, kind, t_ns, t_end, note=note, source="cli")
    add_annotations(path, [ev], force=force)
    when = f"{(t_ns - start_ns) / 1e9:.3f} s" if relative else f"{t_ns}ns"
    typer.echo(f"added {ev.id} ({ev.kind} for {ev.tracker} at {when}) to {sidecar_path(path)}")


@annotate_app.command("list")
@handle_errors
def list_(
    path: RecordingArg,
    tracker: Annotated[str | None, typer.Option(
        "--tracker", "-t", help="Only this tracker's events.", show_default=False)] = None,
    kind: Annotated[Kind | None, typer.Option(
        "--kind", help="Only this kind.", show_default=False)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the events as JSON.")] = False,
    config: ConfigOpt = None,
    rig: RigOpt = None,
    clock: ClockOpt = None,
) -> None:
    """List the events (times in seconds from the recording start)."""
    events = [e for e in load_annotations(path)
              if (tracker is None or e.tracker == tracker) and (kind is None or e.kind == kind)]
    if as_json:
        typer.echo(json.dumps([e.to_dict() for e in events], indent=2))
        return
    _print_events(events, recording_start_ns(path, config, frame_overrides(rig, clock))
                  if events else None)
    typer.echo(f"{len(events)} event(s) in {sidecar_path(path)}")


@annotate_app.command("remove")
@handle_errors
def remove(
    path: RecordingArg,
    event_id: Annotated[str, typer.Argument(help="Event id (a unique prefix will do).")],
    force: ForceOpt = False,
) -> None:
    """Remove one event by id (the previous file is kept as .bak)."""
    ev = remove_annotation(path, event_id, force=force)
    typer.echo(f"removed {ev.id} ({ev.kind} for {ev.tracker})")


@annotate_app.command("suggest")
@handle_errors
def suggest(
    run_dir: Annotated[Path, typer.Argument(help="A runs/<recording>/ folder.")],
    recording: Annotated[Path | None, typer.Option(
        "--recording", help="The recording (default: the one in summary.json).",
        show_default=False)] = None,
    dry_run: Annotated[bool, typer.Option(
        "--dry-run", help="Print the candidates, write nothing.")] = False,
    force: ForceOpt = False,
    gap_s: Annotated[float, typer.Option(
        "--gap-s", help="Merge a tracker's findings less than this many seconds apart.")] = 1.0,
    top: Annotated[int, typer.Option(
        "--top", min=0, help="Keep only the best-ranked N candidates (0: all).")] = 0,
) -> None:
    """Propose candidate events (jumps, n5 = 1, rho spikes, trackers disagreeing).

    A tracker's findings less than --gap-s apart become one candidate; candidates are listed
    best first: most flagged frames, then most kinds of finding, then time.
    """
    from replay.cli.common import MAX_SECONDS, check_number
    from replay.corpus import find_runs
    from replay.suggest import SuggestConfig, suggest_run

    check_number("--gap-s", gap_s, lo=0.0, hi=MAX_SECONDS)
    candidates = suggest_run(run_dir, SuggestConfig(merge_gap_s=gap_s))
    if top:
        candidates = candidates[:top]
    runs = find_runs(run_dir)
    if recording is None:
        recording = runs[0].recording_path if runs else None
    t0 = None
    if runs and runs[0].tables:
        from replay.corpus import read_table

        t0 = int(read_table(next(iter(runs[0].tables.values())))["stamp_ns"].min())
    _print_events(candidates, t0)
    if dry_run:
        typer.echo(f"{len(candidates)} candidate(s); nothing written (--dry-run)")
        return
    if recording is None:
        raise ConfigError("no recording known for this run: pass --recording")
    if not recording.exists():
        raise OutputError("the run's recording is not there: pass --recording", path=recording)
    before = len(load_annotations(recording))
    after = add_annotations(recording, candidates, force=force, skip_existing=True)
    typer.echo(f"{len(after) - before} new candidate(s) written to {sidecar_path(recording)} "
               f"({len(candidates)} found)")


def register(app: typer.Typer) -> None:
    from replay.cli import annotate_io

    annotate_io.register(annotate_app)
    app.add_typer(annotate_app, name="annotate")
