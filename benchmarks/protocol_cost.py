"""What one protocol unit costs, split, and the projected wall time of the full protocol.

Measured in this process, one after the other, on one recording of the paper suite cut to
``--duration-s`` (CPU time, since the machine is shared):

- simulation: CPU per simulated second with the oracle robot (open loop) and with each
  column's tracker driving (closed loop), plus the set-up of one simulation (world, meshes,
  renderer) and the start of a fresh worker process (interpreter, imports);
- a replay unit per column: reading (frames paired, images decoded), the tracker's steps,
  scoring (every frame against truth, then Eq. 5 and the continuous metrics on the table) and
  the rest of ``run_replay`` (writing the table and the summary).

The projection scales these by the full protocol's simulated seconds (``replay protocol`` with
``--runs 50``: 200 recordings, 100 per speed, each the whole route) and divides by 2 cores,
as if both were free; the targets are 1.5 h open loop and 3 h closed loop (DESIGN 15).

OpenCV's TrackerMIL updates (``SafeMil.update``: alg1's and fusion's camera tracker, mil's
laser-image tracker) are timed apart, in the units and inside the closed-loop simulations: alg1
and mil must keep the paper's MIL parameters (DESIGN 6), so their share is a floor that no
change on replay's side lowers, and the projection prints it.

    python benchmarks/protocol_cost.py [--duration-s 20] [-t alg1 -t mil] [--renderer auto]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pandas as pd

os.environ.setdefault("LP_NUM_THREADS", "1")  # one core, as a protocol worker runs

from replay.config import ReplayConfig
from replay.frames import open_frames
from replay.protocol import PAPER_RUNS, PROJECTED_CORES, Column, columns_of
from replay.runner import run_replay, score_step
from replay.scoring import score_run
from replay.sim.record import Simulation, simulate
from replay.sim.render import resolve
from replay.sim.suites import suite
from replay.trackers import create
from replay.trackers.camera import SafeMil

#: Trackers whose TrackerMIL keeps the paper's parameters whatever replay does (DESIGN 6).
PAPER_MIL = ("alg1", "mil")
WORKER_START = "import replay.batch, replay.runner, replay.trackers, replay.sim.record, cv2"


class MilClock:
    """CPU seconds spent inside ``SafeMil.update`` while installed (every tracker's MIL)."""

    def __init__(self) -> None:
        self.s = 0.0
        self.updates = 0
        self._orig = SafeMil.update

    def __enter__(self) -> MilClock:
        orig, clock = self._orig, self

        def timed(mil: SafeMil, image: Any) -> Any:
            t0 = time.process_time()
            try:
                return orig(mil, image)
            finally:
                clock.s += time.process_time() - t0
                clock.updates += 1

        SafeMil.update = timed  # type: ignore[method-assign, assignment]
        return self

    def __exit__(self, *exc: object) -> None:
        SafeMil.update = self._orig  # type: ignore[method-assign]


def cpu(fn: Any, *args: Any, **kwargs: Any) -> tuple[float, Any]:
    t0 = time.process_time()
    out = fn(*args, **kwargs)
    return time.process_time() - t0, out


def process_start_cpu_s() -> float:
    """CPU of a fresh interpreter importing what a unit imports (a spawned worker's start)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-c", WORKER_START], check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _nothing() -> None:
    return None


def forked_start_s(n: int = 8) -> float:
    """Wall seconds per task of a unit process forked from the preloaded fork server (what a
    local protocol worker costs now), one worker, the server already up."""
    from replay.batch import LocalExecutor

    ex = LocalExecutor(1)
    list(ex.map(_nothing, [()]))  # the server starts and imports once
    t0 = time.perf_counter()
    list(ex.map(_nothing, [()] * n))
    return (time.perf_counter() - t0) / n


def unit_split(rec: Path, col: Column, cfg: ReplayConfig, tmp: Path) -> dict[str, float]:
    """CPU seconds of reading, tracker steps and the rest of one replay unit."""
    ccfg = col.config(cfg)

    def read() -> tuple[list[Any], Any]:
        with open_frames(rec, ccfg.frames) as fs:
            frames = list(fs)
            for f in frames:
                if f.image is not None:
                    f.image.bgr  # noqa: B018 - decode, as the tracker would
            return frames, fs.meta.rig

    reading, (frames, rig) = cpu(read)
    tracker = create(col.tracker)
    tracker.reset(rig, ccfg.tracker(col.tracker))
    with MilClock() as mil:
        stepping, steps = cpu(lambda: [tracker.step(f) for f in frames])
    total, run = cpu(run_replay, rec, [col.tracker], ccfg, out_dir=tmp / col.label, sinks=(),
                     isolate=False)
    radius = ccfg.scoring.fp_radius_m

    def score() -> None:
        for f, s in zip(frames, steps, strict=True):
            score_step(f, s, rig, radius)
        score_run(pd.read_parquet(run.tables[col.tracker]), ccfg.scoring, tracker=col.tracker)

    scoring, _ = cpu(score)
    rest = max(0.0, total - reading - stepping - scoring)
    return {"reading": reading, "tracker": stepping, "scoring": scoring, "rest": rest,
            "total": total, "frames": len(frames), "mil": mil.s, "mil_updates": mil.updates}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("-t", "--tracker", action="append", default=None,
                    help="Columns as `replay protocol -t` takes them (default: all).")
    ap.add_argument("--renderer", default="auto")
    args = ap.parse_args()
    cols = columns_of(args.tracker)
    cfg = ReplayConfig()
    renderer = resolve(args.renderer)
    d = args.duration_s
    sc = next(s for s in suite("paper", runs=1) if "trousers_v0.5" in s.name)
    full = list(suite("paper", runs=PAPER_RUNS))
    full_s = sum(s.duration_s for s in full)
    spawned = process_start_cpu_s()
    start = forked_start_s()

    def setup() -> None:
        with Simulation(sc, renderer=renderer):
            pass

    setup_s, _ = cpu(setup)
    print(f"recording {sc.name} cut to {d:g} s; renderer {renderer.value}; columns "
          f"{', '.join(c.label for c in cols)}")
    print(f"worker process start {start:.2f} s forked from the fork server ({spawned:.2f} CPU s "
          f"for a spawned interpreter); simulation set-up {setup_s:.2f} CPU s")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        sim_cpu, made = cpu(simulate, sc, tmp / "open", duration_s=d, renderer=renderer)
        open_rate = max(0.0, sim_cpu - setup_s) / made.duration_s
        print(f"simulation, oracle robot: {open_rate:.3f} CPU s per simulated s "
              f"({1 / open_rate:.2f}x real time)")
        closed_rate: dict[str, float] = {}
        closed_mil: dict[str, float] = {}
        for col in cols:
            driven = dataclasses.replace(sc, robot=dataclasses.replace(sc.robot,
                                                                       follow=col.tracker))
            with MilClock() as mil:
                c_cpu, _ = cpu(simulate, driven, tmp / "closed" / col.label, duration_s=d,
                               renderer=renderer,
                               follow_config=col.config(cfg).tracker(col.tracker),
                               keep_steps=True)
            closed_rate[col.label] = max(0.0, c_cpu - setup_s) / made.duration_s
            closed_mil[col.label] = mil.s / made.duration_s
            print(f"simulation, {col.label} driving: {closed_rate[col.label]:.3f} CPU s per "
                  f"simulated s ({1 / closed_rate[col.label]:.2f}x real time; MIL updates "
                  f"{mil.s / max(c_cpu, 1e-9):.0%})")
        units: dict[str, dict[str, float]] = {}
        print(f"\nreplay unit per {made.duration_s:g} s recording, CPU s (and share):")
        for col in cols:
            u = units[col.label] = unit_split(made.path, col, cfg, tmp / "runs")
            parts = "  ".join(f"{k} {u[k]:.2f} ({u[k] / u['total']:.0%})"
                              for k in ("reading", "tracker", "scoring", "rest"))
            mil_ms = 1000 * u["mil"] / max(u["mil_updates"], 1)
            print(f"  {col.label:>12}: {parts}  total {u['total']:.2f} "
                  f"+ process start {start:.2f}; MIL updates {u['mil']:.2f} "
                  f"({u['mil'] / u['total']:.0%}, {u['mil_updates']:.0f} x {mil_ms:.1f} ms)")
    n = len(full)
    unit_cpu = sum(n * start + full_s * u["total"] / made.duration_s for u in units.values())
    # closed loop: the unit scores the steps the simulation kept, its tracker does not run again
    unit_closed = sum(n * start + full_s * (u["total"] - u["tracker"]) / made.duration_s
                      for u in units.values())
    sim_open = n * (start + setup_s) + full_s * open_rate
    sim_closed = sum(n * (start + setup_s) + full_s * r for r in closed_rate.values())
    paper = {c.label for c in cols if c.tracker in PAPER_MIL}
    mil_open = {k: full_s * u["mil"] / made.duration_s for k, u in units.items()}
    mil_closed = {k: full_s * r for k, r in closed_mil.items()}
    print(f"\nfull protocol: {n} scenarios, {full_s:.0f} simulated s, {len(cols)} columns; "
          f"projected wall time on {PROJECTED_CORES} cores:")
    for loop, sim_total, unit_total, mil_total, target in (
            ("open", sim_open, unit_cpu, mil_open, 1.5),
            ("closed", sim_closed, unit_closed, mil_closed, 3.0)):
        hours = (sim_total + unit_total) / PROJECTED_CORES / 3600
        floor = sum(v for k, v in mil_total.items() if k in paper)
        print(f"  {loop:>6} loop: simulation {sim_total / 3600:.2f} CPU h + units "
              f"{unit_total / 3600:.2f} CPU h -> {hours:.2f} h (target {target:g} h); "
              f"TrackerMIL updates alone {sum(mil_total.values()) / 3600:.2f} CPU h -> "
              f"{sum(mil_total.values()) / PROJECTED_CORES / 3600:.2f} h, of which the "
              f"paper's MIL ({', '.join(sorted(paper))}) {floor / PROJECTED_CORES / 3600:.2f} h")


if __name__ == "__main__":
    main()
