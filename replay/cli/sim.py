"""``replay sim SCENARIO.toml | --suite paper|hard ... --out DIR``: write simulated recordings."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)
from rich.text import Text

from replay.cli.common import MAX_SECONDS, check_number, handle_errors
from replay.errors import ScenarioError
from replay.extras import require
from replay.sim.scenario import OutputFormat, Scenario, load_scenario


class RealTimeColumn(ProgressColumn):
    """Simulated seconds per wall second of a recording's task."""

    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        show = speed is not None and task.fields.get("sim", False)
        return Text(f"{speed:.2f}x real time" if show else "")


def register(app: typer.Typer) -> None:
    @app.command("sim")
    @handle_errors
    def sim_cmd(
        scenario: Annotated[Path | None, typer.Argument(help="A scenario TOML (docs/scenarios.md)."
                                                        )] = None,
        out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the recordings.")
                       ] = Path("recordings"),
        suite: Annotated[str | None, typer.Option(
            "--suite", help="paper (speed x clothing, --runs each) or hard (--runs per case, "
            "default 3).")
        ] = None,
        runs: Annotated[int | None, typer.Option("--runs", min=1, help=(
            "Recordings per scenario (default 1; 3 per hard case); for paper, per speed x "
            "clothing combination."), show_default=False)] = None,
        seed: Annotated[int | None, typer.Option("--seed", help="Seed (of the first run).")] = None,
        duration_s: Annotated[float | None, typer.Option(
            "--duration-s", min=0.1, help="Cut every scenario short (seconds).")] = None,
        fmt: Annotated[str | None, typer.Option("--format", help="mcap | sqlite3 | ros1.")] = None,
        camera_hz: Annotated[float | None, typer.Option("--camera-hz", help="10 or 30.")] = None,
        follow: Annotated[str | None, typer.Option(
            "--follow", help="oracle (drive from truth, default) or a tracker (alg1, mil) "
            "driving the robot in closed loop.")] = None,
        renderer: Annotated[str, typer.Option(
            "--renderer", help="Camera renderer: auto (the first of gl, egl, tiny that works), "
            "gl, egl, tiny (docs/protocol.md).")] = "auto",
    ) -> None:
        """Simulate scenarios in PyBullet and write recordings with ground truth."""

        check_number("--duration-s", duration_s, lo=0.0, lo_open=True, hi=MAX_SECONDS)
        require("pybullet")
        if (scenario is None) == (suite is None):
            raise ScenarioError("give either a SCENARIO.toml or --suite paper|hard")
        if fmt is not None and fmt not in {f.value for f in OutputFormat}:
            raise ScenarioError(f"--format {fmt!r} is not one of mcap, sqlite3, ros1")
        if camera_hz is not None and camera_hz not in (10.0, 30.0):
            raise ScenarioError(f"--camera-hz must be 10 or 30, got {camera_hz:g}")
        if suite is not None:
            from replay.sim.suites import Suite
            from replay.sim.suites import suite as suite_scenarios

            if suite not in {s.value for s in Suite}:
                raise ScenarioError(f"--suite {suite!r} is not one of paper, hard")
            scenarios = list(suite_scenarios(suite, runs=runs, seed=seed or 0))
        else:
            assert scenario is not None
            base = load_scenario(scenario)
            first = base.seed if seed is None else seed
            scenarios = [base] if (runs or 1) == 1 and seed is None else [
                dataclasses.replace(base, seed=first + i, name=f"{base.name}_s{first + i:03d}")
                for i in range(runs or 1)]
        scenarios = [_override(sc, fmt, camera_hz, follow) for sc in scenarios]
        from replay.sim.record import simulate
        from replay.sim.render import resolve

        drawn = resolve(renderer)
        console = Console(stderr=True)
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("sim s"), RealTimeColumn(), TimeElapsedColumn(),
                      console=console) as bar:
            total = bar.add_task(f"{len(scenarios)} recording(s)", total=len(scenarios))
            for sc in scenarios:
                length = min(sc.duration_s, duration_s or sc.duration_s)
                task = bar.add_task(sc.name, total=round(length), sim=True)

                def tick(t_s: float, _total: float, task: TaskID = task) -> None:
                    bar.update(task, completed=round(t_s))

                result = simulate(sc, out, duration_s=duration_s, progress=tick,
                                  renderer=drawn)
                bar.update(task, completed=round(length))
                bar.advance(total)
                console.print(f"wrote {result.path} ({result.duration_s:.1f} s, "
                              f"{result.scans} scans, {result.images} images, "
                              f"{result.renderer} renderer)")

    del sim_cmd


def _override(sc: Scenario, fmt: str | None, camera_hz: float | None,
              follow: str | None) -> Scenario:
    if follow is not None:
        sc = dataclasses.replace(sc, robot=dataclasses.replace(sc.robot, follow=follow))
    if fmt is not None:
        sc = dataclasses.replace(sc, format=OutputFormat(fmt))
    if camera_hz is not None:
        sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, rate_hz=camera_hz))
    return sc
