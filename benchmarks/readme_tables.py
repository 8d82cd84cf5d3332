"""The README's result tables, from one script anyone can rerun and diff.

    python benchmarks/readme_tables.py --print variants      # compute one table, print it
    python benchmarks/readme_tables.py --diff                # every table vs README.md (diff)
    python benchmarks/readme_tables.py --write variants      # replace the table in README.md

Each table is a function below and sits in README.md between ``<!-- table:NAME -->`` and
``<!-- /table:NAME -->``. ``--diff`` exits 1 when a table differs, so a changed figure shows up.

* ``variants``: shares of frames correct / false positive / lost of alg1's variants and mil on
  ten 30 s simulator runs (paper suite, 2 seeds, and two hard cases), one fresh process per
  (recording, variant), through ``benchmarks/alg1_variants.py``.
* ``hard``: every tracker on the hard suite (one seed per case, cut to 16 s), % correct / false
  positive / lost and mu per group, through ``benchmarks/hard_suite.py``.
* ``paper``: the same trackers on the paper suite (2 seeds per speed and clothing, 30 s).
* ``causes``: the hard suite's false-positive and lost episodes per cause (``replay.attribution``).
* ``perf``: the performance figures of the benchmark scripts, beside their targets.
* ``full``: the full-scale protocol, open and closed loop, from the results committed under
  ``docs/protocol/`` (files only: no simulation).
* ``protocol``: the reduced protocol (``replay protocol --runs 2 --duration-s 30``) and the same
  recordings replayed with the variant (``replay batch ... --set ...``), beside the paper's
  Table 1.

The figures depend on the renderer (RENDERER, PyBullet's EGL plugin: ``apt-get install libegl1
libegl-mesa0 libgl1-mesa-dri``) and on the versions in ``constraints.txt``; install with
``pip install -e '.[all]' -c constraints.txt`` to reproduce them. Work goes to ``--work DIR``
(default ``readme_tables_work/``), where finished recordings and units are kept between runs.
The ``perf`` table runs each benchmark script in a fresh process and reads its figures from the
script's own output, so it changes with the machine and its load (its last row says the load).
"""

from __future__ import annotations

import argparse
import difflib
import functools
import json
import math
import multiprocessing as mp
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))  # alg1_variants and hard_suite, beside this file
README = ROOT / "README.md"
DURATION_S = 30.0
#: The simulator's camera renderer of every table's recordings. Pinned: another renderer draws
#: slightly different images, and alg1's and fusion's figures follow the images.
RENDERER = "egl"
#: Variant strings of benchmarks/alg1_variants.py, with the column titles of the table.
VARIANTS = {"all+s2": "alg1, paper defaults", "common+s2": "alg1, `common`",
            "common@30+s2": "alg1, `common` + 30 deg", "mil@30": "mil (30 deg)"}
HARD = {"hard_near_walls": "hard: near walls", "hard_furniture": "hard: furniture"}
VARIANT_SETS = ["alg1.n0_columns=common", "alg1.init.init_sector_deg=30",
                "mil.init.init_sector_deg=30"]
PAPER_TABLE1 = {  # the paper's Table 1: (MIL 0.5, MIL 0.9, "Alg1 0.5 / 0.9")
    "Average distance traveled by robot, m": ("28.2", "24.1", "38 / 38"),
    "Total false positives number": ("41", "49", "0 / 0"),
    "Number of experiments": ("100", "100", "100 / 100"),
    "Total accuracy score mu": ("0.67", "0.57", "1 / 1"),
}


# --------------------------------------------------------------------------- recordings


def simulated(work: Path) -> list[tuple[str, Path]]:
    """The ten 30 s runs of the variant table: (row label, recording), simulated once.

    Through benchmarks/hard_suite.py's ``simulate_suite``: a recording is reused only when its
    marker says it was made from the same scenario, duration and renderer, so a recording left
    over from other code or settings never feeds a table.
    """
    import dataclasses
    import os

    import hard_suite as hs

    from replay.sim.scenario import builtin_scenario
    from replay.sim.suites import suite

    paper = sorted(suite("paper", runs=2, seed=0),
                   key=lambda sc: (sc.name.split("_")[1] != "trousers", sc.name))
    # the two single-file scenarios (replay/sim/scenarios/hard_*.toml), seed 0; builtin_scenario
    # raises if one goes, so no row disappears without a word
    hard = [dataclasses.replace(builtin_scenario(n), seed=0, name=f"{n}_s000") for n in HARD]
    scenarios = [*paper, *hard]
    paths, _, _ = hs.simulate_suite(work / "recordings", scenarios, DURATION_S,
                                    os.cpu_count() or 1, RENDERER)
    return [(_label(sc.name), p) for sc, p in zip(scenarios, paths, strict=True)]


def _label(name: str) -> str:
    case = name.rsplit("_s", 1)[0]
    if case in HARD:
        return HARD[case]
    m = re.match(r"paper_(\w+)_v([\d.]+)_s(\d+)", name)
    if not m:
        return name
    return f"{m.group(1)} {m.group(2)} m/s, seed {int(m.group(3))}"


# --------------------------------------------------------------------------- tables


def _pct(v: float) -> str:
    x = 100.0 * v
    return f"{x:.0f}" if abs(x - round(x)) < 1e-9 else f"{x:.1f}"


def variants(work: Path) -> str:
    """alg1 variants and mil: % correct / false positive / lost per recording.

    Each (recording, variant) result is kept in ``work/variants/`` under the recording's hash,
    so a second run (``--diff`` after ``--print``) costs nothing."""
    from alg1_variants import evaluate

    from replay.atomic import atomic_write_text
    from replay.manifest import recording_hash

    lines = ["| recording | " + " | ".join(VARIANTS.values()) + " |",
             "|---" * (len(VARIANTS) + 1) + "|"]
    ctx = mp.get_context("spawn")
    cache = work / "variants"
    cache.mkdir(parents=True, exist_ok=True)
    for label, path in simulated(work):
        sha = recording_hash(path)[:16]
        cells = []
        for variant in VARIANTS:
            kept = cache / f"{path.name}-{sha}-{variant}.json"
            if kept.is_file():
                r = json.loads(kept.read_text())
            else:
                with ctx.Pool(1) as pool:  # a fresh process per unit (DESIGN 6)
                    r = pool.apply(evaluate, (str(path), variant, False))
                atomic_write_text(kept, json.dumps(r))
            cells.append(" / ".join(_pct(r[k]) for k in ("correct", "false_positive", "lost")))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _mu_rows(results: Any) -> dict[tuple[str, str], dict[str, float]]:
    from replay.batch import mu_of

    out = {}
    for (tracker, speed), g in results.groupby(["tracker", "speed"], sort=True):
        rows = g.to_dict("records")
        out[(str(tracker), str(speed))] = {
            "robot": float(g["robot_m"].mean()), "fp": int(g["fp"].fillna(0).sum()),
            "n": len(g), "mu": mu_of(rows),
            "correct": float(g["share_correct"].mean()) if "share_correct" in g else float("nan")}
    return out


def protocol(work: Path) -> str:
    """The reduced protocol at paper defaults and with the variant, beside the paper's Table 1."""
    from replay.batch import run_batch
    from replay.config import load_config
    from replay.protocol import columns_of, run_protocol

    # the table's two columns only (replay protocol's default adds every registered tracker)
    base = run_protocol(work / "protocol", runs=2, duration_s=DURATION_S, seed=0,
                        cfg=load_config(None), renderer=RENDERER,
                        columns=columns_of(["alg1", "mil"]))
    var = run_batch([str(work / "protocol" / "recordings")], ["alg1", "mil"],
                    load_config(None, VARIANT_SETS), out_dir=work / "protocol_variant",
                    report=False)
    cols = [("alg1", "0.5"), ("alg1", "0.9"), ("mil", "0.5"), ("mil", "0.9")]
    head = ("| | alg1 0.5 | alg1 0.9 | mil 0.5 | mil 0.9 | paper MIL 0.5 | paper MIL 0.9 | "
            "paper Alg1 0.5 / 0.9 |")
    lines = [head, "|---" * 8 + "|"]
    for title, df, paper in (("**paper defaults**", base.results, True),
                             ("**`common` + 30 deg init**", var.results, False)):
        m = _mu_rows(df)
        lines.append(f"| {title} |" + " |" * 7)
        cells = {
            "Average distance traveled by robot, m": [f"{m[c]['robot']:.1f}" for c in cols],
            "Total false positives number": [str(m[c]["fp"]) for c in cols],
            "Number of experiments": [str(m[c]["n"]) for c in cols],
            "Total accuracy score mu": [f"{m[c]['mu']:.2f}" for c in cols],
        }
        if not paper:
            cells["share of frames correct"] = [f"{m[c]['correct']:.2f}" for c in cols]
        for name, values in cells.items():
            ref = PAPER_TABLE1.get(name, ("", "", "")) if paper else ("", "", "")
            lines.append(f"| {name} | " + " | ".join([*values, *ref]) + " |")
    return re.sub(r"\|  (?=\|)", "| ", "\n".join(lines))  # empty cells as "| |"


#: The committed full-scale protocol: ``LOOP/sNNN/results.parquet``, one per part (seeds NNN..),
#: merged here as ``replay protocol --merge`` merges them (docs/protocol.md, "In parts").
FULL_DIR = ROOT / "docs" / "protocol"
#: The paper's Table 1 per (tracker, speed): robot distance, false positives, runs, mu.
PAPER_ROWS = (("paper MIL", "0.5", "28.2", "41", "100", "0.67"),
              ("paper MIL", "0.9", "24.1", "49", "100", "0.57"),
              ("paper Alg1", "0.5", "38", "0", "100", "1"),
              ("paper Alg1", "0.9", "38", "0", "100", "1"))


def full(work: Path, root: Path = FULL_DIR) -> str:
    """The full-scale protocol (open and closed loop) from its committed parts, one row per
    column and speed, beside the paper's rows; reads files only."""
    from replay.protocol_merge import merged_rows, report_of

    lines = ["| loop | column | speed, m/s | runs | distance by robot, m | false positives | mu "
             "| mu 95% CI | frames correct |", "|---" * 9 + "|"]
    for loop in ("open", "closed"):
        parts = sorted((root / loop).glob("s*/results.parquet"))
        if not parts:
            lines.append(f"| {loop} | not run yet | | | | | | | |")
            continue
        _, columns, df = merged_rows(parts)  # as `replay protocol --merge` reads them
        report = report_of(df)
        order = [c.label for c in columns]  # the protocol's column order
        for label in sorted(report.corpus.groups,
                            key=lambda t: order.index(t) if t in order else len(order)):
            for speed, agg in report.corpus.groups[label].items():
                lo, hi = report.intervals[(label, speed)]
                part = df[(df["tracker"] == label) & (df["speed"].astype(str) == speed)]
                lines.append(
                    f"| {loop} | {label} | {speed} | {agg['N']} of 100 | "
                    f"{agg['mean_robot_m']:.1f} | "
                    f"{agg['N_f']} | {agg['mu']:.2f} | [{lo:.2f}, {hi:.2f}] | "
                    f"{part['share_correct'].mean():.2f} |")
    lines += [f"| paper (closed) | {t} | {v} | {n} | {d} | {f} | {m} | | |"
              for t, v, d, f, n, m in PAPER_ROWS]
    return "\n".join(lines)


#: The hard suite's columns: hard_suite.py spec -> README title.
HARD_SPECS = {"alg1": "alg1", "alg1-common30": "alg1 variant", "mil-30": "mil (30 deg)",
              "fusion": "fusion", "legs": "legs"}
HARD_DURATION_S = 16.0


@functools.cache
def _suite_runs(work: Path, name: str) -> tuple[Any, Any, list[Any]]:
    """A suite replayed by every spec of HARD_SPECS through benchmarks/hard_suite.py: the hard
    suite with one seed per case cut to 16 s, or the paper suite with 2 seeds cut to 30 s.
    Returns (the hard_suite module, its results rows, the specs); once per process, as the
    ``hard`` and ``causes`` tables share it."""
    import os

    import hard_suite as hs

    from replay.sim.suites import suite
    from replay.trackers import names

    out = work / f"{name}_suite"
    runs, duration = (1, HARD_DURATION_S) if name == "hard" else (2, DURATION_S)
    specs = hs.parse_specs(",".join(HARD_SPECS), names())
    workers = os.cpu_count() or 1
    recordings, _, _ = hs.simulate_suite(out / "recordings", list(suite(name, runs=runs, seed=0)),
                                         duration, workers, RENDERER)
    df, _, _ = hs.replay_all(recordings, specs, out, workers)
    return hs, df, specs


def _suite_table(work: Path, name: str) -> str:
    hs, df, specs = _suite_runs(work, name)
    lines = ["| group | runs | " + " | ".join(HARD_SPECS[s.label] for s in specs) + " |",
             "|---" * (len(specs) + 2) + "|"]
    groups = sorted(df["group"].astype(str).unique())
    for g in [*groups, "all"]:
        part = df if g == "all" else df[df["group"].astype(str) == g]
        cells = [f"**{g}**" if g == "all" else g, str(part["recording"].nunique())]
        for s in specs:
            r = hs.summarise(part[part["label"] == s.label])
            cells.append(f"{r['correct']:.0f} / {r['false_positive']:.0f} / {r['lost']:.0f}, "
                         f"{r['mu']:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    cells = ["identity switches (CLEAR MOT, all)", str(df["recording"].nunique())]
    for s in specs:
        n = hs.summarise(df[df["label"] == s.label])["id_switches"]
        cells.append("-" if math.isnan(n) else f"{n:.0f}")
    lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def hard(work: Path) -> str:
    """Every tracker on the hard suite: % correct / FP / lost and mu per group."""
    return _suite_table(work, "hard")


def paper(work: Path) -> str:
    """Every tracker on the paper suite (2 seeds, 30 s): % correct / FP / lost and mu."""
    return _suite_table(work, "paper")


def causes(work: Path) -> str:
    """False-positive and lost episodes of the hard suite per tracker and cause."""
    from replay.attribution import CAUSES

    hs, _, specs = _suite_runs(work, "hard")
    runs = hs.scored_runs(work / "hard_suite", specs)
    lines = ["| tracker | kind | episodes | " + " | ".join(CAUSES) + " |",
             "|---" * (len(CAUSES) + 3) + "|"]
    for s in specs:
        mine = [r for r in runs if r["label"] == s.label]
        for kind, key in (("false positive", "fp"), ("lost", "lost")):
            n = hs.cause_counts(mine, key)
            lines.append(f"| {HARD_SPECS[s.label]} | {kind} | {sum(n)} | "
                         + " | ".join(map(str, n)) + " |")
    return "\n".join(lines)


@functools.cache
def _bench(args: tuple[str, ...]) -> str:
    """The output of ``python benchmarks/<args>`` (a fresh process, as a user runs it)."""
    import subprocess

    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / args[0]), *args[1:]],
                          capture_output=True, text=True, check=False, cwd=ROOT)
    if done.returncode:
        raise RuntimeError(f"benchmarks/{' '.join(args)} failed: {done.stderr.strip()[-300:]}")
    return done.stdout


def _find(pattern: str, text: str, what: str) -> list[str]:
    """Every match of ``pattern`` (its first group) in a benchmark's output; an error when none."""
    found = re.findall(pattern, text)
    if not found:
        raise RuntimeError(f"{what}: no {pattern!r} in the benchmark's output")
    return [f if isinstance(f, str) else f[0] for f in found]


def _perf_ingest() -> str:
    cells = []
    for fmt in ("mcap", "sqlite3", "ros1"):
        out = _bench(("ingest.py", "--format", fmt))
        ratio = _find(r"cpu time: .*ratio ([\d.]+)", out, "ingest")[0]
        cells.append(f"{ratio}x ({fmt})")
    return ", ".join(cells)


def _perf_memory() -> str:
    out = _bench(("ingest.py", "--format", "mcap"))
    ratio = _find(r"peak memory \(rss\): .*ratio ([\d.]+)", out, "memory")[0]
    return f"{ratio}x RSS"


def _perf_rerun() -> str:
    out = _bench(("rerun_overhead.py",))
    best = _find(r"ratio with/without \(best\): ([\d.]+)x", out, "rerun")[0]
    med = _find(r"ratio with/without \(best\): [\d.]+x\s+\(median: ([\d.]+)x", out, "rerun")[0]
    per_min = _find(r"\.rrd size \(full\): .* = ([\d.]+) MB per minute", out, "rrd")[0]
    return (f"{float(best):.2f}x best, {float(med):.2f}x median; {float(per_min):.0f} MB of "
            ".rrd a minute")


def _perf_batch() -> str:
    out = _bench(("batch.py",))
    ratio = _find(r"throughput 2 vs 1 workers: ([\d.]+)x", out, "batch")[0]
    same = _find(r"results identical 1 vs 2 workers: (\w+)", out, "batch")[0]
    ray = re.search(r"\(([+-][\d.]+) s per unit\)", out)
    return (f"{ratio}x; results identical on 1 and 2 workers: {same.lower()}"
            + (f"; Ray {ray.group(1)} s per unit" if ray else ""))


def _tracker_out() -> str:
    """benchmarks/tracker.py on the bundled sample with a table and a crossing person."""
    return _bench(("tracker.py", str(ROOT / "recordings" / "03_hard_table_crossing")))


def _perf_alg1() -> str:
    return _find(r"ratio alg1 own work / LRF TrackerMIL update:\s+([\d.]+)", _tracker_out(),
                 "alg1")[0]


def _perf_fusion() -> str:
    return _find(r"ratio fusion own work / camera TrackerMIL update:\s+([\d.]+)",
                 _tracker_out(), "fusion")[0]


def _perf_legs() -> str:
    out = _tracker_out()
    ms = _find(r"legs step \(whole\)\s+([\d.]+)", out, "legs")[0]
    ratio = _find(r"ratio legs step / camera TrackerMIL update:\s+([\d.]+)", out, "legs")[0]
    return f"{ms} ms, {ratio} of an update"


def _perf_sim() -> str:
    out = _bench(("sim.py",))
    found = re.findall(r"^\s*(\w+): [\d.]+ CPU s per simulated s -> ([\d.]+)x real time", out,
                       re.M)
    if not found:
        raise RuntimeError("sim.py: no real-time factor in its output")
    return ", ".join(f"{name} {x}x" for name, x in found)


#: The performance table: (what, target, how to measure it from a benchmark's output).
PERF: list[tuple[str, str, Callable[[], str]]] = [
    ("frame assembly vs a bare rosbags AnyReader loop (`ingest.py`)", "<= 1.5x", _perf_ingest),
    ("peak memory, 10x vs 1x recording length (`ingest.py`)", "<= 1.2x", _perf_memory),
    ("alg1's own work vs one TrackerMIL update (`tracker.py`, sample 03)", "<= 0.3", _perf_alg1),
    ("Rerun logging overhead (`rerun_overhead.py`)", "<= 1.25x", _perf_rerun),
    ("fusion's own work vs one TrackerMIL update (`tracker.py`, sample 03)", "<= 0.5",
     _perf_fusion),
    ("legs per scan (`tracker.py`, sample 03)", "<= 3 ms, < 0.1 of a TrackerMIL update",
     _perf_legs),
    ("simulator, camera at 10 Hz, one core (`sim.py`)", ">= 5x real time", _perf_sim),
    ("batch, 2 workers vs 1 (`batch.py`)", ">= 1.8x", _perf_batch),
]


def perf(work: Path) -> str:
    """Every performance figure of the README, each from its benchmark script's own output."""
    import os

    lines = ["| what | target | measured |", "|---|---|---|"]
    loads = []
    for what, target, measure in PERF:
        loads.append(os.getloadavg()[0])
        lines.append(f"| {what} | {target} | {measure()} |")
    lines.append(f"| load average while measuring (2 cores) | | {min(loads):.1f}-"
                 f"{max(loads):.1f} |")
    return "\n".join(lines)


TABLES: dict[str, Callable[[Path], str]] = {"variants": variants, "protocol": protocol,
                                            "full": full,
                                            "hard": hard, "causes": causes, "paper": paper,
                                            "perf": perf}


# --------------------------------------------------------------------------- README blocks


def block_re(name: str) -> re.Pattern[str]:
    return re.compile(rf"(<!-- table:{re.escape(name)} -->\n)(.*?)(\n<!-- /table:"
                      rf"{re.escape(name)} -->)", re.S)


def current(text: str, name: str) -> str:
    """The table now between ``name``'s markers in ``text``; ValueError when unmarked."""
    m = block_re(name).search(text)
    if m is None:
        raise ValueError(f"README.md has no <!-- table:{name} --> block")
    return m.group(2)


def replace(text: str, name: str, table: str) -> str:
    """``text`` with ``name``'s marked block holding ``table``."""
    current(text, name)
    return block_re(name).sub(lambda m: m.group(1) + table.strip("\n") + m.group(3), text,
                              count=1)


def diff(text: str, name: str, table: str) -> str:
    """A unified diff of ``name``'s block, README -> freshly computed ("" when equal)."""
    old = current(text, name).splitlines(keepends=True)
    new = (table.strip("\n") + "\n").splitlines(keepends=True)
    if old and not old[-1].endswith("\n"):
        old[-1] += "\n"
    return "".join(difflib.unified_diff(old, new, f"README.md ({name})", f"computed ({name})"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--print", action="store_true", help="print the computed tables")
    mode.add_argument("--diff", action="store_true", help="diff them against README.md")
    mode.add_argument("--write", action="store_true", help="write them into README.md")
    ap.add_argument("tables", nargs="*", help=f"which tables: {', '.join(TABLES)} (default: all)")
    ap.add_argument("--work", type=Path, default=Path("readme_tables_work"))
    ap.add_argument("--readme", type=Path, default=README)
    args = ap.parse_args(argv)
    names = list(args.tables) or list(TABLES)
    unknown = [n for n in names if n not in TABLES]
    if unknown:
        ap.error(f"unknown table(s) {', '.join(unknown)} (known: {', '.join(TABLES)})")
    text = args.readme.read_text(encoding="utf-8")
    for name in names:
        current(text, name)  # fail before hours of work on an unmarked README
    changed = False
    for name in names:
        table = TABLES[name](args.work)
        if args.print:
            print(table)
        elif args.diff:
            d = diff(text, name, table)
            changed |= bool(d)
            sys.stdout.write(d or f"{name}: README.md matches\n")
        else:
            text = replace(text, name, table)
    if args.write:
        args.readme.write_text(text, encoding="utf-8")
        print(json.dumps({"written": names}))
    return 1 if changed else 0


if __name__ == "__main__":
    raise SystemExit(main())
