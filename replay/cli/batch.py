"""``replay batch``: corpora and sweeps on local processes or Ray. Thin."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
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
from rich.table import Table

from replay.cli.common import (
    EXIT_BAD_INPUT,
    ClockOpt,
    RigOpt,
    check_number,
    frame_overrides,
    handle_errors,
)
from replay.errors import ConfigError
from replay.extras import require

DEFAULT_TRACKERS = ["alg1", "mil"]

Trackers = Annotated[list[str] | None, typer.Option(
    "--tracker", "-t", help="Tracker to run (repeatable). Default: alg1 and mil.")]
Workers = Annotated[int | None, typer.Option(
    "--workers", "-w", min=1, help="Local worker processes (default: the CPU count).")]
RayAddress = Annotated[str | None, typer.Option(
    "--ray", help="Run on Ray: auto, ray://host:port, or local (a private local Ray).")]
OutDir = Annotated[Path, typer.Option("--out", "-o",
                                      help="Output folder (cache, results, report).")]


def _progress(console: Console) -> Progress:
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                    console=console)


@contextlib.contextmanager
def unit_progress(console: Console, label: str) -> Iterator[tuple[Any, Any]]:
    """A rich bar over the units still to run (cached ones are only counted), with an ETA."""
    progress = _progress(console)
    task = progress.add_task(label, total=None)

    def on_start(to_run: int, cached: int, label: str = label) -> None:
        desc = f"{label} ({cached} cached)" if cached else label
        progress.reset(task, total=to_run, description=desc)

    printed: set[str] = set()

    def on_outcome(outcome: Any) -> None:
        progress.advance(task)
        # A bad recording fails every tracker's unit alike: its error is printed once, unwrapped.
        if outcome.error and outcome.error not in printed:
            printed.add(outcome.error)
            progress.console.print(f"error: {outcome.error}", highlight=False, markup=False,
                                   soft_wrap=True)

    with progress:
        yield on_start, on_outcome


def _executor(workers: int | None, ray: str | None) -> Any:
    from replay.batch import make_executor

    if workers is not None and ray:
        raise ConfigError("use either --workers or --ray, not both")
    return make_executor(workers, ray)


def mu_table(df: Any, title: str) -> Table:
    """mu per tracker and speed of a results frame, for the terminal."""
    from replay.batch import mu_of

    table = Table(title=title)
    for col in ("tracker", "speed m/s", "N", "N_f", "robot m", "mu"):
        table.add_column(col, justify="right" if col != "tracker" else "left")
    if not len(df):
        return table
    keys = ["tracker", "speed"] if "speed" in df else ["tracker"]
    for key, group in df.groupby(keys, dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        value = mu_of(group.to_dict("records"))
        n_f = int(group["fp"].fillna(0).sum()) if "fp" in group else 0
        robot = group["robot_m"].mean() if "robot_m" in group else math.nan
        table.add_row(str(key[0]), str(key[1]) if len(key) > 1 else "-", str(len(group)),
                      str(n_f), f"{robot:.1f}", "-" if math.isnan(value) else f"{value:.2f}")
    return table


def register(app: typer.Typer) -> None:
    @app.command("batch")
    @handle_errors
    def batch(
        paths: Annotated[list[str], typer.Argument(
            help="Recordings, folders of recordings, or globs.")],
        out: OutDir,
        tracker: Trackers = None,
        config: Annotated[Path | None, typer.Option("--config", help="Config TOML.")] = None,
        set_: Annotated[list[str] | None, typer.Option(
            "--set", help="Override a config field, e.g. alg1.theta=30 (repeatable).")] = None,
        workers: Workers = None,
        ray: RayAddress = None,
        sweep: Annotated[Path | None, typer.Option(
            "--sweep", help="Search space TOML: run an Optuna parameter search.")] = None,
        trials: Annotated[int, typer.Option("--trials", min=1,
                                            help="Sweep: total trials.")] = 20,
        objective: Annotated[str, typer.Option(
            "--objective", help="Sweep: mu, or a per-run metric such as share_correct.")] = "mu",
        holdout: Annotated[float, typer.Option(
            "--holdout", help="Sweep: share of recordings kept out of the search.")] = 0.0,
        seed: Annotated[int, typer.Option("--seed", help="Sweep: sampler and split seed.")] = 0,
        report: Annotated[bool, typer.Option(
            "--report/--no-report", help="Write the Table-1 report to DIR/report.")] = True,
        rig: RigOpt = None,
        clock: ClockOpt = None,
    ) -> None:
        """Run recordings x trackers on local processes or Ray, cached and resumable.

        Writes DIR/results.parquet (one row per run) and the Table-1 report in DIR/report/.
        With --sweep, searches config fields with Optuna instead (DIR/study.db, resumable) and
        writes DIR/best_config.toml and DIR/trials.png.
        """
        from replay.batch import run_batch
        from replay.config import load_config

        check_number("--holdout", holdout, lo=0.0, hi=0.9)
        if sweep is not None:
            require("optuna")
        cfg = load_config(config, [*(set_ or []), *frame_overrides(rig, clock)])
        console = Console(stderr=True)
        executor = _executor(workers, ray)
        try:
            if sweep is not None:
                _sweep(paths, sweep, cfg, out, executor, tracker, trials, objective, holdout,
                       seed, console)
                return
            with unit_progress(console, "units") as (on_start, on_outcome):
                result = run_batch(paths, tracker or DEFAULT_TRACKERS, cfg, out_dir=out,
                                   executor=executor, report=report, on_start=on_start,
                                   on_outcome=on_outcome)
        finally:
            executor.close()
        Console().print(mu_table(result.results, f"{len(result.results)} runs on {executor.name}"))
        typer.echo(f"units: {result.computed} run, {result.cached} cached, "
                   f"{len(result.errors)} failed")
        typer.echo(f"results: {result.results_path}")
        if result.report_dir is not None:
            typer.echo(f"report: {result.report_dir}")
        if result.errors:
            raise typer.Exit(EXIT_BAD_INPUT)


def _sweep(paths: list[str], space: Path, cfg: Any, out: Path, executor: Any,
           tracker: list[str] | None, trials: int, objective: str, holdout: float, seed: int,
           console: Console) -> None:
    from replay.sweep import run_sweep

    if tracker and len(tracker) != 1:
        raise ConfigError("a sweep tunes one tracker: give one -t (default alg1)")
    progress = _progress(console)
    task = progress.add_task("trials", total=trials)

    def on_trial(number: int, value: float, best: float) -> None:
        progress.update(task, advance=1, description=f"trials (best {objective} {best:.3f})")
        console.print(f"trial {number}: {objective} = {value:.4f}", highlight=False)

    with progress:
        result = run_sweep(paths, space, cfg, out_dir=out, trials=trials, executor=executor,
                           tracker=(tracker or ["alg1"])[0], objective=objective,
                           holdout=holdout, seed=seed, on_trial=on_trial)
    typer.echo(f"best {objective} over the search recordings: {result.search_value:.4f}")
    if result.holdout_value is not None:
        typer.echo(f"{objective} on the holdout recordings: {result.holdout_value:.4f} "
                   f"(defaults: {result.holdout_default_value:.4f})")
    for k, v in result.best_params.items():
        typer.echo(f"  {k} = {v}")
    typer.echo(f"best config: {result.best_config_path}")
    typer.echo(f"trials plot: {result.plot_path}")
