"""The paper's protocol as one command: simulate the ``paper`` suite, run alg1 and mil, Table 1.

The paper (section 3.1) ran 100 simulated runs per walking speed (0.5 and 0.9 m/s) for each
tracker: 400 experiments. Here the ``paper`` suite of the simulator (``replay.sim.suites``) makes
the recordings, with ``runs`` recordings per speed *and clothing* (trousers, skirt) as the
simulator's ``--runs`` counts them, so the default ``runs = 50`` gives the paper's 100 per speed.
Both trackers then replay every recording through ``replay.batch`` (cached, resumable), and
``replay.report`` writes the Table-1 report with the paper's own columns beside ours.

Both steps run on the batch executor (local processes or Ray), one recording or one
(recording, tracker) per fresh process, and both are resumable: a finished recording is kept
with a small marker naming its scenario, and finished units are cached.

Full protocol: ``replay protocol --out DIR`` (200 recordings, 400 tracker runs).
CI-sized: ``replay protocol --runs 2 --duration-s 30 --out DIR``.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from replay.atomic import atomic_write_text
from replay.batch import Executor, LocalExecutor, run_batch, write_report
from replay.config import ReplayConfig
from replay.errors import ReplayError

log = logging.getLogger("replay.protocol")

TRACKERS = ("alg1", "mil")
#: Recordings per speed and clothing that give the paper's 100 runs per speed.
PAPER_RUNS = 50
RECORDINGS_DIR = "recordings"
PROTOCOL_FILE = "protocol.md"


@dataclass(frozen=True)
class SimOutcome:
    """What came of simulating one recording (the progress callback's view)."""

    name: str
    path: Path | None
    cached: bool = False
    error: str | None = None


@dataclass(frozen=True)
class ProtocolResult:
    """A finished protocol run."""

    out_dir: Path
    recordings: list[Path]
    results: Any  # pandas DataFrame, one row per (recording, tracker)
    report_dir: Path
    markdown: str
    errors: list[str]


def _marker(path: Path) -> Path:
    return path.with_name(f".{path.name}.scenario")


def _fingerprint(scenario: Any, duration_s: float | None) -> str:
    # Scenarios are frozen dataclasses of plain values, so their repr is a stable description.
    return hashlib.sha256(f"{scenario!r}|{duration_s!r}".encode()).hexdigest()


def simulate_one(scenario: Any, out_dir: Path, duration_s: float | None,
                 fingerprint: str) -> dict[str, Any]:
    """Simulate one scenario in this (fresh) process; returns its path or an error.

    ``fingerprint`` comes from the parent, so the marker matches the parent's view of the
    scenario even if this process unpickles it into a newer version of the class.
    """
    from replay.sim.record import output_path, simulate

    try:
        simulate(scenario, out_dir, duration_s=duration_s)
    except ReplayError as err:
        return {"error": str(err)}
    path = output_path(scenario, out_dir)
    atomic_write_text(_marker(path), fingerprint)
    return {"path": str(path)}


def simulate_suite(out_dir: Path, *, runs: int, duration_s: float | None, seed: int,
                   executor: Executor, on_start: Callable[..., None] | None = None,
                   on_outcome: Callable[[Any], None] | None = None
                   ) -> tuple[list[Path], list[str]]:
    """Write the paper suite's recordings into ``out_dir``, skipping those already written."""
    from replay.sim.record import output_path
    from replay.sim.suites import suite

    out_dir.mkdir(parents=True, exist_ok=True)
    scenarios = list(suite("paper", runs=runs, seed=seed))
    paths = [output_path(sc, out_dir) for sc in scenarios]
    todo = [i for i, (sc, path) in enumerate(zip(scenarios, paths, strict=True))
            if not _is_current(sc, path, duration_s)]
    if on_start is not None:
        on_start(len(todo), len(scenarios) - len(todo), label="simulate")
    errors = []
    args = [(scenarios[i], out_dir, duration_s, _fingerprint(scenarios[i], duration_s))
            for i in todo]
    for j, result in executor.map(simulate_one, args):
        sc = scenarios[todo[j]]
        if isinstance(result, BaseException):
            error: str | None = f"{sc.name}: simulation failed: {type(result).__name__}: {result}"
        else:
            error = result.get("error")
        if error:
            errors.append(error)
        if on_outcome is not None:
            on_outcome(SimOutcome(sc.name, None if error else paths[todo[j]], error=error))
    done = [p for sc, p in zip(scenarios, paths, strict=True) if _is_current(sc, p, duration_s)]
    if len(done) < len(scenarios) and not errors:
        errors.append(f"{len(scenarios) - len(done)} recording(s) do not match their scenario")
    for e in errors:
        log.warning("%s", e)
    return done, errors


def _is_current(scenario: Any, path: Path, duration_s: float | None) -> bool:
    """Whether ``path`` holds this scenario's finished recording (its marker matches)."""
    marker = _marker(path)
    return (path.exists() and marker.is_file()
            and marker.read_text() == _fingerprint(scenario, duration_s))


def run_protocol(out_dir: str | Path, *, runs: int = PAPER_RUNS, duration_s: float | None = None,
                 seed: int = 0, cfg: ReplayConfig | None = None,
                 executor: Executor | None = None,
                 trackers: Sequence[str] = TRACKERS,
                 on_start: Callable[..., None] | None = None,
                 on_outcome: Callable[[Any], None] | None = None) -> ProtocolResult:
    """Simulate, replay and report the paper's protocol into ``out_dir`` (see the module doc)."""
    out = Path(out_dir)
    own = executor is None
    ex = executor or LocalExecutor()
    try:
        recordings, sim_errors = simulate_suite(
            out / RECORDINGS_DIR, runs=runs, duration_s=duration_s, seed=seed, executor=ex,
            on_start=on_start, on_outcome=on_outcome)
        if not recordings:
            raise ReplayError(f"no recording was simulated; first error: "
                              f"{sim_errors[0] if sim_errors else 'none'}", path=out)

        def start(to_run: int, cached: int) -> None:
            if on_start is not None:
                on_start(to_run, cached, label="replay")

        batch = run_batch(recordings, list(trackers), cfg or ReplayConfig(), out_dir=out,
                          executor=ex, report=False, on_start=start, on_outcome=on_outcome)
    finally:
        if own:
            ex.close()
    if not len(batch.results):
        raise ReplayError(f"no unit finished; first error: {batch.errors[0]}", path=out)
    report_dir = out / "report"
    report = write_report(batch.results, out, report_dir, paper_reference=True)
    text = protocol_markdown(report.markdown(), runs=runs, duration_s=duration_s, seed=seed,
                             recordings=len(recordings), units=len(batch.results))
    atomic_write_text(out / PROTOCOL_FILE, text)
    return ProtocolResult(out, recordings, batch.results, report_dir, text,
                          sim_errors + batch.errors)


def protocol_markdown(table_md: str, *, runs: int, duration_s: float | None, seed: int,
                      recordings: int, units: int) -> str:
    """The report table with how it was made and how to make the full one."""
    cmd = f"replay protocol --runs {runs}" + (f" --duration-s {duration_s:g}" if duration_s
                                               else "") + (f" --seed {seed}" if seed else "")
    full = runs == PAPER_RUNS and duration_s is None
    lines = [
        "# The paper's protocol (simulated)", "",
        f"Made by `{cmd} --out DIR`: {recordings} recordings of the `paper` suite "
        f"({runs} per speed and clothing), {units} tracker runs.",
    ]
    if not full:
        lines += ["This is a reduced protocol: fewer runs"
                  + (" and runs cut short" if duration_s else "") + " than the paper's. "
                  "The full one (100 runs per speed, whole 38 m route) is "
                  "`replay protocol --out DIR`."]
    # the report's own title line is replaced by ours
    body = table_md.split("\n", 1)[1] if table_md.startswith("# ") else table_md
    return "\n".join(lines) + "\n" + body.rstrip() + "\n"
