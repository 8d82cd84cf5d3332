"""``replay protocol``: the paper's protocol (open or closed loop), and ``--status DIR``. Thin."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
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

from replay.cli.batch import RayAddress, Workers, _executor, mu_table
from replay.cli.common import EXIT_BAD_INPUT, MAX_SECONDS, check_number, handle_errors
from replay.errors import ConfigError
from replay.extras import require


@contextmanager
def protocol_progress(console: Console) -> Iterator[tuple[Any, Any]]:
    """A rich bar per stage with its ETA and the running mu per column; silent off a terminal."""
    from replay.batch import mu_of
    from replay.protocol import UnitDone

    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                        MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("ETA"),
                        TimeRemainingColumn(), TextColumn("{task.fields[mu]}"),
                        console=console, disable=not console.is_terminal)
    task = progress.add_task("protocol", total=None, mu="")
    rows: dict[str, list[Any]] = {}

    def on_start(to_run: int, cached: int, label: str = "") -> None:
        desc = f"{label} ({cached} cached)" if cached else label
        progress.reset(task, total=to_run, description=desc)

    def on_outcome(outcome: Any) -> None:
        if outcome.error:
            console.print(f"[red]error:[/] {outcome.error}", highlight=False)
        if isinstance(outcome, UnitDone):
            if outcome.row is not None:
                rows.setdefault(outcome.label, []).append(outcome.row)
            mus = {k: mu_of(v) for k, v in rows.items()}
            text = "mu " + "  ".join(f"{k} {'-' if math.isnan(v) else f'{v:.2f}'}"
                                     for k, v in mus.items())
            progress.update(task, mu=text)
            if outcome.cached:
                return
        progress.advance(task)

    with progress:
        yield on_start, on_outcome


def print_status(out: Path) -> None:
    """How far the protocol in ``out`` is (files only)."""
    from replay.protocol import PROJECTED_CORES, protocol_status

    st = protocol_status(out)
    s = st.state
    cut = f", runs cut to {s['duration_s']:g} s" if s.get("duration_s") else ""
    typer.echo(f"protocol {out}: {s.get('loop')} loop, {s.get('runs')} run(s) per speed and "
               f"clothing{cut}, seed {s.get('seed')}, replay {s.get('replay_version')}")
    typer.echo(f"columns: {', '.join(s.get('columns', []))}")
    typer.echo(f"recordings: {st.recordings_done} of {s.get('recordings')}")
    typer.echo(f"units: {st.units_done} of {s.get('units')}"
               + (" (finished, report written)" if st.finished else ""))
    for label, value in st.mu.items():
        shown = "-" if math.isnan(value) else f"{value:.3f}"
        typer.echo(f"  mu {label}: {shown} over {st.runs_per_column[label]} run(s)")
    if st.sim_cpu_s_per_sim_s is not None:
        typer.echo(f"simulation: {st.sim_cpu_s_per_sim_s:.3f} CPU s per simulated s "
                   f"({1 / st.sim_cpu_s_per_sim_s:.2f}x real time on one core)")
    if st.unit_cpu_s is not None:
        typer.echo(f"replay unit: {st.unit_cpu_s:.2f} CPU s each")
    hours = st.projected_hours
    typer.echo("projected: " + ("unknown until a recording and a unit are done" if hours is None
                                else f"{hours:.2f} h left on {PROJECTED_CORES} cores"))


def register(app: typer.Typer) -> None:
    @app.command("protocol")
    @handle_errors
    def protocol(
        out: Annotated[Path | None, typer.Option(
            "--out", "-o", help="Output folder (recordings, cache, results, report).")] = None,
        status: Annotated[Path | None, typer.Option(
            "--status", help="Print how far the protocol in this folder is; run nothing.")
        ] = None,
        merge: Annotated[list[Path] | None, typer.Option(
            "--merge", help="Merge these protocol folders (or their results.parquet), parts "
            "run with disjoint --seed ranges, into one Table 1 in --out (repeatable); with -t, "
            "only those columns.")
        ] = None,
        runs: Annotated[int, typer.Option(
            "--runs", min=1, help="Recordings per speed and clothing, as `replay sim --suite "
            "paper --runs` counts them (50: the paper's 100 per speed).")] = 50,
        duration_s: Annotated[float | None, typer.Option(
            "--duration-s", help="Cut each simulated run to this many seconds.")] = None,
        tracker: Annotated[list[str] | None, typer.Option(
            "--tracker", "-t", help="Column (repeatable): a tracker, the named variant "
            "alg1@common, or TRACKER@LABEL:FIELD=VALUE,... Default: every registered "
            "tracker and alg1@common.")] = None,
        closed_loop: Annotated[bool, typer.Option(
            "--closed-loop/--open-loop", help="Closed: each tracker drives the robot in its own "
            "recordings (as in the paper). Open (default): an oracle robot.")] = False,
        renderer: Annotated[str, typer.Option(
            "--renderer", help="Camera renderer: auto, gl, egl or tiny.")] = "auto",
        workers: Workers = None,
        ray: RayAddress = None,
        seed: Annotated[int, typer.Option("--seed", help="Suite seed.")] = 0,
        config: Annotated[Path | None, typer.Option("--config", help="Config TOML.")] = None,
        set_: Annotated[list[str] | None, typer.Option(
            "--set", help="Override a config field, e.g. alg1.theta=30 (repeatable).")] = None,
    ) -> None:
        """The paper's protocol: simulate the paper suite, run every tracker, write Table 1.

        The full protocol (100 runs per speed for each tracker, as in the paper) is
        `replay protocol --out DIR`, and in closed loop `replay protocol --closed-loop --out
        DIR`; a CI-sized one is `--runs 1 --duration-s 2`. Resumable: finished recordings and
        units are kept in DIR. Writes DIR/results.parquet, DIR/protocol.md and DIR/report/.
        In parts: `--runs 10 --seed 0`, `--runs 10 --seed 10`, ..., then `--merge PART ...
        --out DIR` (each part's results.parquet is all a merge reads); with `-t`, only those
        columns are merged (to take a column run again from another part).
        """
        from replay.config import load_config
        from replay.protocol import Loop, columns_of, parse_column, run_protocol

        if status is not None:
            print_status(status)
            return
        if out is None:
            raise ConfigError("give --out DIR (or --status DIR)")
        if merge:
            from replay.protocol_merge import merge_protocols

            labels = [parse_column(t).label for t in tracker] if tracker else None
            merged = merge_protocols(merge, out, labels)
            typer.echo(merged.markdown)
            typer.echo(f"report: {out / 'report'}")
            return
        check_number("--duration-s", duration_s, lo=0.0, lo_open=True, hi=MAX_SECONDS)
        require("pybullet")
        cfg = load_config(config, set_ or [])
        columns = columns_of(tracker)
        console = Console(stderr=True)
        executor = _executor(workers, ray)
        try:
            with protocol_progress(console) as (on_start, on_outcome):
                result = run_protocol(out, runs=runs, duration_s=duration_s, seed=seed,
                                      cfg=cfg, executor=executor, columns=columns,
                                      loop=Loop.CLOSED if closed_loop else Loop.OPEN,
                                      renderer=renderer, on_start=on_start,
                                      on_outcome=on_outcome)
        finally:
            executor.close()
        console.print(mu_table(result.results, f"{len(result.results)} runs, "
                                               f"{result.loop.value} loop"))
        typer.echo(result.markdown)
        typer.echo(f"report: {result.report_dir}")
        if result.errors:
            raise typer.Exit(EXIT_BAD_INPUT)

    del protocol
