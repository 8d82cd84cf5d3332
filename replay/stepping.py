"""Where a tracker's steps come from: its own fresh process (DESIGN 6), or this process.

OpenCV's TrackerMIL draws from a process-wide random state that ``cv2.setRNGSeed`` does not reset,
so a tracker's results would depend on what else ran in its process before. A worker is spawned
per tracker: it opens the recording itself (same frames config), steps every frame and streams
the TrackSteps back in small batches through a bounded queue, so memory stays flat. The parent
reads them in frame order and checks that each step belongs to the frame it is paired with.

This module is what a worker imports, so it keeps its imports light (no pandas, no pyarrow).
"""

from __future__ import annotations

import collections
import contextlib
import importlib
import inspect
import logging
import queue as queue_mod
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import replay.errors as errors_mod
from replay.config import FramesConfig
from replay.errors import ReplayError
from replay.frames import open_frames
from replay.inspection import inspect_step
from replay.rig import Rig
from replay.trackers.base import TrackStep
from replay.types import Frame

#: TrackSteps per message from a worker, and messages in flight per worker.
BATCH_STEPS = 16
QUEUE_BATCHES = 4
#: How often a waiting parent checks that its worker is still alive, and when it gives up.
POLL_S = 0.5
STALL_S = 600.0


class StepSource(Protocol):
    """Yields one tracker's step for each frame, in order."""

    name: str

    def step_for(self, frame: Frame) -> TrackStep: ...

    def finish(self) -> None: ...

    def stop(self) -> None: ...


@dataclass(frozen=True)
class Job:
    """Everything a worker needs; plain picklable data (a ReplayConfig holds a mappingproxy)."""

    path: str
    tracker: str
    module: str
    frames: FramesConfig
    config: Any
    start_s: float | None
    end_s: float | None
    seed: int = 0


def _quiet_reader_logs() -> None:
    # The parent reads the same frames and reports their warnings once.
    for name in ("replay.frames", "replay.sources", "replay.decode"):
        logging.getLogger(name).setLevel(logging.ERROR)


def new_tracker(name: str, module: str) -> Any:
    import replay.trackers as trackers

    if ":" in module:  # a user's tracker (replay.plugins): resolved again in this process
        from replay.plugins import register_spec

        register_spec(module, name)
    elif module:
        importlib.import_module(module)
    return trackers.create(name)


def reset(tracker: Any, rig: Rig, config: Any, seed: int) -> None:
    """``tracker.reset(rig, config)``, passing the run's seed to trackers that take one."""
    if "seed" in inspect.signature(tracker.reset).parameters:
        tracker.reset(rig, config, seed=seed)
    else:
        tracker.reset(rig, config)


def _worker(job: Job, out: Any) -> None:
    """Process entry point: one tracker over the whole recording, steps streamed to ``out``."""
    _quiet_reader_logs()
    try:
        tracker = new_tracker(job.tracker, job.module)
        with open_frames(Path(job.path), job.frames, start_s=job.start_s, end_s=job.end_s) as fs:
            reset(tracker, fs.meta.rig, job.config, job.seed)
            batch: list[TrackStep] = []
            for frame in fs:
                step = inspect_step(tracker, frame, tracker.step(frame), fs.meta.rig, job.config)
                batch.append(step)
                if len(batch) >= BATCH_STEPS:
                    out.put(("steps", batch))
                    batch = []
            if batch:
                out.put(("steps", batch))
        out.put(("done", None))
    except ReplayError as err:
        out.put(("error", (type(err).__name__, err.reason, err.path)))
    except BaseException:  # a tracker bug: hand the traceback to the parent, then exit
        out.put(("crash", traceback.format_exc()))


def _rebuild_error(name: str, reason: str, path: str | None) -> ReplayError:
    cls = getattr(errors_mod, name, ReplayError)
    if not (isinstance(cls, type) and issubclass(cls, ReplayError)):
        cls = ReplayError
    return cls(reason, path=path)


def _check_step(name: str, frame: Frame, step: TrackStep) -> TrackStep:
    if step.frame != frame.index or step.stamp_ns != frame.stamp_ns:
        raise RuntimeError(
            f"tracker {name}: step (frame {step.frame}, stamp {step.stamp_ns}) does not match "
            f"frame {frame.index} (stamp {frame.stamp_ns})"
        )
    return step


class LocalSteps:
    """A tracker stepped in this process (``isolate=False``)."""

    def __init__(self, name: str, module: str, rig: Rig, config: Any, seed: int = 0) -> None:
        self.name = name
        self.tracker = new_tracker(name, module)
        self.rig, self.config = rig, config
        reset(self.tracker, rig, config, seed)
        self.received = 0  # steps made so far

    def step_for(self, frame: Frame) -> TrackStep:
        self.received += 1
        step = inspect_step(self.tracker, frame, self.tracker.step(frame), self.rig, self.config)
        return _check_step(self.name, frame, step)

    def finish(self) -> None:
        return None

    def stop(self) -> None:
        return None


class StepsMismatchError(ReplayError):
    """Recorded steps that do not belong to the frames being replayed."""


class RecordedSteps:
    """Steps computed before, by the same tracker on the same frames: a closed-loop simulation
    keeps the steps that drove its robot (replay.sim.record.ClosedLoop), so scoring them saves
    running the tracker again. A frame without its step raises :class:`StepsMismatchError`."""

    def __init__(self, name: str, steps: Sequence[TrackStep]) -> None:
        self.name = name
        self.steps = {s.frame: s for s in steps}
        self.received = 0

    def step_for(self, frame: Frame) -> TrackStep:
        step = self.steps.get(frame.index)
        if step is None or step.stamp_ns != frame.stamp_ns:
            raise StepsMismatchError(f"tracker {self.name}: no recorded step for frame "
                                     f"{frame.index} (stamp {frame.stamp_ns})")
        self.received += 1
        return step

    def finish(self) -> None:
        return None

    def stop(self) -> None:
        return None


class WorkerSteps:
    """A tracker in its own spawned process, its steps read back in order."""

    def __init__(self, ctx: Any, job: Job) -> None:
        self.name = job.tracker
        self.queue = ctx.Queue(maxsize=QUEUE_BATCHES)
        self.proc = ctx.Process(target=_worker, args=(job, self.queue), daemon=True,
                                name=f"replay-{job.tracker}")
        self.buffer: collections.deque[TrackStep] = collections.deque()
        self.done = False
        self.received = 0  # steps the worker has sent so far (it may run a little ahead)

    def start(self) -> None:
        self.proc.start()

    def _receive(self) -> None:
        """Block until the next message; raise on worker errors or a dead worker."""
        waited = 0.0
        while True:
            alive = self.proc.is_alive()  # checked first: a dead worker's last message may
            try:  # still be in the pipe
                kind, payload = self.queue.get(timeout=POLL_S)
                break
            except queue_mod.Empty:
                waited += POLL_S
            if not alive:
                raise RuntimeError(f"tracker {self.name}: its worker process exited (code "
                                   f"{self.proc.exitcode}) without finishing")
            if waited >= STALL_S:
                raise RuntimeError(f"tracker {self.name}: no step from its worker for "
                                   f"{STALL_S:.0f} s")
        if kind == "steps":
            self.buffer.extend(payload)
            self.received += len(payload)
        elif kind == "done":
            self.done = True
        elif kind == "error":
            raise _rebuild_error(*payload)
        else:
            raise RuntimeError(f"tracker {self.name} failed in its worker process:\n{payload}")

    def step_for(self, frame: Frame) -> TrackStep:
        while not self.buffer:
            if self.done:
                raise RuntimeError(f"tracker {self.name}: its worker stopped before frame "
                                   f"{frame.index}")
            self._receive()
        return _check_step(self.name, frame, self.buffer.popleft())

    def finish(self) -> None:
        """Expect the end of the stream, then reap the process."""
        while not self.done and not self.buffer:
            self._receive()
        if self.buffer:
            raise RuntimeError(f"tracker {self.name}: its worker saw more frames than this "
                               "process")
        self.proc.join(timeout=30)
        self.stop()

    def stop(self) -> None:
        """End the worker (if still running) and release the queue; safe to call twice."""
        if self.proc.is_alive():
            self.proc.terminate()
        with contextlib.suppress(Exception):
            self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout=5)
        self.queue.cancel_join_thread()
        self.queue.close()


