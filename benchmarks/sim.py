"""Simulator speed per camera renderer, side by side in one run (DESIGN 13 and 15).

For each renderer (PyBullet's TinyRenderer; its EGL plugin and replay's own ``gl`` renderer where
they work) the same scenario is simulated for the same length, one after the other in this
process, with llvmpipe kept to one thread (``LP_NUM_THREADS=1``). The figure is CPU time per
simulated second (the machine is shared, so wall time says little), and its inverse, the
real-time factor on one core, with and without the set-up; the targets are 1.2x (DESIGN 13)
and 5x (DESIGN 15) with the camera at 10 Hz. Also printed: where the CPU time goes (set-up,
render, JPEG encoding, ray casts, people's poses, bag writing, the rest: odometry, messages,
the loop) and the ratio of the renderers.

    python benchmarks/sim.py [--duration-s 20] [--camera-hz 10] [--scenario paper]
                             [--renderers tiny,egl,gl] [--repeat 1]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("LP_NUM_THREADS", "1")  # one core, before the EGL driver loads

import cv2

from replay.sim import record
from replay.sim.render import Renderer, egl_available, gl_available
from replay.sim.scenario import builtin_scenario
from replay.sim.sensors import CameraSensor, LaserModel
from replay.writers import RecordingWriter

PARTS = ("setup", "render", "jpeg", "rays", "poses", "writing")
SPENT = dict.fromkeys(PARTS, 0.0)


def _timed(fn: Any, key: str) -> Any:
    def wrapper(*a: Any, **k: Any) -> Any:
        t0 = time.process_time()
        try:
            return fn(*a, **k)
        finally:
            SPENT[key] += time.process_time() - t0

    return wrapper


def measure(sc: Any, renderer: Renderer, duration_s: float) -> dict[str, float]:
    SPENT.update(dict.fromkeys(PARTS, 0.0))
    with tempfile.TemporaryDirectory() as tmp:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        result = record.simulate(sc, Path(tmp), duration_s=duration_s, renderer=renderer)
        wall = time.perf_counter() - wall0
        cpu = time.process_time() - cpu0
    return {"sim_s": result.duration_s, "cpu_s": cpu, "wall_s": wall, "images": result.images,
            "scans": result.scans, **SPENT}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--camera-hz", type=float, default=10.0)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--renderers", default="tiny,egl,gl",
                    help="Comma-separated; those that do not work here are left out.")
    ap.add_argument("--repeat", type=int, default=1,
                    help="Rounds of all renderers in turn (a shared machine's load drifts; "
                         "each round is printed, then the median per renderer).")
    args = ap.parse_args()
    sc = builtin_scenario(args.scenario)
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, rate_hz=args.camera_hz))
    CameraSensor.render = _timed(CameraSensor.render, "render")  # type: ignore[method-assign]
    LaserModel.true_ranges = _timed(  # type: ignore[method-assign]
        LaserModel.true_ranges, "rays")
    record.Simulation.__init__ = _timed(  # type: ignore[method-assign]
        record.Simulation.__init__, "setup")
    record.Simulation.pose_people = _timed(  # type: ignore[method-assign]
        record.Simulation.pose_people, "poses")
    RecordingWriter.write = _timed(RecordingWriter.write, "writing")  # type: ignore[method-assign]
    cv2.imencode = _timed(cv2.imencode, "jpeg")
    works = {Renderer.TINY: lambda: True, Renderer.EGL: egl_available,
             Renderer.GL: gl_available}
    asked = [Renderer(name.strip()) for name in args.renderers.split(",") if name.strip()]
    renderers = [r for r in asked if works[r]()]
    for r in sorted(set(asked) - set(renderers)):
        print(f"{r.value}: not available here (apt-get install libegl1 libegl-mesa0 "
              f"libgl1-mesa-dri; pip install moderngl)")
    rates: dict[Renderer, list[float]] = {r: [] for r in renderers}
    print(f"scenario {sc.name}: {args.duration_s:g} simulated s, camera {args.camera_hz:g} Hz, "
          f"LP_NUM_THREADS={os.environ['LP_NUM_THREADS']}")
    for r in [r for _ in range(args.repeat) for r in renderers]:
        m = measure(sc, r, args.duration_s)
        rate = m["cpu_s"] / m["sim_s"]
        running = (m["cpu_s"] - m["setup"]) / m["sim_s"]
        rates[r].append(rate)
        rest = m["cpu_s"] - sum(m[k] for k in PARTS)
        print(f"{r.value:>5}: {rate:.3f} CPU s per simulated s -> {1 / rate:.2f}x real time on "
              f"one core (targets 1.2x, 5x); {1 / running:.2f}x without the set-up; wall "
              f"{m['wall_s']:.1f} s for {m['sim_s']:.1f} s")
        print(f"       render {1e3 * m['render'] / max(m['images'], 1):.1f} ms/image, jpeg "
              f"{1e3 * m['jpeg'] / max(m['images'], 1):.1f} ms/image, rays "
              f"{1e3 * m['rays'] / max(m['scans'], 1):.2f} ms/scan")
        print("       CPU s: " + ", ".join(f"{k} {m[k]:.2f}" for k in PARTS)
              + f", rest {rest:.2f}; total {m['cpu_s']:.2f}")
    median = {r: statistics.median(v) for r, v in rates.items()}
    if args.repeat > 1:
        for r, v in median.items():
            print(f"{r.value:>5}: median {v:.3f} CPU s per simulated s -> {1 / v:.2f}x real time "
                  f"over {args.repeat} rounds")
    for r in median:
        if r is not Renderer.TINY and Renderer.TINY in median:
            print(f"{r.value} is {median[Renderer.TINY] / median[r]:.2f}x faster than tiny "
                  f"(CPU time per simulated second, measured in this run)")


if __name__ == "__main__":
    main()
