"""Simulator speed per camera renderer, side by side in one run (DESIGN 13 and 15).

For each renderer (TinyRenderer, and PyBullet's EGL plugin where it works) the same scenario is
simulated for the same length, one after the other in this process, with llvmpipe kept to one
thread (``LP_NUM_THREADS=1``). The figure is CPU time per simulated second (the machine is shared,
so wall time says little), and its inverse, the real-time factor on one core; the targets are
1.2x (DESIGN 13) and 5x (DESIGN 15) with the camera at 10 Hz. Also printed: where the CPU time
goes (render, ray casts, the rest: set-up, poses, JPEG, messages, writing) and the ratio of
the renderers.

    python benchmarks/sim.py [--duration-s 20] [--camera-hz 10] [--scenario paper]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("LP_NUM_THREADS", "1")  # one core, before the EGL driver loads

from replay.sim import record
from replay.sim.render import Renderer, egl_available
from replay.sim.scenario import builtin_scenario
from replay.sim.sensors import CameraSensor, LaserModel

SPENT = {"render": 0.0, "rays": 0.0}


def _timed(fn: Any, key: str) -> Any:
    def wrapper(*a: Any, **k: Any) -> Any:
        t0 = time.process_time()
        try:
            return fn(*a, **k)
        finally:
            SPENT[key] += time.process_time() - t0

    return wrapper


def measure(sc: Any, renderer: Renderer, duration_s: float) -> dict[str, float]:
    SPENT.update(render=0.0, rays=0.0)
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
    args = ap.parse_args()
    sc = builtin_scenario(args.scenario)
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, rate_hz=args.camera_hz))
    CameraSensor.render = _timed(CameraSensor.render, "render")  # type: ignore[method-assign]
    LaserModel.true_ranges = _timed(  # type: ignore[method-assign]
        LaserModel.true_ranges, "rays")
    renderers = [Renderer.TINY] + ([Renderer.EGL] if egl_available() else [])
    if len(renderers) == 1:
        print("EGL: not available here (apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri)")
    rates = {}
    print(f"scenario {sc.name}: {args.duration_s:g} simulated s, camera {args.camera_hz:g} Hz, "
          f"LP_NUM_THREADS={os.environ['LP_NUM_THREADS']}")
    for r in renderers:
        m = measure(sc, r, args.duration_s)
        rate = m["cpu_s"] / m["sim_s"]
        rates[r] = rate
        rest = m["cpu_s"] - m["render"] - m["rays"]
        print(f"{r.value:>5}: {rate:.3f} CPU s per simulated s -> {1 / rate:.2f}x real time on "
              f"one core (targets 1.2x, 5x); wall {m['wall_s']:.1f} s for {m['sim_s']:.1f} s")
        print(f"       render {1e3 * m['render'] / max(m['images'], 1):.1f} ms/image, rays "
              f"{1e3 * m['rays'] / max(m['scans'], 1):.2f} ms/scan, rest {rest:.2f} s of "
              f"{m['cpu_s']:.2f} CPU s")
    if Renderer.EGL in rates:
        print(f"egl is {rates[Renderer.TINY] / rates[Renderer.EGL]:.2f}x faster than tiny "
              f"(CPU time per simulated second, measured in this run)")


if __name__ == "__main__":
    main()
