"""``replay info PATH [--json]``: what is in a recording and what is wrong with it (DESIGN 10)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from replay.cli.common import (
    EXIT_BAD_INPUT,
    TOPIC_HELP,
    ClockOpt,
    RigOpt,
    frame_overrides,
    handle_errors,
    topic_overrides,
)
from replay.config import ReplayConfig, apply_overrides
from replay.info import RecordingInfo, recording_info
from replay.truth import truth_lines


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def print_info(info: RecordingInfo, console: Console) -> None:
    """The human view: a header, a topic table, roles, geometry and problems."""
    console.print(f"[bold]{info.path}[/bold]  {info.format}, {info.duration_s:.2f} s, "
                  f"{info.message_count} messages, {info.frames} frames")
    topics = Table(title="topics", title_justify="left")
    for col in ("topic", "type", "count", "rate Hz", "role"):
        topics.add_column(col, justify="right" if col in {"count", "rate Hz"} else "left",
                          overflow="fold")
    role_of = {v: k for k, v in info.roles.items() if v}
    for t in info.topics:
        topics.add_row(t.name, t.type, str(t.count), _fmt(t.rate_hz), role_of.get(t.name, ""))
    console.print(topics)
    facts = Table(show_header=False, title="recording", title_justify="left")
    facts.add_column("key", style="bold")
    facts.add_column("value")
    for key in ("scan", "image", "sync", "clock"):
        value = getattr(info, key)
        facts.add_row(key, ", ".join(f"{k}={_fmt(v)}" for k, v in value.items()) if value else "-")
    facts.add_row("rig", info.rig_source or "-")
    for line in truth_lines(info.truth):
        facts.add_row("truth", line)
    console.print(facts)
    if info.problems:
        console.print("[bold yellow]problems[/bold yellow]")
        for p in info.problems:
            console.print(f"  - {p}", markup=False, highlight=False, soft_wrap=True)
    else:
        console.print("[green]no problems found[/green]")


def register(app: typer.Typer) -> None:
    @app.command("info")
    @handle_errors
    def info_cmd(
        path: Annotated[Path, typer.Argument(help="A .bag, .mcap, .db3 or ROS 2 bag folder.")],
        as_json: Annotated[bool, typer.Option("--json", help="Print the documented JSON.")] = False,
        clock: ClockOpt = None,
        scan_topic: Annotated[str | None, typer.Option("--scan", help="Scan topic override.")
                              ] = None,
        image_topic: Annotated[str | None, typer.Option("--image", help="Image topic override.")
                               ] = None,
        topic: Annotated[list[str] | None, typer.Option("--topic", help=TOPIC_HELP)] = None,
        rig: RigOpt = None,
    ) -> None:
        """Topics, roles, rates, skews, rig source and problems of a recording.

        Exits 0 when the recording can be replayed; 2, after the same report, when it holds no
        usable scan topic (none, ambiguous, or a --topic scan=... that does not fit).
        """
        flags = [f"frames.topics.{role}={name!r}" for role, name in
                 (("scan", scan_topic), ("image", image_topic)) if name is not None]
        sets = [*flags, *topic_overrides(topic), *frame_overrides(rig, clock)]
        cfg = apply_overrides(ReplayConfig(), sets).frames
        info = recording_info(path, cfg)
        if as_json:
            typer.echo(json.dumps(info.to_dict(), indent=2, allow_nan=False, default=str))
        else:
            print_info(info, Console(soft_wrap=False, width=max(Console().width, 120)))
        if info.scan is None:  # reported in full, but nothing here can be replayed
            raise typer.Exit(EXIT_BAD_INPUT)
