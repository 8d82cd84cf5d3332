"""Rerun logging overhead: a replay's wall time with and without the Rerun sink (DESIGN 13).

Target: the sink adds at most 25% (ratio <= 1.25). Runs without and with the sink alternate
(``--reps`` times each, after one warm-up) and the best time of each counts, so load from other
processes hits both alike. Also prints the .rrd size per minute of recording at each level.

    .venv/bin/python benchmarks/rerun_overhead.py [--reps 3] [--level full] [PATH]

PATH defaults to the sample recording in recordings/, else a 20 s synthetic recording
(tests/synth.py) written to a temp folder.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRACKERS = ["alg1", "mil"]


def _recording(arg: str | None, folder: Path) -> Path:
    if arg:
        return Path(arg)
    from replay.samples import sample_recordings

    found = sample_recordings()
    if found:
        return found[0]
    sys.path.insert(0, str(ROOT / "tests"))
    from synth import SynthSpec, Walker, write_recording

    path = folder / "synthetic.mcap"
    print(f"no sample recording in recordings/: writing {path.name} (20 s)")
    spec = SynthSpec(duration_s=20.0, others=(Walker((3.0, -1.0), (0.3, 0.05)),))
    return write_recording(path, spec).path


def _run(rec: Path, out: Path, level: str | None) -> tuple[float, Path | None, float]:
    from replay.config import ReplayConfig
    from replay.rerun_log import LogLevel, RerunSink
    from replay.runner import run_replay

    sinks = [] if level is None else [RerunSink(rrd_path=out / "replay.rrd",
                                                level=LogLevel(level))]
    t0 = time.perf_counter()
    result = run_replay(rec, TRACKERS, ReplayConfig(), out_dir=out, sinks=sinks)
    elapsed = time.perf_counter() - t0
    return elapsed, result.rrd_path, float(result.summary["recording"]["duration_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--level", choices=["full", "light"], default="full")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="rerun-bench-") as tmp:
        folder = Path(tmp)
        rec = _recording(args.path, folder)
        print(f"recording: {rec}  trackers: {', '.join(TRACKERS)}  level: {args.level}")
        _run(rec, folder / "warm", None)
        times: dict[str, list[float]] = {"without": [], "with": []}
        for i in range(args.reps):
            times["without"].append(_run(rec, folder / f"off{i}", None)[0])
            elapsed, rrd, duration_s = _run(rec, folder / f"on{i}", args.level)
            times["with"].append(elapsed)
        assert rrd is not None
        size_full = rrd.stat().st_size
        other = "light" if args.level == "full" else "full"
        _, rrd_other, _ = _run(rec, folder / "other", other)
        assert rrd_other is not None
        size_other = rrd_other.stat().st_size

    best = {k: min(v) for k, v in times.items()}
    med = {k: statistics.median(v) for k, v in times.items()}
    ratio = best["with"] / best["without"]
    print(f"replay without Rerun: best {best['without']:.2f} s, median {med['without']:.2f} s "
          f"({', '.join(f'{t:.2f}' for t in times['without'])})")
    print(f"replay with Rerun ({args.level}): best {best['with']:.2f} s, median "
          f"{med['with']:.2f} s ({', '.join(f'{t:.2f}' for t in times['with'])})")
    print(f"ratio with/without (best): {ratio:.3f}x  (median: {med['with'] / med['without']:.3f}x)"
          f"  target <= 1.25x: {'met' if ratio <= 1.25 else 'NOT met'}")
    minutes = duration_s / 60.0
    print(f"recording duration: {duration_s:.1f} s")
    print(f".rrd size ({args.level}): {size_full / 1e6:.2f} MB = "
          f"{size_full / 1e6 / minutes:.1f} MB per minute of recording")
    print(f".rrd size ({other}): {size_other / 1e6:.2f} MB = "
          f"{size_other / 1e6 / minutes:.1f} MB per minute of recording")


if __name__ == "__main__":
    main()
