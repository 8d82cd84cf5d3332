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
* ``causes``: the same runs' false-positive and lost episodes per cause (``replay.attribution``).
* ``protocol``: the reduced protocol (``replay protocol --runs 2 --duration-s 30``) and the same
  recordings replayed with the variant (``replay batch ... --set ...``), beside the paper's
  Table 1.

The figures depend on the versions in ``constraints.txt`` (OpenCV above all); install with
``pip install -e '.[all]' -c constraints.txt`` to reproduce them. Work goes to ``--work DIR``
(default ``readme_tables_work/``), where finished recordings and units are kept between runs.
The performance table is not made here: each benchmark script prints its own figures.
"""

from __future__ import annotations

import argparse
import difflib
import json
import multiprocessing as mp
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DURATION_S = 30.0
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
    """The ten 30 s runs of the variant table: (row label, recording), simulated once."""
    from replay.sim.record import simulate
    from replay.sim.suites import suite

    out = work / "recordings"
    rows: list[tuple[str, Path]] = []
    paper = sorted(suite("paper", runs=2, seed=0),
                   key=lambda sc: (sc.name.split("_")[1] != "trousers", sc.name))
    hard = [sc for sc in suite("hard", runs=1, seed=0) if sc.name.rsplit("_s", 1)[0] in HARD]
    for sc in [*paper, *hard]:
        found = [p for p in out.glob(f"{sc.name}*") if not p.name.endswith(".tmp")]
        path = found[0] if found else simulate(sc, out, duration_s=DURATION_S).path
        rows.append((_label(sc.name), Path(path)))
    return rows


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
    """alg1 variants and mil: % correct / false positive / lost per recording."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from alg1_variants import evaluate

    lines = ["| recording | " + " | ".join(VARIANTS.values()) + " |",
             "|---" * (len(VARIANTS) + 1) + "|"]
    ctx = mp.get_context("spawn")
    for label, path in simulated(work):
        cells = []
        for variant in VARIANTS:
            with ctx.Pool(1) as pool:  # a fresh process per unit (DESIGN 6)
                r = pool.apply(evaluate, (str(path), variant, False))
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
    from replay.protocol import run_protocol

    base = run_protocol(work / "protocol", runs=2, duration_s=DURATION_S, seed=0,
                        cfg=load_config(None))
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
    return "\n".join(lines).replace("|  |", "| |")


#: The hard suite's columns: hard_suite.py spec -> README title.
HARD_SPECS = {"alg1": "alg1", "alg1-common30": "alg1 variant", "mil-30": "mil (30 deg)",
              "fusion": "fusion", "legs": "legs"}
HARD_DURATION_S = 16.0


def _hard_suite(work: Path) -> tuple[Any, Any, list[Any]]:
    """The hard suite, one seed per case cut to 16 s, replayed by every spec of HARD_SPECS:
    (the hard_suite module, its results rows, the specs)."""
    import os

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import hard_suite as hs

    from replay.sim.suites import suite
    from replay.trackers import names

    out = work / "hard_suite"
    specs = hs.parse_specs(",".join(HARD_SPECS), names())
    workers = os.cpu_count() or 1
    recordings, _, _ = hs.simulate_suite(out / "recordings", list(suite("hard", runs=1, seed=0)),
                                         HARD_DURATION_S, workers)
    df, _, _ = hs.replay_all(recordings, specs, out, workers)
    return hs, df, specs


def hard(work: Path) -> str:
    """Every tracker on the hard suite: % correct / FP / lost and mu per group."""
    hs, df, specs = _hard_suite(work)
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
    return "\n".join(lines)


def causes(work: Path) -> str:
    """False-positive and lost episodes of the hard suite per tracker and cause."""
    from replay.attribution import CAUSES

    hs, _, specs = _hard_suite(work)
    runs = hs.scored_runs(work / "hard_suite", specs)
    lines = ["| tracker | kind | episodes | " + " | ".join(CAUSES) + " |",
             "|---" * (len(CAUSES) + 3) + "|"]
    for s in specs:
        mine = [r for r in runs if r["label"] == s.label]
        for kind, key in (("false positive", "fp"), ("lost", "lost")):
            n = [sum(int(r.get(f"{key}_{c}") or 0) for r in mine) for c in CAUSES]
            lines.append(f"| {HARD_SPECS[s.label]} | {kind} | {sum(n)} | "
                         + " | ".join(map(str, n)) + " |")
    return "\n".join(lines)


TABLES: dict[str, Callable[[Path], str]] = {"variants": variants, "protocol": protocol,
                                            "hard": hard, "causes": causes}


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
