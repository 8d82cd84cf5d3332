"""Simulator speed: simulated seconds per wall second for the default scenario (DESIGN 13).

Target: at least 1.2x real time with the camera at 10 Hz, on one core. Prints the ratio measured in
this run, the absolute times, and where the time goes (rendering, ray casts, the rest), plus the
process CPU time. The simulator is single-threaded (one core); on a busy machine its wall time
and CPU time part ways, so both ratios are printed.

    .venv/bin/python benchmarks/sim.py [--duration-s 30] [--camera-hz 10] [--scenario paper]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from replay.sim import record
from replay.sim.scenario import builtin_scenario
from replay.sim.sensors import CameraSensor, LaserModel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=30.0)
    ap.add_argument("--camera-hz", type=float, default=10.0)
    ap.add_argument("--scenario", default="paper")
    args = ap.parse_args()
    sc = builtin_scenario(args.scenario)
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, rate_hz=args.camera_hz))
    spent = {"render": 0.0, "rays": 0.0}

    def timed(fn, key):  # type: ignore[no-untyped-def]
        def wrapper(*a, **k):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[key] += time.perf_counter() - t0

        return wrapper

    CameraSensor.render = timed(CameraSensor.render, "render")  # type: ignore[method-assign]
    LaserModel.true_ranges = timed(LaserModel.true_ranges, "rays")  # type: ignore[method-assign]
    with tempfile.TemporaryDirectory() as tmp:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        result = record.simulate(sc, Path(tmp), duration_s=args.duration_s)
        wall = time.perf_counter() - wall0
        cpu = time.process_time() - cpu0
        size = sum(f.stat().st_size for f in result.path.rglob("*") if f.is_file())
    sim_s = result.duration_s
    print(f"scenario {sc.name}: {sim_s:.1f} simulated s, camera {args.camera_hz:g} Hz, "
          f"{result.scans} scans, {result.images} images, {size / 1e6:.1f} MB")
    print(f"wall {wall:.2f} s  ->  {sim_s / wall:.2f}x real time (target >= 1.2x)")
    print(f"cpu  {cpu:.2f} s  ->  {sim_s / cpu:.2f}x real time per CPU second")
    other = wall - spent["render"] - spent["rays"]
    print(f"  render {spent['render']:.2f} s ({1e3 * spent['render'] / max(result.images, 1):.1f} "
          f"ms/image), rays {spent['rays']:.2f} s "
          f"({1e3 * spent['rays'] / max(result.scans, 1):.2f} ms/scan), rest {other:.2f} s "
          f"(setup, poses, JPEG, messages, writing)")


if __name__ == "__main__":
    main()
