"""``replay run``: replay a recording through trackers into ``runs/<recording>/``, summarised."""

from __future__ import annotations

import shlex
import time
from pathlib import Path
from typing import Annotated, Any

import click
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from replay.cli.common import handle_errors
from replay.config import load_config
from replay.errors import ConfigError

DEFAULT_TRACKERS = ("alg1", "mil")
LEVELS = ("full", "light", "off")


class _Bar:
    """A rich progress bar with frames per second on stderr; silent when stderr is no terminal."""

    def __init__(self, label: str) -> None:
        self.console = Console(stderr=True)
        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[fps]:>6.1f} frames/s"), TimeElapsedColumn(),
            console=self.console, disable=not self.console.is_terminal,
        )
        self.task = self.progress.add_task(label, total=None, fps=0.0)
        self.t0 = time.perf_counter()

    def __enter__(self) -> _Bar:
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

    def __call__(self, done: int, total: int | None) -> None:
        fps = done / max(time.perf_counter() - self.t0, 1e-9)
        self.progress.update(self.task, completed=done, total=total, fps=fps)


def _share(value: Any) -> str:
    return "-" if value is None else f"{100.0 * float(value):.0f}%"


def _metres(value: Any) -> str:
    return "-" if value is None else f"{float(value):.1f}"


def summary_table(summary: dict[str, Any]) -> Table:
    """One row per tracker: state counts, and the scores when the run was scored."""
    table = Table(show_edge=False, pad_edge=False)
    for col in ("tracker", "tracking", "searching", "lost", "init", "ended_by", "l/L m", "fp",
                "correct", "FP", "lost%"):
        table.add_column(col, justify="left" if col in ("tracker", "ended_by") else "right")
    for name, entry in summary["trackers"].items():
        st = entry.get("states", {})
        counts = [str(st.get(k, 0)) for k in ("tracking", "searching", "lost", "init")]
        if entry.get("scored"):
            paper, cont = entry["paper"], entry["continuous"]
            scores = [str(paper.get("ended_by")),
                      f"{_metres(paper.get('l_m'))}/{_metres(paper.get('L_m'))}",
                      str(paper.get("fp")), _share(cont.get("share_correct")),
                      _share(cont.get("share_false_positive")), _share(cont.get("share_lost"))]
        else:
            scores = ["unscored", "-", "-", "-", "-", "-"]
        table.add_row(name, *counts, *scores)
    return table


def register(app: typer.Typer) -> None:
    app.command("run")(run)


@handle_errors
def run(
    path: Annotated[Path | None, typer.Argument(
        help="Recording (bag, bag folder, .db3, .mcap). Default: the first sample in recordings/.",
        show_default=False)] = None,
    tracker: Annotated[list[str] | None, typer.Option(
        "--tracker", "-t", help="Tracker to run (repeat for several). Default: alg1 and mil.",
        show_default=False)] = None,
    config: Annotated[Path | None, typer.Option(
        "--config", help="TOML config file.", show_default=False)] = None,
    overrides: Annotated[list[str] | None, typer.Option(
        "--set", help="Override a config field: section.field=value (repeatable).",
        show_default=False)] = None,
    start: Annotated[float | None, typer.Option(
        "--start", help="First second to replay, from the recording's start.")] = None,
    end: Annotated[float | None, typer.Option(
        "--end", help="Last second to replay, from the recording's start.")] = None,
    out: Annotated[Path, typer.Option("--out", help="Root folder of run folders.")] = Path("runs"),
    rrd: Annotated[Path | None, typer.Option(
        "--rrd", help="Rerun file to write. Default: runs/<recording>/replay.rrd.",
        show_default=False)] = None,
    spawn: Annotated[bool, typer.Option(
        "--spawn", help="Stream to a native Rerun viewer.")] = False,
    serve_web: Annotated[bool, typer.Option(
        "--serve-web", help="Serve the run in a web viewer until Ctrl-C.")] = False,
    bind: Annotated[str, typer.Option(
        "--bind", help="Address the web viewer binds.")] = "127.0.0.1",
    web_port: Annotated[int | None, typer.Option(
        "--web-port", help="HTTP port of the web viewer.", show_default=False)] = None,
    log_level: Annotated[str, typer.Option(
        "--log-level", click_type=click.Choice(LEVELS),
        help="How much goes to Rerun; off writes no Rerun output.")] = "full",
) -> None:
    """Replay a recording through trackers; write tables, summary.json and a Rerun file."""
    from replay.runner import run_folder, run_replay
    from replay.samples import default_sample

    if sum((rrd is not None, spawn, serve_web)) > 1:
        raise ConfigError("--rrd, --spawn and --serve-web are alternatives: give one")
    if log_level == "off" and (rrd is not None or spawn or serve_web):
        raise ConfigError("--log-level off writes no Rerun output; drop --rrd/--spawn/--serve-web")
    if start is not None and end is not None and end <= start:
        raise ConfigError(f"--end {end} must be after --start {start}")
    cfg = load_config(config, overrides or ())
    recording = path if path is not None else default_sample()
    trackers = list(tracker) if tracker else list(DEFAULT_TRACKERS)

    sinks: list[Any] = []
    rerun_sink = None
    if log_level != "off":
        from replay.annotations import load_annotations
        from replay.rerun_log import LogLevel, RerunSink

        if not (spawn or serve_web) and rrd is None:
            rrd = run_folder(recording, cfg, out) / "replay.rrd"
        rerun_sink = RerunSink(rrd_path=rrd, spawn=spawn, serve_web=serve_web, bind=bind,
                               web_port=web_port, level=LogLevel(log_level),
                               annotations=load_annotations(recording))
        sinks.append(rerun_sink)

    with _Bar(f"replay {Path(recording).name}") as bar:
        result = run_replay(recording, trackers, cfg, out_dir=out, start_s=start, end_s=end,
                            sinks=sinks, progress=bar)
    summary = result.summary
    rec = summary["recording"]
    console = Console(soft_wrap=True)
    console.print(f"{rec['path']}: {rec['frames']} frames replayed "
                  f"({rec['format']}, {rec['duration_s']:.1f} s recorded)", highlight=False)
    console.print(summary_table(summary))
    console.print(f"outputs: {result.out_dir}", highlight=False)
    if result.rrd_path is not None:
        console.print(f"open in Rerun: rerun {shlex.quote(str(result.rrd_path))}", highlight=False)
    if rerun_sink is not None and serve_web:
        console.print(f"web viewer: {rerun_sink.web_url} (Ctrl-C to stop)", highlight=False)
        rerun_sink.serve_forever()
