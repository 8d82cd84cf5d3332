"""``replay run``: replay a recording through trackers into ``runs/<recording>/``, summarised."""

from __future__ import annotations

import enum
import shlex
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from replay.cli.common import (
    TOPIC_HELP,
    ClockOpt,
    RigOpt,
    check_window,
    frame_overrides,
    handle_errors,
    topic_overrides,
)
from replay.cli.scored import lengths, mot_line
from replay.config import load_config
from replay.errors import ConfigError

DEFAULT_TRACKERS = ("alg1", "fusion", "mil")
#: The states every summary line counts; ``occluded`` only where a tracker reports it (fusion).
STATES = ("tracking", "searching", "lost", "init")


class Level(enum.StrEnum):
    """``--log-level`` (the values of replay.rerun_log.LogLevel, without importing Rerun)."""

    FULL = "full"
    LIGHT = "light"
    OFF = "off"


class _Bar:
    """A rich bar per tracker with frames per second and an ETA, on stderr; silent when stderr
    is no terminal (a log file, a pipe, CI)."""

    def __init__(self, label: str, trackers: list[str]) -> None:
        self.console = Console(stderr=True)
        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[fps]:>6.1f} frames/s"), TimeElapsedColumn(),
            TextColumn("ETA"), TimeRemainingColumn(),
            console=self.console, disable=not self.console.is_terminal,
        )
        self.tasks = {t: self.progress.add_task(f"{label} {t}", total=None, fps=0.0)
                      for t in trackers}
        self.t0: float | None = None

    def __enter__(self) -> _Bar:
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

    def __call__(self, done: dict[str, int] | Any, total: int | None) -> None:
        now = time.perf_counter()
        if self.t0 is None:  # from the first frame on: worker start-up is not frame time
            self.t0 = now
        for name, task in self.tasks.items():
            n = int(done.get(name, 0))
            fps = max(n - 1, 0) / max(now - self.t0, 1e-9)
            self.progress.update(task, completed=n, total=max(total or 0, n) or None, fps=fps)


def rerun_command(rrd: Path) -> str:
    """A shell command that opens ``rrd``, working without the venv on PATH."""
    exe = Path(sys.executable).with_name("rerun")
    head = shlex.quote(str(exe)) if exe.is_file() else f"{shlex.quote(sys.executable)} -m rerun"
    return f"{head} {shlex.quote(str(rrd))}"


def _share(value: Any) -> str:
    return "-" if value is None else f"{100.0 * float(value):.0f}%"


def _metres(value: Any) -> str:
    return "-" if value is None else f"{float(value):.1f}"


def _seconds(value: Any) -> str:
    return "-" if value is None else f"{float(value):.1f} s"


def _mu(paper: dict[str, Any]) -> str:
    """One run's mu, paper Eq. 5 with N = 1: 0.5 (1 + l / L - fp)."""
    l_m, big_l, fp = paper.get("l_m"), paper.get("L_m"), paper.get("fp")
    if l_m is None or not big_l or fp is None:
        return "-"
    return f"{0.5 * (1.0 + float(l_m) / float(big_l) - float(fp)):.2f}"


def unscored_text(note: Any) -> str:
    """``unscored: <why>; left out of mu``."""
    return f"unscored: {str(note or 'no truth and no annotations').strip()}; left out of mu"


def summary_lines(summary: dict[str, Any]) -> list[str]:
    """A few lines per tracker: frames per state, and the scores when the run was scored."""
    rec = summary["recording"]
    lines = [f"{rec['path']}: {rec['frames']} frames replayed ({rec['format']}, "
             f"{rec['duration_s']:.1f} s recorded)"]
    for name, entry in summary["trackers"].items():
        st = entry.get("states", {})
        shown = [*STATES, *sorted(k for k in st if k not in STATES and st[k])]
        lines.append(f"{name}: " + ", ".join(f"{k} {st.get(k, 0)}" for k in shown))
        if not entry.get("scored"):
            lines.append(f"  {unscored_text(entry.get('note'))}")
            continue
        paper, cont = entry["paper"], entry["continuous"]
        lines.append(f"  paper: mu {_mu(paper)}, correct {_share(cont.get('share_correct'))}, "
                     f"longest lock {_seconds(cont.get('longest_lock_s'))} "
                     f"(ended by {paper.get('ended_by')}, {lengths(paper)}, "
                     f"fp {paper.get('fp')})")
        lines.append(f"  continuous: correct {_share(cont.get('share_correct'))}, "
                     f"FP {_share(cont.get('share_false_positive'))}, "
                     f"lost {_share(cont.get('share_lost'))}")
        mot = mot_line(entry.get("clear_mot"))
        if mot:
            lines.append(f"  {mot}")
    return lines


def register(app: typer.Typer) -> None:
    app.command("run")(run)


@handle_errors
def run(
    path: Annotated[Path | None, typer.Argument(
        help="Recording (bag, bag folder, .db3, .mcap). Default: the first sample in recordings/.",
        show_default=False)] = None,
    tracker: Annotated[list[str] | None, typer.Option(
        "--tracker", "-t", help="Tracker to run: a name, or package.module:Class for your own "
        "(docs/trackers.md); repeat for several. Default: alg1, fusion and mil.",
        show_default=False)] = None,
    config: Annotated[Path | None, typer.Option(
        "--config", help="TOML config file.", show_default=False)] = None,
    overrides: Annotated[list[str] | None, typer.Option(
        "--set", help="Override a config field: section.field=value (repeatable).",
        show_default=False)] = None,
    topic: Annotated[list[str] | None, typer.Option(
        "--topic", help=TOPIC_HELP, show_default=False)] = None,
    rig: RigOpt = None,
    clock: ClockOpt = None,
    start: Annotated[float | None, typer.Option(
        "--start", help="First second to replay, from the recording's start. Default: 0.",
        show_default=False)] = None,
    end: Annotated[float | None, typer.Option(
        "--end", help="Last second to replay, from the recording's start. Default: its end.",
        show_default=False)] = None,
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="Root folder of run folders: the run goes to OUT/<recording file "
        "name>/.")] = Path("runs"),
    rrd: Annotated[Path | None, typer.Option(
        "--rrd", help="Rerun file to write. Default: OUT/<recording file name>/replay.rrd.",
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
    from replay.plugins import resolve_trackers
    from replay.runner import run_folder, run_replay
    from replay.samples import default_sample

    if sum((rrd is not None, spawn, serve_web)) > 1:
        raise ConfigError("--rrd, --spawn and --serve-web are alternatives: give one")
    if log_level is Level.OFF and (rrd is not None or spawn or serve_web):
        raise ConfigError("--log-level off writes no Rerun output; drop --rrd/--spawn/--serve-web")
    check_window(start, end)
    if web_port is not None and not 0 < web_port < 65536:
        raise ConfigError(f"--web-port {web_port}: expected a port number 1..65535")
    trackers = resolve_trackers(list(tracker) if tracker else list(DEFAULT_TRACKERS))
    cfg = load_config(config, [*(overrides or ()), *topic_overrides(topic),
                               *frame_overrides(rig, clock)])
    recording = path if path is not None else default_sample()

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

    with _Bar(Path(recording).name, list(dict.fromkeys(trackers))) as bar:
        result = run_replay(recording, trackers, cfg, out_dir=out, start_s=start, end_s=end,
                            sinks=sinks, tracker_progress=bar)
    console = Console(soft_wrap=True, highlight=False)
    for line in summary_lines(result.summary):
        console.print(line, markup=False)
    console.print(f"outputs: {result.out_dir}", markup=False)
    if result.rrd_path is not None:
        console.print(f"open in Rerun: {rerun_command(result.rrd_path)}", markup=False)
    if rerun_sink is not None and serve_web:
        console.print(f"web viewer: {rerun_sink.web_url} (Ctrl-C to stop)", markup=False)
        rerun_sink.serve_forever()
