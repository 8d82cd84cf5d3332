"""``replay run``: replay a recording through trackers into ``runs/<recording>/``, summarised."""

from __future__ import annotations

import enum
import shlex
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from replay.cli.common import TOPIC_HELP, handle_errors, topic_overrides
from replay.config import load_config
from replay.errors import ConfigError

DEFAULT_TRACKERS = ("alg1", "fusion", "mil")
STATES = ("tracking", "searching", "lost", "init")


class Level(enum.StrEnum):
    """``--log-level`` (the values of replay.rerun_log.LogLevel, without importing Rerun)."""

    FULL = "full"
    LIGHT = "light"
    OFF = "off"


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
        now = time.perf_counter()
        if done <= 1:  # from the first frame on: worker start-up is not frame time
            self.t0 = now
        fps = (done - 1) / max(now - self.t0, 1e-9)
        self.progress.update(self.task, completed=done, total=total, fps=fps)


def _share(value: Any) -> str:
    return "-" if value is None else f"{100.0 * float(value):.0f}%"


def _metres(value: Any) -> str:
    return "-" if value is None else f"{float(value):.1f}"


def summary_lines(summary: dict[str, Any]) -> list[str]:
    """A few lines per tracker: frames per state, and the scores when the run was scored."""
    rec = summary["recording"]
    lines = [f"{rec['path']}: {rec['frames']} frames replayed ({rec['format']}, "
             f"{rec['duration_s']:.1f} s recorded)"]
    for name, entry in summary["trackers"].items():
        st = entry.get("states", {})
        lines.append(f"{name}: " + ", ".join(f"{k} {st.get(k, 0)}" for k in STATES))
        if not entry.get("scored"):
            lines.append(f"  unscored: {entry.get('note') or 'no truth and no annotations'}")
            continue
        paper, cont = entry["paper"], entry["continuous"]
        lines.append(f"  paper: ended by {paper.get('ended_by')}, l/L "
                     f"{_metres(paper.get('l_m'))}/{_metres(paper.get('L_m'))} m, "
                     f"fp {paper.get('fp')}")
        lines.append(f"  continuous: correct {_share(cont.get('share_correct'))}, "
                     f"FP {_share(cont.get('share_false_positive'))}, "
                     f"lost {_share(cont.get('share_lost'))}")
    return lines


def register(app: typer.Typer) -> None:
    app.command("run")(run)


@handle_errors
def run(
    path: Annotated[Path | None, typer.Argument(
        help="Recording (bag, bag folder, .db3, .mcap). Default: the first sample in recordings/.",
        show_default=False)] = None,
    tracker: Annotated[list[str] | None, typer.Option(
        "--tracker", "-t", help="Tracker to run (repeatable). Default: alg1, fusion and mil.",
        show_default=False)] = None,
    config: Annotated[Path | None, typer.Option(
        "--config", help="TOML config file.", show_default=False)] = None,
    overrides: Annotated[list[str] | None, typer.Option(
        "--set", help="Override a config field: section.field=value (repeatable).",
        show_default=False)] = None,
    topic: Annotated[list[str] | None, typer.Option(
        "--topic", help=TOPIC_HELP, show_default=False)] = None,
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
    log_level: Annotated[Level, typer.Option(
        "--log-level", help="How much goes to Rerun; off writes no Rerun output.")] = Level.FULL,
) -> None:
    """Replay a recording through trackers; write tables, summary.json and a Rerun file."""
    from replay.runner import run_folder, run_replay
    from replay.samples import default_sample

    if sum((rrd is not None, spawn, serve_web)) > 1:
        raise ConfigError("--rrd, --spawn and --serve-web are alternatives: give one")
    if log_level is Level.OFF and (rrd is not None or spawn or serve_web):
        raise ConfigError("--log-level off writes no Rerun output; drop --rrd/--spawn/--serve-web")
    if start is not None and end is not None and end <= start:
        raise ConfigError(f"--end {end} must be after --start {start}")
    cfg = load_config(config, [*(overrides or ()), *topic_overrides(topic)])
    recording = path if path is not None else default_sample()
    trackers = list(tracker) if tracker else list(DEFAULT_TRACKERS)

    sinks: list[Any] = []
    rerun_sink = None
    if log_level is not Level.OFF:
        from replay.annotations import load_annotations
        from replay.rerun_log import LogLevel, RerunSink

        if not (spawn or serve_web) and rrd is None:
            rrd = run_folder(recording, cfg, out) / "replay.rrd"
        rerun_sink = RerunSink(rrd_path=rrd, spawn=spawn, serve_web=serve_web, bind=bind,
                               web_port=web_port, level=LogLevel(log_level.value),
                               annotations=load_annotations(recording))
        sinks.append(rerun_sink)

    with _Bar(f"replay {Path(recording).name}") as bar:
        result = run_replay(recording, trackers, cfg, out_dir=out, start_s=start, end_s=end,
                            sinks=sinks, progress=bar)
    console = Console(soft_wrap=True, highlight=False)
    for line in summary_lines(result.summary):
        console.print(line, markup=False)
    console.print(f"outputs: {result.out_dir}", markup=False)
    if result.rrd_path is not None:
        console.print(f"open in Rerun: rerun {shlex.quote(str(result.rrd_path))}", markup=False)
    if rerun_sink is not None and serve_web:
        console.print(f"web viewer: {rerun_sink.web_url} (Ctrl-C to stop)", markup=False)
        rerun_sink.serve_forever()
