"""``replay run`` throughput: frames per second with one tracker and with two (DESIGN 6, 13).

Each tracker runs in its own spawned process, so two trackers should cost about as much wall time
as the slower one alone on 2 cores. Prints, measured in this run: frames/s of alg1 alone, mil
alone, alg1 + mil, and the ratio of the two-tracker wall time to the sum of the single ones
(1.0 = no gain from the second core, 0.5 = perfect overlap). Also the same pair stepped in one
process (``isolate=False``, for reference only: it breaks DESIGN 6's independence).

    .venv/bin/python benchmarks/replay_run.py [PATH] [--end S] [--log-level off|light|full]

Without PATH it replays the first sample recording in recordings/.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path
from typing import Any


def _cpu_s() -> float:
    """CPU seconds used so far by this process and its finished children."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        use = resource.getrusage(who)
        total += use.ru_utime + use.ru_stime
    return total


def _once(path: Path, trackers: list[str], level: str, end_s: float | None,
          isolate: bool = True) -> tuple[float, float, int]:
    from replay.config import ReplayConfig
    from replay.runner import run_replay

    sinks: list[Any] = []
    with tempfile.TemporaryDirectory() as tmp:
        if level != "off":
            from replay.rerun_log import LogLevel, RerunSink

            sinks.append(RerunSink(rrd_path=Path(tmp) / "replay.rrd", level=LogLevel(level)))
        t0, c0 = time.perf_counter(), _cpu_s()
        result = run_replay(path, trackers, ReplayConfig(), out_dir=Path(tmp), end_s=end_s,
                            sinks=sinks, isolate=isolate)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
    return wall, cpu, int(result.summary["recording"]["frames"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", nargs="?", type=Path)
    parser.add_argument("--end", type=float, default=None, help="replay only up to this second")
    parser.add_argument("--log-level", default="off", choices=("off", "light", "full"))
    args = parser.parse_args()
    from replay.samples import default_sample

    path = args.path or default_sample()
    print(f"recording: {path}  (Rerun: {args.log_level}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    cases = [("alg1", ["alg1"], True), ("mil", ["mil"], True), ("alg1+mil", ["alg1", "mil"], True),
             ("alg1+mil, one process", ["alg1", "mil"], False)]
    walls: dict[str, float] = {}
    for label, trackers, isolate in cases:
        wall, cpu, frames = _once(path, trackers, args.log_level, args.end, isolate)
        walls[label] = wall
        print(f"{label:>24}: {frames} frames in {wall:6.2f} s = {frames / wall:6.1f} frames/s"
              f" (CPU {cpu:6.2f} s, all processes)")
    pair = walls["alg1+mil"] / (walls["alg1"] + walls["mil"])
    slowest = walls["alg1+mil"] / max(walls["alg1"], walls["mil"])
    print(f"two trackers / (alg1 + mil alone): {pair:.2f}  (0.5 = perfect overlap)")
    print(f"two trackers / slower one alone:   {slowest:.2f}  (1.0 = the second is free)")


if __name__ == "__main__":
    main()
