"""The paper's protocol as one command: simulate the ``paper`` suite, run every tracker, Table 1.

The paper (section 3.1) ran 100 simulated runs per walking speed (0.5 and 0.9 m/s) for each
tracker, with the robot following that tracker's own estimate and stopping when it lost the
person. Here the ``paper`` suite of the simulator (``replay.sim.suites``) makes the recordings,
with ``runs`` recordings per speed *and clothing* (trousers, skirt) as the simulator's ``--runs``
counts them, so the default ``runs = 50`` gives the paper's 100 per speed.

Columns: every tracker registered in ``replay.trackers`` (``names()``), plus the documented alg1
variant ``alg1@common`` (``n0_columns = "common"``, ``init.init_sector_deg = 30``, see
docs/protocol.md), or the columns given. A column is ``TRACKER``, a named variant from
:data:`VARIANTS`, or ``TRACKER@LABEL:FIELD=VALUE,...`` with fields of that tracker's config
section (``alg1@t30:theta=30``).

Loops:

- ``open`` (default): one recording per scenario, with the oracle robot following the truth;
  every column replays every recording. ``DIR/recordings/<name>``.
- ``closed``: one recording per scenario *and column*, simulated with that column's tracker (and
  config) driving the robot, which stops while the tracker has no estimate (``replay sim
  --follow``); the column then replays its own recordings, so "distance traveled by robot"
  means what it meant in the paper. ``DIR/recordings/<column>/<name>``.

Both steps run on the batch executor (local processes or Ray), one recording or one
(recording, tracker) per fresh process, and both resume: a finished recording keeps a small
marker (``.<name>.scenario``: its fingerprint and what it cost), and finished units are cached
under ``DIR/units`` (``replay.batch``). ``DIR/protocol.json`` describes the protocol (loop,
columns, how many recordings and units it needs), so ``replay protocol --status DIR`` tells how
far it is from the files alone. A folder holds one protocol: another loop or other settings in
the same folder is an error.

Outputs: ``DIR/results.parquet`` (one row per run and column: ``tracker`` is the column label,
``tracker_base`` the tracker, ``loop`` the loop), ``DIR/report/`` (Table 1 beside the paper's)
and ``DIR/protocol.md``.

Full protocol: ``replay protocol --out DIR`` (200 recordings; 200 per column in open loop),
``replay protocol --closed-loop --out DIR2``. CI-sized: ``--runs 1 --duration-s 2``.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import logging
import pickle
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from replay import __version__
from replay.atomic import atomic_write_bytes, atomic_write_text
from replay.batch import (
    UNIT_MARKER,
    UNITS_DIR,
    Executor,
    LocalExecutor,
    Outcome,
    Unit,
    load_done,
    make_units,
    open_batch,
    replay_unit,
    results_frame,
    run_folders,
    run_units,
    write_results,
)
from replay.config import ReplayConfig, apply_overrides
from replay.errors import ConfigError, ReplayError
from replay.manifest import code_sha256

log = logging.getLogger("replay.protocol")

#: Recordings per speed and clothing that give the paper's 100 runs per speed.
PAPER_RUNS = 50
RECORDINGS_DIR = "recordings"
PROTOCOL_FILE = "protocol.md"
STATE_FILE = "protocol.json"
RESULTS_FILE = "results.parquet"
REPORT_DIR = "report"
STATE_SCHEMA = "replay.protocol/1"
#: Cores the projected wall time is given for (the machine the issue targets).
PROJECTED_CORES = 2


class Loop(enum.StrEnum):
    """Who drives the simulated robot: the oracle (open) or the tracker under test (closed)."""

    OPEN = "open"
    CLOSED = "closed"


@dataclass(frozen=True)
class Column:
    """One column of the table: a tracker, optionally with config overrides of its section."""

    label: str
    tracker: str
    overrides: tuple[str, ...] = ()

    def config(self, cfg: ReplayConfig) -> ReplayConfig:
        """``cfg`` with this column's overrides applied to its tracker's section."""
        return apply_overrides(cfg, [f"{self.tracker}.{o}" for o in self.overrides])

    def spec(self) -> str:
        """The ``-t`` text that gives this column back."""
        if not self.overrides:
            return self.label
        return f"{self.label}:{','.join(self.overrides)}"


#: Named variants, usable as ``-t NAME``. ``alg1@common`` is the variant docs/protocol.md
#: documents: n0 over the columns both patches share, and initialisation within +-30 deg.
VARIANTS: dict[str, Column] = {
    "alg1@common": Column("alg1@common", "alg1", ("n0_columns=common",
                                                  "init.init_sector_deg=30")),
}


def parse_column(spec: str) -> Column:
    """``alg1``, ``alg1@common`` (named), or ``alg1@label:field=value,field=value``."""
    from replay.trackers import names

    text = spec.strip()
    if text in VARIANTS:
        return VARIANTS[text]
    head, sep, tail = text.partition(":")
    tracker, at, label = head.partition("@")
    known = names()
    if tracker not in known:
        raise ConfigError(f"-t {spec!r}: unknown tracker {tracker!r} (known: {', '.join(known)}; "
                          f"variants: {', '.join(VARIANTS)})")
    if at and not label:
        raise ConfigError(f"-t {spec!r}: empty variant label after @")
    if at and not sep:
        raise ConfigError(f"-t {spec!r}: unknown variant (named ones: {', '.join(VARIANTS)}; "
                          f"or give its fields: {head}:FIELD=VALUE,...)")
    overrides = tuple(o.strip() for o in tail.split(",") if o.strip()) if sep else ()
    if sep and not at:
        raise ConfigError(f"-t {spec!r}: a variant needs a label: {tracker}@LABEL:{tail}")
    if sep and not overrides:
        raise ConfigError(f"-t {spec!r}: no FIELD=VALUE after ':'")
    return Column(head, tracker, overrides)


def default_columns() -> list[Column]:
    """Every registered tracker, then the named variants of registered trackers."""
    from replay.trackers import names

    known = list(names())
    return [Column(n, n) for n in known] + [v for v in VARIANTS.values() if v.tracker in known]


def columns_of(specs: Sequence[str] | None) -> list[Column]:
    """The columns of ``-t`` specs (default: :func:`default_columns`), labels unique."""
    cols = [parse_column(s) for s in specs] if specs else default_columns()
    labels = [c.label for c in cols]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise ConfigError(f"column(s) given twice: {', '.join(dup)}")
    return cols


# --------------------------------------------------------------------------- simulation


@dataclass(frozen=True)
class SimOutcome:
    """What came of simulating one recording (the progress callback's view)."""

    name: str
    path: Path | None
    cached: bool = False
    error: str | None = None
    cost: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class SimJob:
    """One recording to make: a scenario, where it goes, and who drives (closed loop)."""

    scenario: Any
    out_dir: Path
    column: str | None = None
    follow_config: Any = None

    @property
    def path(self) -> Path:
        from replay.sim.record import output_path

        return output_path(self.scenario, self.out_dir)


def _marker(path: Path) -> Path:
    return path.with_name(f".{path.name}.scenario")


def steps_file(path: Path) -> Path:
    """Where a closed-loop recording's tracker steps are kept (beside its marker)."""
    return path.with_name(f".{path.name}.steps.pkl")


def _fingerprint(scenario: Any, duration_s: float | None, follow_config: Any = None) -> str:
    # Scenarios and configs are frozen dataclasses of plain values: their repr is stable. A
    # closed-loop recording is the tracker's drive too, so it is made again when the code changes.
    extra = "" if follow_config is None else f"|{follow_config!r}|{code_sha256()}"
    return hashlib.sha256(f"{scenario!r}|{duration_s!r}{extra}".encode()).hexdigest()


def read_marker(path: Path) -> dict[str, Any] | None:
    """A recording's marker: ``fingerprint`` and, when known, ``cpu_s``, ``wall_s``, ``sim_s``,
    ``renderer``. None when there is none."""
    try:
        text = _marker(path).read_text()
    except OSError:
        return None
    try:
        data = json.loads(text)
    except ValueError:
        return {"fingerprint": text.strip()}  # an older plain-text marker
    return data if isinstance(data, dict) else None


def _is_current(job: SimJob, duration_s: float | None) -> bool:
    """Whether ``job``'s recording exists and its marker matches the job."""
    marker = read_marker(job.path)
    return (job.path.exists() and marker is not None and marker.get("fingerprint")
            == _fingerprint(job.scenario, duration_s, job.follow_config))


def simulate_one(scenario: Any, out_dir: Path, duration_s: float | None, fingerprint: str,
                 renderer: str = "auto", follow_config: Any = None) -> dict[str, Any]:
    """Simulate one scenario in this (fresh) process; returns its path and cost, or an error.

    ``fingerprint`` comes from the parent, so the marker matches the parent's view of the
    scenario even if this process unpickles it into a newer version of the class.
    """
    from replay.sim.record import simulate

    # one thread for llvmpipe too: every executor starts its workers with pin_threads()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    closed = follow_config is not None
    try:
        result = simulate(scenario, out_dir, duration_s=duration_s, renderer=renderer,
                          follow_config=follow_config, keep_steps=closed)
    except ReplayError as err:
        return {"error": str(err)}
    cost = {"cpu_s": time.process_time() - cpu0, "wall_s": time.perf_counter() - wall0,
            "sim_s": result.duration_s, "renderer": result.renderer}
    if closed:  # before the marker: a recording counts as made with its steps
        atomic_write_bytes(steps_file(result.path), pickle.dumps(
            {"fingerprint": fingerprint, "steps": result.steps}, protocol=5))
    atomic_write_text(_marker(result.path), json.dumps({"fingerprint": fingerprint, **cost}))
    return {"path": str(result.path), "cost": cost}


def sim_jobs(out: Path, *, loop: Loop, columns: Sequence[Column], runs: int, seed: int,
             cfg: ReplayConfig) -> list[SimJob]:
    """The recordings a protocol needs, in a stable order: run by run, each run over the four
    speed and clothing combinations, so that a protocol stopped part-way has the same share of
    each combination."""
    from replay.sim.suites import suite

    scenarios = sorted(suite("paper", runs=runs, seed=seed), key=lambda sc: sc.seed)
    rec_dir = out / RECORDINGS_DIR
    if loop is Loop.OPEN:
        return [SimJob(sc, rec_dir) for sc in scenarios]
    jobs = []
    for col in columns:
        follow = col.config(cfg).tracker(col.tracker)
        for sc in scenarios:
            driven = dataclasses.replace(sc, robot=dataclasses.replace(sc.robot,
                                                                       follow=col.tracker))
            jobs.append(SimJob(driven, rec_dir / col.label, col.label, follow))
    return jobs


def discard_stale(path: Path) -> None:
    """Remove a recording that is not current (made for another scenario, run length or
    tracker config, or cut off by a kill) with its marker and steps, so it is made again: the
    recordings folder is the protocol's own cache."""
    for p in (_marker(path), steps_file(path)):  # the marker first: no half-current state
        p.unlink(missing_ok=True)
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


def simulate_jobs(jobs: Sequence[SimJob], *, duration_s: float | None, executor: Executor,
                  renderer: str = "auto", on_start: Callable[..., None] | None = None,
                  on_outcome: Callable[[Any], None] | None = None) -> list[str]:
    """Make the recordings of ``jobs`` not made yet; returns the errors."""
    from replay.sim.render import resolve

    todo = [j for j in jobs if not _is_current(j, duration_s)]
    if on_start is not None:
        on_start(len(todo), len(jobs) - len(todo), label="simulate")
    # resolved once here: the EGL probe runs in one child, and workers inherit its answer
    drawn = resolve(renderer).value if todo else renderer
    errors = []
    args = []
    for j in todo:
        j.out_dir.mkdir(parents=True, exist_ok=True)
        discard_stale(j.path)
        args.append((j.scenario, j.out_dir, duration_s,
                     _fingerprint(j.scenario, duration_s, j.follow_config), drawn,
                     j.follow_config))
    for k, result in executor.map(simulate_one, args):
        job = todo[k]
        name = job.scenario.name if job.column is None else f"{job.column}/{job.scenario.name}"
        if isinstance(result, BaseException):
            error: str | None = f"{name}: simulation failed: {type(result).__name__}: {result}"
        else:
            error = result.get("error")
        if error:
            errors.append(error)
        if on_outcome is not None:
            on_outcome(SimOutcome(name, None if error else job.path, error=error,
                                  cost=None if error else result.get("cost")))
    for e in errors:
        log.warning("%s", e)
    return errors


def simulate_suite(out_dir: Path, *, runs: int, duration_s: float | None, seed: int,
                   executor: Executor, renderer: str = "auto",
                   on_start: Callable[..., None] | None = None,
                   on_outcome: Callable[[Any], None] | None = None
                   ) -> tuple[list[Path], list[str]]:
    """Write the paper suite's recordings (oracle robot) into ``out_dir``, skipping those made."""
    from replay.sim.suites import suite

    jobs = [SimJob(sc, Path(out_dir)) for sc in suite("paper", runs=runs, seed=seed)]
    errors = simulate_jobs(jobs, duration_s=duration_s, executor=executor, renderer=renderer,
                           on_start=on_start, on_outcome=on_outcome)
    done = [j.path for j in jobs if _is_current(j, duration_s)]
    if len(done) < len(jobs) and not errors:
        errors.append(f"{len(jobs) - len(done)} recording(s) do not match their scenario")
    return done, errors


# --------------------------------------------------------------------------- units


def recorded_steps(unit: Unit) -> Any:
    """The closed-loop simulation's own steps for ``unit``, or None (open loop; another frames
    config than the simulator's pairing; no or an unreadable steps file).

    The file is the protocol's own cache, written by :func:`simulate_one` beside the recording.
    """
    from replay.config import FramesConfig

    if unit.extra.get("loop") != Loop.CLOSED.value or unit.config().frames != FramesConfig():
        return None
    path = Path(unit.recording)
    try:
        data = pickle.loads(steps_file(path).read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
        return None
    marker = read_marker(path) or {}
    if not isinstance(data, dict) or data.get("fingerprint") != marker.get("fingerprint"):
        return None  # steps of another simulation of this name
    return data.get("steps")


def protocol_unit(unit: Unit, out_dir: Path) -> dict[str, Any]:
    """``replay_unit`` plus the column label, the loop and what the unit cost (CPU, wall).

    In closed loop the tracker already ran inside the simulation, on the frames of the
    recording: its kept steps are scored instead of running it again (``steps`` is
    ``recorded``); steps that do not fit the frames are dropped and the tracker runs
    (``replayed``).
    """
    from replay.stepping import StepsMismatchError

    cpu0, wall0 = time.process_time(), time.perf_counter()
    steps = recorded_steps(unit)
    row: dict[str, Any] | None = None
    if steps is not None:
        try:
            row = replay_unit(unit, out_dir, recorded=steps)
        except StepsMismatchError as err:
            log.warning("%s: %s; running the tracker", unit.name, err)
            for child in Path(out_dir).iterdir():
                shutil.rmtree(child) if child.is_dir() else child.unlink()
    used = "recorded" if row is not None else "replayed"
    if row is None:
        row = replay_unit(unit, out_dir)
    row.update(unit_cpu_s=time.process_time() - cpu0, unit_wall_s=time.perf_counter() - wall0,
               steps=used)
    row.update({k: v for k, v in unit.extra.items() if k in ("label", "loop")})
    return row


@dataclass(frozen=True)
class UnitDone:
    """One finished (or failed) unit, for progress callbacks: its column and results row."""

    label: str
    row: Mapping[str, Any] | None
    cached: bool
    error: str | None


# --------------------------------------------------------------------------- the protocol


@dataclass(frozen=True)
class ProtocolResult:
    """A finished protocol run."""

    out_dir: Path
    loop: Loop
    columns: list[Column]
    recordings: list[Path]
    results: Any  # pandas DataFrame, one row per (recording, column)
    report_dir: Path
    markdown: str
    errors: list[str]


def _state(out: Path, *, loop: Loop, columns: Sequence[Column], runs: int,
           duration_s: float | None, seed: int, jobs: Sequence[SimJob]) -> dict[str, Any]:
    sim_s = sum(min(j.scenario.duration_s, duration_s or j.scenario.duration_s) for j in jobs)
    units = len(jobs) if loop is Loop.CLOSED else len(jobs) * len(columns)
    # each recording's expected marker: --status tells a current recording from a stale one
    # (another tracker config) without the config itself
    expected = {j.path.relative_to(out).as_posix(): _fingerprint(j.scenario, duration_s,
                                                                 j.follow_config) for j in jobs}
    return {"schema": STATE_SCHEMA, "loop": loop.value, "runs": runs, "duration_s": duration_s,
            "seed": seed, "columns": [c.spec() for c in columns], "recordings": len(jobs),
            "units": units, "simulated_s": sim_s, "replay_version": __version__,
            "expected": expected}


def _check_state(out: Path, state: Mapping[str, Any]) -> None:
    """A folder holds one protocol: refuse another loop or other settings in it."""
    path = out / STATE_FILE
    try:
        old = json.loads(path.read_text())
    except FileNotFoundError:
        return
    except (OSError, ValueError) as err:
        raise ConfigError(f"unreadable protocol state: {err}", path=path) from err
    keys = ("loop", "runs", "duration_s", "seed")
    diff = [f"{k} {old.get(k)!r} -> {state[k]!r}" for k in keys if old.get(k) != state[k]]
    if diff:
        raise ConfigError(f"this folder holds another protocol ({'; '.join(diff)}); use "
                          f"another --out", path=out)


def run_protocol(out_dir: str | Path, *, runs: int = PAPER_RUNS, duration_s: float | None = None,
                 seed: int = 0, cfg: ReplayConfig | None = None,
                 executor: Executor | None = None,
                 columns: Sequence[Column] | None = None,
                 loop: Loop | str = Loop.OPEN, renderer: str = "auto",
                 on_start: Callable[..., None] | None = None,
                 on_outcome: Callable[[Any], None] | None = None) -> ProtocolResult:
    """Simulate, replay and report the paper's protocol into ``out_dir`` (see the module doc).

    ``on_start(to_run, cached, label=...)`` opens each stage (``simulate``, then ``replay``);
    ``on_outcome`` gets a :class:`SimOutcome` per recording made, then a :class:`UnitDone` per
    unit (cached ones first, at the start of the replay stage).
    """
    out = Path(out_dir)
    which = Loop(loop)
    cfg = cfg or ReplayConfig()
    cols = list(columns) if columns is not None else default_columns()
    if not cols:
        raise ConfigError("no tracker to run")
    jobs = sim_jobs(out, loop=which, columns=cols, runs=runs, seed=seed, cfg=cfg)
    state = _state(out, loop=which, columns=cols, runs=runs, duration_s=duration_s, seed=seed,
                   jobs=jobs)
    out.mkdir(parents=True, exist_ok=True)
    _check_state(out, state)
    atomic_write_text(out / STATE_FILE, json.dumps(state, indent=1) + "\n")
    own = executor is None
    ex = executor or LocalExecutor()
    try:
        sim_errors = simulate_jobs(jobs, duration_s=duration_s, executor=ex, renderer=renderer,
                                   on_start=on_start, on_outcome=on_outcome)
        made = [j for j in jobs if _is_current(j, duration_s)]
        if not made:
            raise ReplayError(f"no recording was simulated; first error: "
                              f"{sim_errors[0] if sim_errors else 'none'}", path=out)
        units = _units(out, made, cols, cfg, which)
        # the units of this plan: --status counts these, not the stale ones beside them (a
        # recording simulated again, another config)
        state = {**state, "unit_keys": sorted(u.key for u in units)}
        atomic_write_text(out / STATE_FILE, json.dumps(state, indent=1) + "\n")
        outcomes = _run_units(units, ex, on_start, on_outcome)
    finally:
        if own:
            ex.close()
    df = results_frame(outcomes, out)
    unit_errors = [o.error for o in outcomes if o.error]
    if not len(df):
        raise ReplayError(f"no unit finished; first error: {unit_errors[0]}", path=out)
    df = df.rename(columns={"tracker": "tracker_base"})
    df.insert(df.columns.get_loc("tracker_base"), "tracker", df.pop("label"))
    report = protocol_report(df, out, out / REPORT_DIR, cols)
    df = with_run_fields(df, report.corpus.runs)
    renderers = _renderers(made)
    write_results(df, out / RESULTS_FILE, cfg, {u.name: u.recording_sha256 for u in units},
                  extra={"protocol": {**{k: v for k, v in state.items()
                                         if k not in ("expected", "unit_keys")},
                                      "renderers": renderers}})
    text = protocol_markdown(report.markdown(), runs=runs, duration_s=duration_s, seed=seed,
                             recordings=len(made), units=len(df), loop=which, columns=cols,
                             renderers=renderers)
    atomic_write_text(out / PROTOCOL_FILE, text)
    atomic_write_text(out / REPORT_DIR / "table1.md", text)  # the report says which loop, too
    return ProtocolResult(out, which, cols, [j.path for j in made], df, out / REPORT_DIR, text,
                          sim_errors + unit_errors)


def _units(out: Path, made: Sequence[SimJob], cols: Sequence[Column], cfg: ReplayConfig,
           loop: Loop) -> list[Unit]:
    """The units of every column, run by run (each recording's columns together), so that a
    protocol stopped part-way has every column on the same recordings."""
    recordings = open_batch([j.path for j in made], out)
    by_path = {r.path.resolve(): r for r in recordings}
    order = {j.path.resolve(): k for k, j in enumerate(made)}
    units: list[tuple[int, int, Unit]] = []
    for c, col in enumerate(cols):
        mine = [by_path[j.path.resolve()] for j in made
                if loop is Loop.OPEN or j.column == col.label]
        units += [(order[Path(u.recording).resolve()], c, u) for u in make_units(
            mine, [col.tracker], col.config(cfg), out / UNITS_DIR,
            extra={"label": col.label, "loop": loop.value})]
    return [u for _, _, u in sorted(units, key=lambda t: t[:2])]


def _run_units(units: Sequence[Unit], ex: Executor, on_start: Callable[..., None] | None,
               on_outcome: Callable[[Any], None] | None) -> list[Outcome]:
    cached = [(u, load_done(u)) for u in units]
    if on_start is not None:
        on_start(sum(r is None for _, r in cached), sum(r is not None for _, r in cached),
                 label="replay")
    if on_outcome is not None:
        for u, record in cached:
            if record is not None:
                on_outcome(UnitDone(str(u.extra["label"]), record["row"], True, None))

    def done(o: Outcome) -> None:
        if on_outcome is not None:
            on_outcome(UnitDone(str(o.unit.extra["label"]), o.row, False, o.error))

    return run_units(units, ex, unit_fn=protocol_unit, on_outcome=done)


def _renderers(made: Sequence[SimJob]) -> dict[str, int]:
    out: dict[str, int] = {}
    for j in made:
        r = str((read_marker(j.path) or {}).get("renderer", "unknown"))
        out[r] = out.get(r, 0) + 1
    return out


def with_run_fields(df: Any, runs: Sequence[Mapping[str, Any]]) -> Any:
    """``df`` with every field of its rescored runs (``protocol_report``) that it lacks:
    CLEAR MOT counts, the cause of each false positive and loss, the target's speed. With them
    ``results.parquet`` alone gives Table 1 (``replay protocol --merge``); ``run_dir`` is left
    out, a path on this machine."""
    import pandas as pd

    have = set(df.columns) | {"run_dir"}
    keys = [k for r in runs for k in r if k not in have]
    keys = list(dict.fromkeys(keys))
    if not keys:
        return df
    extra = pd.DataFrame([{"recording": r["recording"], "tracker": r["tracker"],
                           **{k: r.get(k) for k in keys}} for r in runs])
    return df.merge(extra, on=["recording", "tracker"], how="left", validate="one_to_one")


def protocol_report(df: Any, root: Path, report_dir: Path, columns: Sequence[Column]) -> Any:
    """Table 1 of the protocol's results, one column block per protocol column, beside the
    paper's; the runs are scored again from their tables (replay.corpus)."""
    import pandas as pd

    from replay.corpus import CorpusScore, aggregate, score_corpus
    from replay.report import build_report
    from replay.report import write_report as write_tables

    runs: list[dict[str, Any]] = []
    dis: list[dict[str, Any]] = []
    frames: dict[str, Any] = {}
    for col in columns:
        part = df[df["tracker"] == col.label]
        if not len(part):
            continue
        corpus = score_corpus(run_folders(part, root), [col.tracker], group_by="speed",
                              keep_frames=True)
        for r in corpus.runs:
            runs.append({**r, "tracker": col.label, "tracker_base": col.tracker})
        dis += [{**d, "tracker": col.label} for d in corpus.disagreements]
        if col.tracker in corpus.frames:
            frames[col.label] = corpus.frames[col.tracker]
    merged = CorpusScore("speed", runs, aggregate(runs, "speed"), dis,
                         {k: pd.DataFrame(v) for k, v in frames.items()})
    report = build_report(merged, paper_reference=True)
    write_tables(report, report_dir)
    return report


def seeds_of(parts: Sequence[tuple[int, int]]) -> list[int]:
    """The suite seeds that protocols of (seed, runs) covered, sorted."""
    return sorted(s for first, n in parts for s in range(first, first + n))


def seeds_per_column(parts: Sequence[tuple[int, int]], labels: Sequence[Sequence[str]],
                     columns: Sequence[Column]) -> list[list[int]]:
    """Per column, the seeds of the parts (seed, runs) whose column labels include it."""
    return [seeds_of([p for p, own in zip(parts, labels, strict=True) if c.label in own])
            for c in columns]


def full_scale(per_column: Sequence[Sequence[int]], duration_s: float | None) -> bool:
    """Whether merged parts are the paper's whole protocol: every column has seeds 0 to
    PAPER_RUNS - 1, over the whole route."""
    return all(list(s) == list(range(PAPER_RUNS)) for s in per_column) and duration_s is None


def protocol_markdown(table_md: str, *, runs: int, duration_s: float | None, seed: int,
                      recordings: int, units: int, loop: Loop | str = Loop.OPEN,
                      columns: Sequence[Column] = (), renderers: Mapping[str, int] | None = None,
                      parts: Sequence[tuple[int, int]] = (), notes: Sequence[str] = (),
                      part_columns: Sequence[Sequence[str]] = ()) -> str:
    """The report table with how it was made (loop, columns, renderer) and the full command.

    ``parts``: the (seed, runs) of each protocol merged into this one (``--merge``); then
    ``runs`` and ``seed`` are not used, and ``part_columns`` (the column labels of each part,
    when they differ) says which seeds each column has. ``notes``: lines to add after the
    header.
    """
    which = Loop(loop)
    loop_flag = " --closed-loop" if which is Loop.CLOSED else ""
    tail = (f" --duration-s {duration_s:g}" if duration_s else "") + "".join(
        f" -t '{c.spec()}'" for c in columns)
    if parts:
        labels = [list(c) for c in part_columns] or [[c.label for c in columns]] * len(parts)
        per_column = seeds_per_column(parts, labels, columns) or [seeds_of(parts)]
        runs = min(len(s) for s in per_column)
        full = full_scale(per_column, duration_s)
        split = any(own != labels[0] for own in labels)
        ranges = ", ".join((f"{first}-{first + n - 1}" if n > 1 else f"{first}")
                           + (f" ({', '.join(own)})" if split else "")
                           for (first, n), own in sorted(zip(parts, labels, strict=True)))
        plural = "s" if len(parts) != 1 else ""
        made = (f"Merged by `replay protocol --merge` from {len(parts)} part{plural}, each "
                f"`replay protocol{loop_flag} --runs R --seed S{tail} --out DIR`, for seeds "
                f"{ranges}")
    else:
        full = runs == PAPER_RUNS and duration_s is None
        made = (f"Made by `replay protocol{loop_flag} --runs {runs}"
                + (f" --seed {seed}" if seed else "") + f"{tail} --out DIR`")
    driven = ("closed loop: each column's tracker drove the robot in its own recordings, and "
              "the robot stopped while the tracker had no estimate" if which is Loop.CLOSED
              else "open loop: an oracle robot followed the truth, and every column replayed "
              "the same recordings")
    lines = [
        f"# The paper's protocol (simulated, {which.value} loop)", "",
        f"{made}: {recordings} recordings of the `paper` suite ({runs} per speed and "
        f"clothing), {units} tracker runs; {driven}.",
    ]
    if columns:
        lines.append("Columns: " + ", ".join(
            f"`{c.label}`" + (f" ({c.tracker} with {', '.join(c.overrides)})" if c.overrides
                              else "") for c in columns) + ".")
    if renderers:
        lines.append("Camera renderer: " + ", ".join(f"{k} ({v} recordings)"
                                                    for k, v in sorted(renderers.items())) + ".")
    if not full:
        lines += ["This is a reduced protocol: fewer runs"
                  + (" and runs cut short" if duration_s else "") + " than the paper's. "
                  f"The full one (100 runs per speed, whole 38 m route) is "
                  f"`replay protocol{loop_flag} --out DIR`, or its parts merged."]
    lines += list(notes)
    # the report's own title line is replaced by ours
    body = table_md.split("\n", 1)[1] if table_md.startswith("# ") else table_md
    return "\n".join(lines) + "\n" + body.rstrip() + "\n"


# --------------------------------------------------------------------------- status


@dataclass(frozen=True)
class ProtocolStatus:
    """How far a protocol folder is, read from its files only."""

    out_dir: Path
    state: Mapping[str, Any]
    recordings_done: int
    units_done: int
    mu: dict[str, float]  # running mu per column over its finished units
    runs_per_column: dict[str, int]
    sim_cpu_s_per_sim_s: float | None  # simulation CPU seconds per simulated second
    unit_cpu_s: float | None  # mean CPU seconds of a replay unit
    remaining_cpu_s: float | None
    finished: bool

    @property
    def projected_hours(self) -> float | None:
        """Wall hours left on :data:`PROJECTED_CORES` cores at the measured costs."""
        if self.remaining_cpu_s is None:
            return None
        return self.remaining_cpu_s / PROJECTED_CORES / 3600.0


def protocol_status(out_dir: str | Path) -> ProtocolStatus:
    """Read ``DIR/protocol.json``, the recording markers and the unit markers; run nothing."""
    from replay.batch import mu_of

    out = Path(out_dir)
    path = out / STATE_FILE
    try:
        state = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError("not a protocol folder (no protocol.json)", path=out) from None
    except (OSError, ValueError) as err:
        raise ConfigError(f"unreadable protocol state: {err}", path=path) from err
    markers = []
    expected = state.get("expected")
    for m in sorted((out / RECORDINGS_DIR).rglob(".*.scenario")):
        rec = m.with_name(m.name[1:-len(".scenario")])
        data = read_marker(rec)
        if not rec.exists() or data is None:
            continue
        if isinstance(expected, dict) and expected.get(
                rec.relative_to(out).as_posix()) != data.get("fingerprint"):
            continue  # stale (another config or run length): the next run makes it again
        markers.append(data)
    rows: list[dict[str, Any]] = []
    planned = state.get("unit_keys")
    keys = set(planned) if isinstance(planned, list) else None
    for unit_json in sorted((out / UNITS_DIR).glob(f"*/{UNIT_MARKER}")):
        try:
            record = json.loads(unit_json.read_text())
        except (OSError, ValueError):
            continue
        if not isinstance(record, dict):
            continue
        if keys is not None and record.get("key") not in keys:
            continue  # stale: a unit of a recording made again, or of another config
        row = record.get("row")
        if isinstance(row, dict) and row.get("loop", state.get("loop")) == state.get("loop"):
            rows.append(row)
    by_label: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_label.setdefault(str(row.get("label", row.get("tracker"))), []).append(row)
    mus = {k: mu_of(v) for k, v in sorted(by_label.items())}
    sim_cpu = [float(m["cpu_s"]) for m in markers if "cpu_s" in m]
    sim_s = [float(m["sim_s"]) for m in markers if "cpu_s" in m]
    rate = sum(sim_cpu) / sum(sim_s) if sim_cpu and sum(sim_s) > 0 else None
    unit_costs = [float(r["unit_cpu_s"]) for r in rows if r.get("unit_cpu_s") is not None]
    unit_cpu = sum(unit_costs) / len(unit_costs) if unit_costs else None
    n_rec, n_units = int(state.get("recordings", 0)), int(state.get("units", 0))
    left_rec, left_units = max(0, n_rec - len(markers)), max(0, n_units - len(rows))
    remaining = None
    if rate is not None and unit_cpu is not None:
        sim_left = float(state.get("simulated_s", 0.0)) * left_rec / max(n_rec, 1)
        remaining = sim_left * rate + left_units * unit_cpu
    elif not left_rec and not left_units:
        remaining = 0.0
    return ProtocolStatus(out, state, len(markers), len(rows), mus,
                          {k: len(v) for k, v in by_label.items()}, rate, unit_cpu, remaining,
                          finished=(out / PROTOCOL_FILE).is_file() and not left_units)
