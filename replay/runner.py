"""Drives a recording's frames through trackers and sinks and writes ``runs/<recording>/``.

Data flows one way: frames -> trackers -> scored steps -> sinks and per-frame tables -> scores ->
``summary.json`` (DESIGN 2, 11).

Each tracker runs in its own fresh process by default (DESIGN 6; see replay.stepping); this
process reads the same frames once, pairs every frame with each tracker's step, scores it and
feeds the sinks and the table writers. Two trackers thus also use two cores.
"""

from __future__ import annotations

import collections
import contextlib
import itertools
import logging
import math
import multiprocessing as mp
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from replay import __version__
from replay.annotations import load_annotations
from replay.clear_mot import hypotheses
from replay.config import ReplayConfig
from replay.errors import ConfigError
from replay.frames import RecordingMeta, open_frames
from replay.manifest import parquet_metadata, recording_hash
from replay.rig import Rig
from replay.run_folders import check_folder, folder_name
from replay.scoring import classify_frame, score_run
from replay.sinks import RunMeta, ScoredStep, Sink
from replay.stepping import Job, LocalSteps, RecordedSteps, StepSource, WorkerSteps
from replay.summary import build_summary, run_manifest, tracker_entry, write_summary
from replay.table import TableWriter
from replay.trackers.base import TrackStep
from replay.types import Frame

log = logging.getLogger("replay.runner")

#: Default root of run folders: ``runs/<recording>/`` in the current directory.
DEFAULT_OUT_ROOT = Path("runs")

Progress = Callable[[int, int | None], None]
TrackerProgress = Callable[[Mapping[str, int], int | None], None]


@dataclass(frozen=True, eq=False)
class RunResult:
    """What a run produced: the folder, one table per tracker, the summary and the Rerun file."""

    meta: RecordingMeta
    out_dir: Path
    tables: dict[str, Path]
    summary: dict[str, Any]
    summary_path: Path
    rrd_path: Path | None


# ----------------------------------------------------------------------------- scoring a step


def _odom_to_laser(rig: Rig, xy_odom: np.ndarray) -> np.ndarray:
    """Move odom points into the laser frame taking odom as base_footprint (no pose known)."""
    pts = np.asarray(xy_odom, dtype=np.float64).reshape(-1, 2)
    return rig.base_to_laser(np.column_stack([pts, np.zeros(len(pts))]))


def score_step(frame: Frame, step: TrackStep, rig: Rig, fp_radius_m: float) -> ScoredStep:
    """The step's estimate in odom and its per-frame class against truth (DESIGN 7).

    The estimate goes laser -> base_footprint (rig) -> odom (the frame's pose). Without a pose,
    truth is moved into the laser frame instead (odom taken to coincide with base_footprint), the
    estimate has no odom position, and the class and error are those of the laser-frame comparison.
    """
    truth = frame.truth
    truth_xy = truth.target_xy_m if truth is not None else None
    others = truth.others_xy_m if truth is not None else np.zeros((0, 2))
    est = step.target_xy_m
    pose = frame.pose
    hyps = hypotheses(step, lambda pts: rig.laser_to_base(pts)[:, :2] if pose is None
                      else pose.to_odom(rig.laser_to_base(pts)[:, :2])) if truth else ()
    if frame.pose is not None:
        odom: tuple[float, float] | None = None
        if est is not None:
            xy = frame.pose.to_odom(rig.laser_to_base(np.array([est]))[:, :2])[0]
            odom = (float(xy[0]), float(xy[1]))
        frame_class, error_m = classify_frame(odom, truth_xy, others, fp_radius_m)
        return ScoredStep(step, odom, error_m, frame_class, hyps)
    truth_l = None
    if truth_xy is not None:
        t = _odom_to_laser(rig, np.array([truth_xy]))[0]
        truth_l = (float(t[0]), float(t[1]))
    others_l = _odom_to_laser(rig, others) if len(others) else np.zeros((0, 2))
    frame_class, error_m = classify_frame(est, truth_l, others_l, fp_radius_m)
    return ScoredStep(step, None, error_m, frame_class, hyps)


# ----------------------------------------------------------------------------- the run


def tracker_module(name: str) -> str:
    """The module that registers tracker ``name``, imported again inside its worker process."""
    import replay.trackers as trackers
    from replay.plugins import spec_of

    return spec_of(name) or type(trackers.create(name)).__module__


def _check_trackers(trackers: Sequence[str], cfg: ReplayConfig, isolate: bool) -> dict[str, str]:
    """Each distinct tracker name with its module; ConfigError for unknown names or configs."""
    names = list(dict.fromkeys(trackers))
    if not names:
        raise ConfigError("no tracker given")
    modules = {name: tracker_module(name) for name in names}
    for name in names:
        cfg.tracker(name)
        if isolate and modules[name] == "__main__":
            raise ConfigError(
                f"tracker {name!r} is defined in a script or notebook, which its worker process "
                "cannot import: move it into a module, or run with isolate=False"
            )
    return modules


def _expected_frames(meta: RecordingMeta, start_s: float | None, end_s: float | None) -> int:
    if meta.duration_s <= 0:
        return meta.scan_count
    lo = max(0.0, start_s or 0.0)
    hi = min(meta.duration_s, end_s if end_s is not None else meta.duration_s)
    return max(0, math.ceil(meta.scan_count * max(0.0, hi - lo) / meta.duration_s))


def _window_text(start_s: float | None, end_s: float | None) -> str:
    lo = "start" if start_s is None else f"{start_s:g} s"
    hi = "end" if end_s is None else f"{end_s:g} s"
    return f"{lo} .. {hi}"


def _stop_all(sources: Mapping[str, StepSource]) -> None:
    for src in sources.values():
        src.stop()


def _close_sinks(sinks: Sequence[Sink], summary: Mapping[str, Any] | None) -> None:
    first: BaseException | None = None
    for sink in sinks:
        try:
            sink.close(summary)
        except Exception as err:  # close every sink; report the first failure
            first = first or err
    if first is not None and summary is not None:
        raise first


def run_replay(
    path: str | Path,
    trackers: Sequence[str],
    cfg: ReplayConfig,
    *,
    out_dir: Path | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    sinks: Sequence[Sink] = (),
    progress: Progress | None = None,
    isolate: bool = True,
    recording_sha256: str | None = None,
    tracker_progress: TrackerProgress | None = None,
    recorded: Mapping[str, Sequence[TrackStep]] | None = None,
) -> RunResult:
    """Replay ``path`` through ``trackers`` and write ``<out_dir>/<recording>/``.

    Args:
        path: A recording (bag file, bag folder, .db3 or .mcap).
        trackers: Registered tracker names; each sees every frame.
        cfg: The effective configuration (frames, scoring, each tracker's parameters).
        out_dir: Root of run folders (default ``runs/`` in the current directory).
        start_s: First second to replay, from the recording's first message.
        end_s: Last second to replay.
        sinks: Observers (e.g. the Rerun sink); opened before the first frame, always closed.
        progress: Called as ``progress(frames_done, frames_expected)`` after each frame.
        isolate: Run each tracker in its own fresh process (DESIGN 6). ``False`` steps them here;
            only for callers that already give each (recording, tracker) a fresh process.
        recording_sha256: The recording's hash when the caller already has it (a batch hashes
            each recording once); computed from the files otherwise.
        tracker_progress: Called as ``tracker_progress({tracker: steps_done}, frames_expected)``
            after each frame (a tracker's worker may be a few frames ahead of the others).
        recorded: Steps already computed per tracker (a closed-loop simulation's), scored
            instead of running that tracker; a frame without its step raises
            ``StepsMismatchError``.

    Raises:
        ReplayError: Bad input (recording, config, tracker name), also from a worker.
    """
    path = Path(path)
    modules = _check_trackers(trackers, cfg, isolate)
    hashed: list[str] = []

    def sha256_of() -> str:  # hashed once, when first needed
        if not hashed:
            hashed.append(recording_hash(path))
        return hashed[0]

    names = list(modules)
    root = DEFAULT_OUT_ROOT if out_dir is None else Path(out_dir)
    annotations = load_annotations(path)
    radius = cfg.scoring.fp_radius_m
    with contextlib.ExitStack() as stack:
        fs = stack.enter_context(open_frames(path, cfg.frames, start_s=start_s, end_s=end_s))
        meta = fs.meta
        run_dir = root / folder_name(path)
        check_folder(run_dir, path, lambda: recording_sha256 or sha256_of())
        past_end = start_s is not None and 0 < meta.duration_s <= start_s
        frame_iter = iter(fs)
        first = None if past_end else next(frame_iter, None)
        if first is None:  # refused before anything is written: an earlier run stays as it was
            raise ConfigError(f"no scan in the selection {_window_text(start_s, end_s)} of "
                              f"{meta.duration_s:.1f} s recorded: nothing to replay", path=path)
        sources: dict[str, StepSource] = {}
        stack.callback(_stop_all, sources)
        kept = recorded or {}
        ctx = mp.get_context("spawn") if isolate else None
        for name in names:  # workers started first: their start-up overlaps the hashing below
            if name in kept:
                sources[name] = RecordedSteps(name, kept[name])
            elif ctx is not None:
                job = Job(str(path), name, modules[name], cfg.frames, cfg.tracker(name),
                          start_s, end_s, cfg.seed)
                worker = WorkerSteps(ctx, job)
                sources[name] = worker
                worker.start()
            else:
                sources[name] = LocalSteps(name, modules[name], meta.rig, cfg.tracker(name),
                                           cfg.seed)
        sha256 = recording_sha256 or sha256_of()
        tables = {name: run_dir / f"{name}.parquet" for name in names}
        # per table, naming only its tracker: a tracker's table does not depend on the others
        writers = {name: TableWriter(tables[name], parquet_metadata(
            run_manifest(sha256, cfg, [name], start_s, end_s)), meta.rig) for name in names}
        run_meta = RunMeta(
            recording_path=path, recording_name=meta.name, recording_sha256=sha256,
            recording_format=meta.format, rig=meta.rig, config=cfg, trackers=tuple(names),
            replay_version=__version__,
            extra={"annotations": annotations, "start_ns": meta.start_ns, "end_ns": meta.end_ns,
                   "duration_s": meta.duration_s, "run_dir": run_dir},
        )
        opened: list[Sink] = []
        try:
            for sink in sinks:
                sink.open(run_meta)
                opened.append(sink)
            expected = _expected_frames(meta, start_s, end_s)
            states: dict[str, collections.Counter[str]] = {n: collections.Counter() for n in names}
            frames = 0
            t0 = time.perf_counter()
            with contextlib.ExitStack() as table_stack:
                for w in writers.values():
                    table_stack.enter_context(w)
                for frame in itertools.chain((first,), frame_iter):
                    scored = {name: score_step(frame, src.step_for(frame), meta.rig, radius)
                              for name, src in sources.items()}
                    for name, s in scored.items():
                        writers[name].add(frame, s)
                        states[name][str(s.step.state)] += 1
                    for sink in opened:
                        sink.frame(frame, scored)
                    frames += 1
                    if progress is not None:
                        progress(frames, max(expected, frames))
                    if tracker_progress is not None:
                        tracker_progress({n: getattr(src, "received", frames)
                                          for n, src in sources.items()}, max(expected, frames))
                for src in sources.values():
                    src.finish()
            log.debug("%d frames in %.2f s", frames, time.perf_counter() - t0)
            entries = {}
            for name in names:
                score = score_run(pd.read_parquet(tables[name]), cfg.scoring, tracker=name,
                                  annotations=annotations,
                                  theta=getattr(cfg.tracker(name), "theta", None))
                entries[name] = tracker_entry(score, cfg.tracker(name), states[name])
            summary = build_summary(
                recording=path.resolve(), sha256=sha256, fmt=meta.format,
                duration_s=meta.duration_s, frames=frames, trackers=entries, cfg=cfg,
                window_s=(start_s, end_s), annotations=annotations, scenario=meta.scenario,
            )
            summary_path = run_dir / "summary.json"
            write_summary(summary_path, summary)
        except BaseException:
            _close_sinks(opened, None)
            raise
        _close_sinks(opened, summary)
    rrd = next((getattr(s, "rrd_path", None) for s in sinks
                if getattr(s, "rrd_path", None) is not None), None)
    return RunResult(meta, run_dir, tables, summary, summary_path,
                     Path(rrd) if rrd is not None else None)


def run_folder(path: str | Path, cfg: ReplayConfig, out_dir: Path | None = None) -> Path:
    """Where :func:`run_replay` will write for ``path``: ``<out_dir>/<recording file name>/``."""
    return (DEFAULT_OUT_ROOT if out_dir is None else Path(out_dir)) / folder_name(path)
