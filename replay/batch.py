"""Corpora at scale: (recording, tracker, config) units on local processes or Ray, cached on disk.

Why one unit per fresh process (DESIGN 6): OpenCV's TrackerMIL draws from a process-wide random
state, so a tracker's output would depend on what ran before it in the same process. Every unit
therefore runs in a process of its own: locally a pool with ``max_tasks_per_child=1`` whose
processes are forked from a fork server that only imported the libraries
(``replay.worker_preload``), on Ray ``@ray.remote(max_calls=1)`` tasks that each spawn a plain
child. The result of a unit depends only on its inputs, so ``--workers 1``, ``--workers N`` and
Ray give identical results.

Cache layout under the batch folder ``DIR``:

* ``units/<key>/``: one finished unit (the runner's outputs and ``unit.json``, its done marker,
  holding the unit's key and its results row). A unit is run in ``units/.tmp-<key>-<pid>/`` and
  renamed into place only when it is complete, so an interrupted batch leaves no half unit and a
  rerun skips every unit whose folder exists.
* ``hashes.json``: recording SHA-256 by absolute path, size and mtime, so a recording is hashed
  once, not once per unit or per batch.

A unit's key is the SHA-256 of the recording hash, the tracker, its effective config, the frames
and scoring configs, the seed, the replay version and the code (``manifest.code_sha256``): change
any of them and the unit reruns.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import glob
import hashlib
import json
import logging
import math
import multiprocessing
import os
import shutil
import traceback
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from replay import __version__
from replay.atomic import atomic_path, atomic_write_text
from replay.config import ReplayConfig, config_hash, replay_config_from_dict, to_dict
from replay.errors import OutputError, ReplayError, SourceError
from replay.manifest import code_sha256, recording_files, recording_hash
from replay.threads import pin_threads

log = logging.getLogger("replay.batch")

#: Suffixes of single-file recordings (a ROS 2 bag folder is recognised by its metadata.yaml).
RECORDING_SUFFIXES = (".bag", ".mcap", ".db3")
UNIT_MARKER = "unit.json"
UNITS_DIR = "units"
HASHES_FILE = "hashes.json"
RESULTS_FILE = "results.parquet"

# --------------------------------------------------------------------------- recordings


def _is_bag_folder(p: Path) -> bool:
    return p.is_dir() and (p / "metadata.yaml").is_file()


def _is_recording(p: Path) -> bool:
    return _is_bag_folder(p) or (p.is_file() and p.suffix.lower() in RECORDING_SUFFIXES)


def _expand_folder(folder: Path) -> list[Path]:
    """Recordings below ``folder``; a bag folder is one recording and is not descended into."""
    found: list[Path] = []
    for entry in sorted(folder.iterdir()):
        if _is_bag_folder(entry):
            found.append(entry)
        elif entry.is_dir():
            found.extend(_expand_folder(entry))
        elif _is_recording(entry):
            found.append(entry)
    return found


def expand_paths(paths: Sequence[str | Path]) -> list[Path]:
    """Turn recordings, folders of recordings and globs into a sorted list of recordings.

    Raises:
        SourceError: a path that does not exist, matches nothing, or holds no recording.
    """
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.exists():
            candidates = [p]
        elif glob.has_magic(str(raw)):
            candidates = [Path(m) for m in sorted(glob.glob(str(raw), recursive=True))]
            if not candidates:
                raise SourceError("the pattern matches nothing", path=raw)
        else:
            raise SourceError("no such file or folder", path=raw)
        found: list[Path] = []
        for c in candidates:
            if _is_recording(c):
                found.append(c)
            elif c.is_dir():
                found.extend(_expand_folder(c))
        if not found:
            raise SourceError(
                f"no recording here (expected {', '.join(RECORDING_SUFFIXES)} files or bag "
                "folders with metadata.yaml)", path=raw)
        out.extend(found)
    unique = {f.resolve(): f for f in out}
    return [unique[k] for k in sorted(unique)]


@dataclass(frozen=True)
class Recording:
    """A recording of a batch, hashed once."""

    path: Path
    name: str
    sha256: str


def _stat_key(path: Path) -> tuple[int, int]:
    files = recording_files(path)
    stats = [f.stat() for f in files]
    return sum(s.st_size for s in stats), max((s.st_mtime_ns for s in stats), default=0)


def hash_recordings(paths: Sequence[Path], cache_file: Path | None = None) -> list[Recording]:
    """Hash each recording, reusing ``cache_file`` entries whose size and mtime still match."""
    cache: dict[str, Any] = {}
    if cache_file is not None and cache_file.is_file():
        try:
            cache = json.loads(cache_file.read_text())
        except (OSError, ValueError):
            log.warning("%s: unreadable hash cache, hashing again", cache_file)
    changed = False
    out = []
    for p in paths:
        key = str(p.resolve())
        size, mtime_ns = _stat_key(p)
        entry = cache.get(key)
        if (isinstance(entry, dict) and entry.get("size") == size
                and entry.get("mtime_ns") == mtime_ns and isinstance(entry.get("sha256"), str)):
            sha = entry["sha256"]
        else:
            sha = recording_hash(p)
            cache[key] = {"size": size, "mtime_ns": mtime_ns, "sha256": sha}
            changed = True
        out.append(Recording(p, recording_name(p), sha))
    if cache_file is not None and changed:
        atomic_write_text(cache_file, json.dumps(cache, indent=1, sort_keys=True))
    return unique_names(out)


def unique_names(recordings: Sequence[Recording]) -> list[Recording]:
    """Recordings whose names would collide (``x.bag`` and ``x.mcap`` are both ``x``) keep their
    file names instead, as their run folders do, so every row of the results says which it is."""
    seen = Counter(r.name for r in recordings)
    return [dataclasses.replace(r, name=r.path.name) if seen[r.name] > 1 else r
            for r in recordings]


def recording_name(path: Path) -> str:
    """The recording's name as the runner uses it: the file stem or the bag folder's name."""
    return path.name if path.is_dir() else path.stem


def group_fields(name: str, summary: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``speed``, ``clothing``, ``scenario``, ``group`` as ``replay score`` groups them, plus
    ``speed_mps``."""
    from replay.corpus import group_keys

    groups: dict[str, Any] = dict(group_keys(name, summary or {}))
    try:
        groups["speed_mps"] = float(groups["speed"])
    except (TypeError, ValueError):
        groups["speed_mps"] = math.nan
    return groups


# --------------------------------------------------------------------------- units


@dataclass(frozen=True)
class Unit:
    """One (recording, tracker, config) triple. Picklable: the config travels as plain data."""

    recording: Path
    name: str
    recording_sha256: str
    tracker: str
    config_data: Mapping[str, Any]
    key: str
    out_dir: Path
    extra: Mapping[str, Any] = field(default_factory=dict)

    def config(self) -> ReplayConfig:
        return replay_config_from_dict(self.config_data)


def unit_key(recording_sha256: str, tracker: str, cfg: ReplayConfig, *,
             annotations_sha256: str | None = None) -> str:
    """The cache key of a unit: everything its outputs depend on (annotations score runs too,
    and the code: a folder resumed after the trackers changed runs its units again)."""
    payload = {
        "recording_sha256": recording_sha256,
        "annotations_sha256": annotations_sha256,
        "tracker": tracker,
        "tracker_config": to_dict(cfg.tracker(tracker)),
        "frames": to_dict(cfg.frames),
        "scoring": to_dict(cfg.scoring),
        "seed": cfg.seed,
        "replay_version": __version__,
        "code_sha256": code_sha256(),
    }
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def annotations_hash(recording: Path) -> str | None:
    """SHA-256 of the recording's annotation sidecar, None when it has none."""
    from replay.annotations import sidecar_path

    try:
        return hashlib.sha256(sidecar_path(recording).read_bytes()).hexdigest()
    except FileNotFoundError:
        return None


def make_units(recordings: Sequence[Recording], trackers: Sequence[str], cfg: ReplayConfig,
               units_dir: Path, *, extra: Mapping[str, Any] | None = None) -> list[Unit]:
    """The units of ``recordings`` x ``trackers`` under one config, in a stable order."""
    data = to_dict(cfg)
    for t in trackers:
        cfg.tracker(t)  # an unknown tracker is a ConfigError before anything runs
    units = []
    for rec in recordings:
        ann = annotations_hash(rec.path)
        for t in trackers:
            key = unit_key(rec.sha256, t, cfg, annotations_sha256=ann)
            units.append(Unit(rec.path, rec.name, rec.sha256, t, data, key,
                              units_dir / key[:32], dict(extra or {})))
    return units


UnitFn = Callable[[Unit, Path], dict[str, Any]]


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}_{k}" if prefix else str(k), v, out)
    elif isinstance(value, list | tuple):
        out[prefix] = json.dumps(value, default=str)
    else:
        out[prefix] = value


def replay_unit(unit: Unit, out_dir: Path, recorded: Sequence[Any] | None = None
                ) -> dict[str, Any]:
    """Run one unit through ``run_replay`` (no sinks) into ``out_dir``; return its results row.

    ``recorded``: the tracker's steps computed before (``run_replay``'s ``recorded``).
    """
    from replay.runner import run_replay

    cfg = unit.config()
    # This process is already fresh and runs one tracker: no second process inside (DESIGN 6).
    result = run_replay(unit.recording, [unit.tracker], cfg, out_dir=out_dir, sinks=(),
                        isolate=False, recording_sha256=unit.recording_sha256,
                        recorded=None if recorded is None else {unit.tracker: recorded})
    tsum = result.summary["trackers"][unit.tracker]
    row: dict[str, Any] = group_fields(unit.name, result.summary)
    row.update(scored=tsum.get("scored", True), source=tsum.get("source"))
    row.update(tsum.get("paper", {}))
    _flatten("", tsum.get("continuous", {}), row)
    row["frames"] = result.summary.get("recording", {}).get("frames")
    row["duration_s"] = result.summary.get("recording", {}).get("duration_s")
    row["tables"] = json.dumps({k: os.path.relpath(v, out_dir) for k, v in result.tables.items()})
    return row


@dataclass(frozen=True)
class Outcome:
    """What came of one unit: its results row, or an error."""

    unit: Unit
    row: dict[str, Any] | None
    cached: bool = False
    error: str | None = None


#: The module the local fork server imports once for all its units (see its docstring).
PRELOAD = "replay.worker_preload"


def unit_context(preload: bool = True) -> Any:
    """The multiprocessing context of local units: forked from a preloaded fork server.

    Every unit still gets a process of its own that ran nothing before it; only the imports are
    shared. Where there is no fork server (not POSIX), or ``preload`` is False, units are
    spawned (each a new interpreter).
    """
    if not preload or "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([PRELOAD])
    return ctx


def single_threaded() -> None:
    """Process initialiser: a unit runs on one core (workers, not threads, give parallelism)."""
    pin_threads()


def execute_unit(unit: Unit, fn: UnitFn = replay_unit) -> dict[str, Any]:
    """Run ``fn`` for ``unit`` in this process and commit its folder; return its done record.

    Errors come back as a record with ``error`` set, so one bad recording never stops a batch.
    """
    import cv2

    cv2.setNumThreads(1)
    final = Path(unit.out_dir)
    tmp = final.parent / f".tmp-{final.name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        row = fn(unit, tmp)
    except ReplayError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        return {"key": unit.key, "error": str(err)}
    except Exception as err:  # a bug in one unit must not lose the batch's other results
        shutil.rmtree(tmp, ignore_errors=True)
        detail = traceback.format_exception_only(type(err), err)[-1].strip()
        return {"key": unit.key, "error": f"{unit.recording} [{unit.tracker}]: {detail}"}
    record = {"key": unit.key, "row": row}
    atomic_write_text(tmp / UNIT_MARKER, json.dumps(record, sort_keys=True, default=_json_default))
    try:
        os.replace(tmp, final)
    except OSError:
        if not (final / UNIT_MARKER).is_file():  # a stale folder without a marker: replace it
            shutil.rmtree(final, ignore_errors=True)
            os.replace(tmp, final)
        else:  # another batch on the same folder finished it first
            shutil.rmtree(tmp, ignore_errors=True)
    return record


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "item"):  # numpy scalars
        return obj.item()
    return str(obj)


def load_done(unit: Unit) -> dict[str, Any] | None:
    """The done record of ``unit`` when it finished earlier, else None."""
    marker = Path(unit.out_dir) / UNIT_MARKER
    try:
        record = json.loads(marker.read_text())
    except (OSError, ValueError):
        return None
    if record.get("key") != unit.key or not isinstance(record.get("row"), dict):
        return None
    return record


def process_alive(pid: int) -> bool:
    """Whether ``pid`` runs. A zombie does not: a killed batch's workers can stay zombies for
    good where the machine's init does not reap orphans (containers)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True  # no procfs: the signal said it exists
    return stat.rpartition(")")[2].split()[:1] != ["Z"]


def remove_stale(units_dir: Path) -> None:
    """Remove the temp folders of units whose process is gone (a killed batch leaves them)."""
    for tmp in units_dir.glob(".tmp-*"):
        try:
            pid = int(tmp.name.rsplit("-", 1)[1])
        except (ValueError, IndexError):
            continue
        if not process_alive(pid):
            shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------- executors


class Executor(Protocol):
    """Runs ``fn(*args)`` per tuple in fresh processes; yields (index, result) as each one ends.

    ``fn`` is a module-level function (it is pickled by reference); a task that raises or whose
    process dies yields the exception instead of a result.
    """

    name: str

    def map(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]
            ) -> Iterator[tuple[int, Any]]: ...

    def close(self) -> None: ...


class LocalExecutor:
    """A process pool where every task gets a fresh process (``max_tasks_per_child=1``), forked
    from a preloaded fork server (:func:`unit_context`; ``preload=False``: spawned)."""

    def __init__(self, workers: int | None = None, *, preload: bool = True) -> None:
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.preload = preload
        self.name = f"local processes ({self.workers} worker{'s' * (self.workers > 1)})"

    def map(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]
            ) -> Iterator[tuple[int, Any]]:
        if not args:
            return
        ctx = unit_context(self.preload)
        with cf.ProcessPoolExecutor(max_workers=min(self.workers, len(args)), mp_context=ctx,
                                    max_tasks_per_child=1, initializer=single_threaded) as pool:
            futures = {pool.submit(fn, *a): i for i, a in enumerate(args)}
            try:
                for fut in cf.as_completed(futures):
                    try:
                        yield futures[fut], fut.result()
                    except Exception as err:  # a worker that died (killed, out of memory)
                        yield futures[fut], err
            except (KeyboardInterrupt, SystemExit, GeneratorExit):
                stop_workers(pool)  # a stop: the running units stop with it
                raise
            finally:
                for fut in futures:
                    fut.cancel()

    def close(self) -> None:
        pass


def stop_workers(pool: cf.ProcessPoolExecutor) -> None:
    """Terminate a pool's running workers. Leaving the pool's ``with`` waits for its running
    tasks, so a stopped batch would go on computing (and writing units) after it was told to
    stop; their outputs are written by rename, so a killed unit leaves nothing half-way."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def call_in_fresh_process(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in a freshly spawned plain Python process (what a local unit gets)."""
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=1, mp_context=ctx,
                                initializer=single_threaded) as pool:
        return pool.submit(fn, *args).result()


class RayExecutor:
    """Ray tasks with ``max_calls=1``, so every unit gets a fresh worker process.

    A Ray worker is not a plain process: Ray's own start-up has run in it. Measured here (OpenCV
    5.1, Ray 2.61), ``mil`` gives different results, and different ones from run to run, when
    TrackerMIL runs in the Ray worker itself, and the local results when it runs in a process
    spawned from that worker. So each task spawns one plain child for its unit: the same
    environment as a local unit, hence the same results.

    ``address``: ``"auto"`` (a running cluster, e.g. after ``ray start --head``),
    ``"ray://host:port"`` (Ray Client), or ``"local"``/None (start a private local Ray, or use the
    one this process already initialised). On a cluster of several machines every node needs
    ``replay`` installed and the recordings and ``DIR`` at the same paths (a shared filesystem):
    a unit reads its recording and writes its folder under ``DIR/units`` where it runs.
    """

    def __init__(self, address: str | None = "auto", *, num_cpus: int | None = None) -> None:
        try:
            import ray
        except ImportError as err:
            raise ReplayError("--ray needs the cluster extra: pip install 'replay[cluster]'") \
                from err
        self._ray = ray
        self._owned = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"log_to_driver": False}
            if address in (None, "local"):
                kwargs.update(include_dashboard=False, num_cpus=num_cpus)
            try:
                ray.init(address=None if address in (None, "local") else address, **kwargs)
            except (ConnectionError, RuntimeError, ValueError) as err:
                raise ReplayError(f"cannot connect to Ray at {address!r}: {err}") from err
            self._owned = True
        self.name = f"Ray ({address or 'local'})"

    def map(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]
            ) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        remote = ray.remote(max_calls=1, num_cpus=1)(call_in_fresh_process)
        pending = {remote.remote(fn, *a): i for i, a in enumerate(args)}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    i = pending.pop(ref)
                    try:
                        yield i, ray.get(ref)
                    except Exception as err:  # RayTaskError, a lost worker
                        yield i, err
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._owned:
            self._ray.shutdown()
            self._owned = False


def make_executor(workers: int | None = None, ray_address: str | None = None) -> Executor:
    """The executor for ``--workers N`` or ``--ray ADDRESS``."""
    if ray_address:
        return RayExecutor(ray_address)
    return LocalExecutor(workers)


def run_units(units: Sequence[Unit], executor: Executor, *, unit_fn: UnitFn = replay_unit,
              on_outcome: Callable[[Outcome], None] | None = None,
              on_start: Callable[[int, int], None] | None = None) -> list[Outcome]:
    """Run the units not done yet on ``executor``; outcomes in the order of ``units``.

    ``on_start(to_run, cached)`` is called once, then ``on_outcome`` for each unit run.
    """
    outcomes: list[Outcome | None] = [None] * len(units)
    todo: list[int] = []
    seen: dict[str, int] = {}
    for i, u in enumerate(units):
        record = load_done(u)
        if record is not None:
            outcomes[i] = Outcome(u, record["row"], cached=True)
        elif u.key in seen:  # the same unit twice (a sweep trial repeating a config)
            continue
        else:
            seen[u.key] = i
            todo.append(i)
    if on_start is not None:
        on_start(len(todo), len(units) - len(todo))
    if todo:
        units_dir = Path(units[todo[0]].out_dir).parent
        units_dir.mkdir(parents=True, exist_ok=True)
        remove_stale(units_dir)
        for j, result in executor.map(execute_unit, [(units[i], unit_fn) for i in todo]):
            u = units[todo[j]]
            if isinstance(result, BaseException):
                out = Outcome(u, None, error=f"{u.recording} [{u.tracker}]: worker failed: "
                                             f"{type(result).__name__}: {result}")
            elif result.get("error"):
                out = Outcome(u, None, error=str(result["error"]))
            else:
                out = Outcome(u, result["row"])
            outcomes[todo[j]] = out
            if on_outcome is not None:
                on_outcome(out)
    for i, u in enumerate(units):  # duplicates take their twin's outcome
        if outcomes[i] is None:
            twin = outcomes[seen[u.key]]
            assert twin is not None
            outcomes[i] = dataclasses.replace(twin, unit=u, cached=True)
    return [o for o in outcomes if o is not None]


# --------------------------------------------------------------------------- results


def results_row(outcome: Outcome, root: Path) -> dict[str, Any]:
    """One row of results.parquet: identity, group fields, the unit's scores."""
    u = outcome.unit
    cfg = u.config()
    row: dict[str, Any] = {
        "recording": u.name,
        "recording_path": str(u.recording),
        "recording_sha256": u.recording_sha256,
        "tracker": u.tracker,
        "config_hash": config_hash(cfg.tracker(u.tracker)),
        "unit_key": u.key,
        "unit_dir": os.path.relpath(u.out_dir, root),
    }
    row.update(u.extra)
    row.update(outcome.row or {})
    if "speed" not in row:
        row.update(group_fields(u.name))
    return row


def results_frame(outcomes: Sequence[Outcome], root: Path) -> Any:
    """The per-run results of successful outcomes as a DataFrame, sorted stably."""
    import pandas as pd

    rows = [results_row(o, root) for o in outcomes if o.row is not None]
    df = pd.DataFrame(rows)
    if len(df):
        df = df.sort_values(["recording", "recording_sha256", "tracker", "config_hash"],
                            kind="stable").reset_index(drop=True)
        for col in df.columns:  # None in numeric columns -> NaN, so Parquet gets one type
            if df[col].dtype == object and df[col].notna().any() and df[col].map(_numeric).all():
                df[col] = pd.to_numeric(df[col])
    return df


def _numeric(v: Any) -> bool:
    return v is None or (isinstance(v, int | float) and not isinstance(v, bool))


def write_results(df: Any, path: Path, cfg: ReplayConfig | None = None,
                  recordings: Mapping[str, str] | None = None,
                  extra: Mapping[str, Any] | None = None) -> Path:
    """Write the results table atomically, with the batch's manifest (config, version, seed and
    every recording's hash, ``{name: sha256}``, plus ``extra``) as its key-value metadata, as
    every table replay writes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from replay.manifest import manifest, parquet_metadata

    table = pa.Table.from_pandas(df, preserve_index=False)
    if cfg is not None:
        man = manifest(recording_sha256=None, config=cfg, seed=cfg.seed)
        man["recordings"] = dict(sorted((recordings or {}).items()))
        man.update(extra or {})
        table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                               **parquet_metadata(man)})
    with atomic_path(path, suffix=".parquet") as tmp:
        pq.write_table(table, tmp)
    return path


def mu_of(rows: Sequence[Mapping[str, Any]]) -> float:
    """The paper's mu of a group of result rows, NaN when it is undefined."""
    from replay.scoring import mu

    value = mu([_clean(r) for r in rows])["mu"]
    return math.nan if value is None else float(value)


def _clean(row: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}


# --------------------------------------------------------------------------- batch


@dataclass(frozen=True)
class BatchResult:
    """A finished batch: its results table and where everything went."""

    out_dir: Path
    results: Any  # pandas DataFrame
    results_path: Path
    report_dir: Path | None
    computed: int
    cached: int
    errors: list[str]


def open_batch(paths: Sequence[str | Path], out_dir: Path) -> list[Recording]:
    """Expand ``paths`` and hash the recordings once (cached in ``out_dir/hashes.json``)."""
    recordings = expand_paths(paths)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create the output folder: {err.strerror}", path=out_dir) \
            from err
    return hash_recordings(recordings, out_dir / HASHES_FILE)


def run_batch(paths: Sequence[str | Path] | Sequence[Recording], trackers: Sequence[str],
              cfg: ReplayConfig, *, out_dir: str | Path, executor: Executor | None = None,
              unit_fn: UnitFn = replay_unit, report: bool = True,
              on_outcome: Callable[[Outcome], None] | None = None,
              on_start: Callable[[int, int], None] | None = None) -> BatchResult:
    """Run every (recording, tracker) unit under ``cfg``; write results.parquet and the report.

    Finished units are skipped, so calling this again after an interruption resumes the batch.
    """
    out = Path(out_dir)
    if paths and all(isinstance(p, Recording) for p in paths):
        recordings = [p for p in paths if isinstance(p, Recording)]
        out.mkdir(parents=True, exist_ok=True)
    else:
        recordings = open_batch([p for p in paths if not isinstance(p, Recording)], out)
    units = make_units(recordings, trackers, cfg, out / UNITS_DIR)
    own = executor is None
    ex = executor or LocalExecutor()
    try:
        outcomes = run_units(units, ex, unit_fn=unit_fn, on_outcome=on_outcome,
                             on_start=on_start)
    finally:
        if own:
            ex.close()
    df = results_frame(outcomes, out)
    results_path = write_results(df, out / RESULTS_FILE, cfg,
                                 {r.name: r.sha256 for r in recordings})
    report_dir = None
    if report and len(df):
        report_dir = out / "report"
        write_report(df, out, report_dir)
    return BatchResult(out, df, results_path, report_dir,
                       computed=sum(not o.cached for o in outcomes),
                       cached=sum(o.cached for o in outcomes),
                       errors=[o.error for o in outcomes if o.error])


def run_folders(df: Any, root: Path) -> list[Path]:
    """The run folders (``<recording>/`` with the tracker's table) of a results table's units."""
    folders: list[Path] = []
    for unit_dir, tables in zip(df["unit_dir"], df["tables"], strict=True):
        for rel in json.loads(tables).values():
            folder = (root / unit_dir / rel).parent
            if folder not in folders:
                folders.append(folder)
    return folders


def write_report(df: Any, root: Path, report_dir: Path, *, group_by: str = "speed",
                 paper_reference: bool = False) -> Any:
    """The Table-1 report (``replay.report``) of a batch's units in ``report_dir``; the Report."""
    from replay.corpus import score_corpus
    from replay.report import build_report
    from replay.report import write_report as write_tables

    corpus = score_corpus(run_folders(df, root), group_by=group_by, keep_frames=True)
    report = build_report(corpus, paper_reference=paper_reference)
    write_tables(report, report_dir)
    return report
