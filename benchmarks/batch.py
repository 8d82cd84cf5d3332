"""Batch throughput: 1 vs 2 local workers, and Ray's overhead against local processes (DESIGN 13).

Also what the preloaded fork server saves: 1 worker with units forked from it against units
spawned as new interpreters (the same units, identical results), in wall seconds per unit.

Target: 2 workers give at least 1.8x the throughput of 1 on 2 cores. Every run starts from an empty
cache, so each unit is really computed. Prints the ratios measured in this run and the absolute
times.

    .venv/bin/python benchmarks/batch.py [--recordings 6] [--duration-s 6] [--no-ray] [PATH ...]

Without PATHs it writes short synthetic recordings (tests/synth.py) into a temp folder.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRACKERS = ["alg1", "mil"]


def _corpus(folder: Path, n: int, duration_s: float) -> list[Path]:
    sys.path.insert(0, str(ROOT / "tests"))
    from synth import SynthSpec, Walker, write_recording

    paths = []
    for i in range(n):
        speed = (0.5, 0.9)[i % 2]
        path = folder / f"bench_trousers_v{speed}_s{i:03d}.mcap"
        write_recording(path, SynthSpec(duration_s=duration_s, seed=i,
                                        target=Walker((1.0, 0.0), (speed, 0.0), sway_m=0.2)))
        paths.append(path)
    return paths


def _timed(paths: list[Path], out: Path, executor) -> tuple[float, object]:
    from replay.batch import run_batch
    from replay.config import ReplayConfig

    t0 = time.perf_counter()
    result = run_batch(paths, TRACKERS, ReplayConfig(), out_dir=out, executor=executor,
                       report=False)
    elapsed = time.perf_counter() - t0
    if result.errors:
        raise SystemExit(f"units failed: {result.errors[0]}")
    return elapsed, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="*", type=Path)
    ap.add_argument("--recordings", type=int, default=6)
    ap.add_argument("--duration-s", type=float, default=6.0)
    ap.add_argument("--no-ray", action="store_true")
    args = ap.parse_args()

    from replay.batch import LocalExecutor, RayExecutor, open_batch

    with tempfile.TemporaryDirectory(prefix="replay-bench-") as tmp_name:
        tmp = Path(tmp_name)
        paths = args.paths or _corpus(tmp / "corpus", args.recordings, args.duration_s)
        open_batch(paths, tmp / "hash-warmup")  # page cache warm for every contender
        units = len(paths) * len(TRACKERS)
        t1, r1 = _timed(paths, tmp / "w1", LocalExecutor(1))
        t2, r2 = _timed(paths, tmp / "w2", LocalExecutor(2))
        ts, rs = _timed(paths, tmp / "spawn", LocalExecutor(1, preload=False))
        same = r1.results.equals(r2.results)
        print(f"units: {units} ({len(paths)} recordings x {len(TRACKERS)} trackers), "
              f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} "
              "(other work on the machine lowers the ratio)")
        print(f"local 1 worker : {t1:7.2f} s  ({units / t1:.3f} units/s)")
        print(f"local 2 workers: {t2:7.2f} s  ({units / t2:.3f} units/s)")
        print(f"throughput 2 vs 1 workers: {t1 / t2:.2f}x (target >= 1.8x on 2 cores)")
        print(f"results identical 1 vs 2 workers: {same}")
        print(f"local 1 worker, spawned units: {ts:7.2f} s; the fork server saves "
              f"{(ts - t1) / units:.2f} s per unit ({ts / t1:.2f}x); results identical: "
              f"{rs.results.equals(r1.results)}")
        if args.no_ray:
            return
        try:
            import ray
        except ImportError:
            print("ray: not installed (pip install 'replay[cluster]')")
            return
        t0 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        t_init = time.perf_counter() - t0
        try:
            tr, rr = _timed(paths, tmp / "ray", RayExecutor(None))
        finally:
            ray.shutdown()
        print(f"ray start (2 CPUs): {t_init:7.2f} s (once per batch, not per unit)")
        print(f"ray 2 workers  : {tr:7.2f} s  ({units / tr:.3f} units/s)")
        print(f"ray overhead vs local 2 workers: {tr / t2:.2f}x wall time "
              f"({(tr - t2) / units:+.2f} s per unit), {(tr + t_init) / t2:.2f}x with start-up")
        print(f"results identical ray vs local: {rr.results.equals(r2.results)}")


if __name__ == "__main__":
    main()
