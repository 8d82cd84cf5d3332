"""Every tracker on the hard suite: shares correct / false positive / lost and mu per group.

Simulates the ``hard`` suite (``replay.sim.suites``: 25 cases in 10 groups, ``--runs``
seeds each) into ``OUT/recordings``, replays every requested tracker over every recording through
``replay.batch`` (one fresh process per unit, cached under ``OUT/replay``), and prints one
Markdown table: a row per group and an ``all`` row, per tracker the shares of frames correct /
false positive / lost in % (frame-weighted, DESIGN 7.2), the paper's mu (Eq. 5) and, when the
results carry them, identity switches. Both steps resume: a recording whose marker names its
scenario is not simulated again, a finished unit is not replayed again. ``--suite paper`` runs
the paper suite the same way (its groups are then its speed x clothing combinations).

    python benchmarks/hard_suite.py [--runs 3] [--seed 0] [--duration-s S] [--out DIR]
        [--trackers alg1,alg1-common30,mil-30,fusion,legs] [--groups a,b] [--workers N]
        [--by group|scenario] [--suite hard|paper] [--causes] [--renderer R]

Tracker specs: ``alg1`` (paper defaults), ``alg1-common30`` (the README's variant: n0 over
common columns, 30 deg initial sector), ``mil`` (defaults), ``mil-30`` (30 deg sector, as the
README's variant runs it), ``fusion`` and ``legs`` (their defaults), or
``LABEL=TRACKER[;section.key=value...]`` for any registered tracker and overrides. By default
every one of alg1, alg1-common30, mil-30, fusion and legs that is registered
(``replay.trackers.names()``).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import math
import multiprocessing
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

VARIANT = ("alg1.n0_columns=common", "alg1.init.init_sector_deg=30",
           "mil.init.init_sector_deg=30")
SPECS: dict[str, tuple[str, tuple[str, ...]]] = {
    "alg1": ("alg1", ()),
    "alg1-common30": ("alg1", VARIANT),
    "mil": ("mil", ()),
    "mil-30": ("mil", VARIANT),
    "fusion": ("fusion", ()),
    "legs": ("legs", ()),
}
DEFAULT = ("alg1", "alg1-common30", "mil-30", "fusion", "legs")


@dataclass(frozen=True)
class Spec:
    """One column of the table: a tracker under a set of config overrides."""

    label: str
    tracker: str
    overrides: tuple[str, ...]


def parse_specs(text: str | None, registered: Sequence[str]) -> list[Spec]:
    """The tracker specs of ``--trackers`` (default: DEFAULT, those registered)."""
    if text is None:
        return [Spec(k, *SPECS[k]) for k in DEFAULT if SPECS[k][0] in registered]
    out = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        if item in SPECS:
            spec = Spec(item, *SPECS[item])
        elif "=" in item:
            label, rest = item.split("=", 1)
            tracker, *overrides = rest.split(";")
            spec = Spec(label, tracker, tuple(overrides))
        else:
            raise SystemExit(f"unknown tracker spec {item!r} (known: {', '.join(SPECS)}, or "
                             "LABEL=TRACKER;section.key=value;...)")
        if spec.tracker not in registered:
            raise SystemExit(f"{spec.label}: tracker {spec.tracker!r} is not registered "
                             f"({', '.join(registered)})")
        out.append(spec)
    return out


# --------------------------------------------------------------------------- simulation


def _fingerprint(scenario: Any, duration_s: float | None, renderer: str = "auto") -> str:
    """What a recording was made from; a pinned renderer is part of it (the images differ)."""
    pinned = "" if renderer == "auto" else f"|{renderer}"
    return hashlib.sha256(f"{scenario!r}|{duration_s!r}{pinned}".encode()).hexdigest()


def _marker(path: Path) -> Path:
    return path.with_name(f".{path.name}.scenario")


def simulate_case(scenario: Any, out_dir: Path, duration_s: float | None,
                  fingerprint: str, renderer: str = "auto") -> tuple[str, float]:
    """Simulate one case in this fresh process; its path and the wall seconds it took."""
    from replay.atomic import atomic_write_text
    from replay.sim.record import output_path, simulate

    stale = output_path(scenario, out_dir)  # made by other code or settings: made again
    if stale.is_dir():
        shutil.rmtree(stale)
    elif stale.exists():
        stale.unlink()
    t0 = time.perf_counter()
    result = simulate(scenario, out_dir, duration_s=duration_s, renderer=renderer)
    atomic_write_text(_marker(result.path), fingerprint)
    return str(result.path), time.perf_counter() - t0


def simulate_suite(out_dir: Path, scenarios: list[Any], duration_s: float | None,
                   workers: int, renderer: str = "auto") -> tuple[list[Path], float, float]:
    """The recordings of ``scenarios``, simulating only those missing; (paths, simulated
    seconds, wall seconds) of the ones simulated now. ``renderer``: replay.sim.render's."""
    from replay.sim.record import output_path

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [output_path(sc, out_dir) for sc in scenarios]
    todo = [i for i, (sc, p) in enumerate(zip(scenarios, paths, strict=True))
            if not (p.exists() and _marker(p).is_file()
                    and _marker(p).read_text() == _fingerprint(sc, duration_s, renderer))]
    print(f"simulate: {len(todo)} of {len(scenarios)} recordings to make", file=sys.stderr)
    sim_s = wall_s = 0.0
    if todo:
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx,
                                    max_tasks_per_child=1) as pool:
            futures = {pool.submit(simulate_case, scenarios[i], out_dir, duration_s,
                                   _fingerprint(scenarios[i], duration_s, renderer), renderer): i
                       for i in todo}
            for fut in cf.as_completed(futures):
                sc = scenarios[futures[fut]]
                _, took = fut.result()
                sim_s += min(sc.duration_s, duration_s or sc.duration_s)
                wall_s += took
                print(f"  {sc.name}: {took:.1f} s", file=sys.stderr)
    return paths, sim_s, wall_s


# --------------------------------------------------------------------------- replay


def config_key(overrides: Sequence[str]) -> str:
    """The folder under ``OUT/replay`` of the units run with ``overrides``."""
    return hashlib.sha256("|".join(sorted(overrides)).encode()).hexdigest()[:10]


def replay_all(recordings: list[Path], specs: list[Spec], out: Path,
               workers: int) -> tuple[Any, int, float]:
    """Results rows of every (recording, spec), labelled; (frame, units computed, wall s)."""
    import pandas as pd

    from replay.batch import LocalExecutor, hash_recordings, run_batch
    from replay.config import ReplayConfig, apply_overrides

    hashed = hash_recordings(recordings, out / "hashes.json")
    by_config: dict[tuple[str, ...], list[Spec]] = {}
    for s in specs:
        by_config.setdefault(s.overrides, []).append(s)
    frames, computed, wall = [], 0, 0.0
    executor = LocalExecutor(workers)
    for overrides, group in by_config.items():
        cfg = apply_overrides(ReplayConfig(), overrides)
        key = config_key(overrides)
        t0 = time.perf_counter()
        done = run_batch(hashed, sorted({s.tracker for s in group}), cfg,
                         out_dir=out / "replay" / key, executor=executor, report=False)
        wall += time.perf_counter() - t0
        computed += done.computed
        for err in done.errors:
            print(f"error: {err}", file=sys.stderr)
        for s in group:
            df = done.results[done.results["tracker"] == s.tracker].copy()
            df["label"] = s.label
            df["clear_mot_id_switches"] = id_switches(df, out / "replay" / key)
            frames.append(df)
    return pd.concat(frames, ignore_index=True), computed, wall


def id_switches(df: Any, root: Path) -> list[float]:
    """CLEAR MOT identity switches (py-motmetrics, over every person track and truth) per
    results row, from its unit's summary.json (cached units included); NaN where a unit's
    summary has none."""
    import json

    out = []
    for unit_dir, tables, tracker in zip(df["unit_dir"], df["tables"], df["tracker"],
                                         strict=True):
        table = root / unit_dir / json.loads(tables)[tracker]
        try:
            summary = json.loads((table.parent / "summary.json").read_text())
            out.append(float(summary["trackers"][tracker]["clear_mot"]["id_switches"]))
        except (OSError, ValueError, KeyError, TypeError):
            out.append(math.nan)
    return out


# --------------------------------------------------------------------------- table


def _id_switch_column(df: Any) -> str | None:
    return next((c for c in df.columns if c.endswith("id_switches")), None)


def summarise(rows: Any) -> dict[str, float]:
    """Frame-weighted shares (%), mu and identity switches of a group of results rows."""
    from replay.batch import mu_of

    w = rows["frames"].fillna(0).to_numpy(dtype=float)
    out = {}
    for key in ("correct", "false_positive", "lost"):
        v = rows[f"share_{key}"].to_numpy(dtype=float)
        ok = ~(v != v)  # not NaN
        out[key] = 100.0 * float((v[ok] * w[ok]).sum() / w[ok].sum()) if w[ok].sum() else math.nan
    out["mu"] = mu_of(rows.to_dict("records"))
    col = _id_switch_column(rows)
    # a run whose summary has no CLEAR MOT makes the group's count unknown, not smaller
    out["id_switches"] = float(rows[col].sum(skipna=False)) if col else math.nan
    out["runs"] = float(len(rows))
    return out


def markdown(df: Any, labels: list[str], by: str) -> str:
    """One row per group (``by``) and an ``all`` row; per tracker shares and mu (and IDs)."""
    ids = _id_switch_column(df) is not None
    head = [by, "runs"]
    for label in labels:
        head += [f"{label} correct / FP / lost %", f"{label} mu"] + (
            [f"{label} ID sw."] if ids else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    groups = sorted(df[by].astype(str).unique())
    for g in [*groups, "all"]:
        part = df if g == "all" else df[df[by].astype(str) == g]
        cells = [f"**{g}**" if g == "all" else g, str(part["recording"].nunique())]
        for label in labels:
            s = summarise(part[part["label"] == label])
            cells.append(" / ".join("-" if math.isnan(s[k]) else f"{s[k]:.1f}"
                                    for k in ("correct", "false_positive", "lost")))
            cells.append("-" if math.isnan(s["mu"]) else f"{s['mu']:.2f}")
            if ids:
                cells.append("-" if math.isnan(s["id_switches"]) else f"{s['id_switches']:.0f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def scored_runs(out: Path, specs: Sequence[Spec]) -> list[dict[str, Any]]:
    """Every unit of ``replay_all`` scored as ``replay score`` scores it (episodes with their
    causes, CLEAR MOT), one dict per (recording, spec) with its ``label``."""
    from replay.corpus import score_corpus

    runs: list[dict[str, Any]] = []
    for s in specs:
        corpus = score_corpus([out / "replay" / config_key(s.overrides)], [s.tracker],
                              group_by="group")
        runs += [{**r, "label": s.label} for r in corpus.runs]
    return runs


def cause_counts(runs: Sequence[dict[str, Any]], key: str) -> list[int]:
    """Episodes of ``runs`` per cause (replay.attribution's CAUSES order); ``key`` is ``fp`` or
    ``lost``, the prefix of the scored runs' ``<key>_<cause>`` columns."""
    from replay.attribution import CAUSES

    return [sum(int(r.get(f"{key}_{c}") or 0) for r in runs) for c in CAUSES]


def causes_markdown(runs: Sequence[dict[str, Any]], labels: Sequence[str]) -> str:
    """False-positive and lost episodes per tracker and cause (replay.attribution), with the
    most common cause per group."""
    from replay.attribution import CAUSES

    head = ["tracker", "kind", "episodes", *CAUSES, "most common cause per group"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label in labels:
        mine = [r for r in runs if r["label"] == label]
        for kind, key in (("false positive", "fp"), ("lost", "lost")):
            counts = cause_counts(mine, key)
            groups = []
            for g in sorted({str(r.get("group")) for r in mine}):
                per = cause_counts([r for r in mine if str(r.get("group")) == g], key)
                if sum(per):
                    best = max(range(len(CAUSES)), key=lambda i: (per[i], -i))
                    groups.append(f"{g} {CAUSES[best]} {per[best]}/{sum(per)}")
            lines.append(f"| {label} | {kind} | {sum(counts)} | "
                         + " | ".join(str(n) for n in counts) + f" | {'; '.join(groups) or '-'} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    import os

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=None, help="seeds per case (default: the "
                    "suite's, 3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration-s", type=float, default=None, help="cut every case short")
    ap.add_argument("--out", type=Path, default=Path("runs/hard_suite"))
    ap.add_argument("--trackers", default=None, help="comma-separated specs (see the docstring)")
    ap.add_argument("--groups", default=None, help="only these groups (comma-separated)")
    ap.add_argument("--by", choices=("group", "scenario"), default="group")
    ap.add_argument("--suite", choices=("hard", "paper"), default="hard")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--renderer", default="auto", help="the simulator's camera renderer "
                    "(auto, gl, egl, tiny): pin it to compare figures across machines")
    ap.add_argument("--causes", action="store_true", help="also print the failure causes "
                    "(replay.attribution) per tracker, from `replay score` of every unit")
    args = ap.parse_args(argv)

    from replay.atomic import atomic_write_text
    from replay.sim.scenario import case_name
    from replay.sim.suites import suite

    def group_of(sc: Any) -> str:  # as replay score groups it
        return str(sc.group or case_name(sc.name))
    from replay.trackers import names

    specs = parse_specs(args.trackers, names())
    scenarios = list(suite(args.suite, runs=args.runs, seed=args.seed))
    if args.groups:
        wanted = {g.strip() for g in args.groups.split(",")}
        known = {group_of(sc) for sc in scenarios}
        if not wanted <= known:
            raise SystemExit(f"unknown group(s) {sorted(wanted - known)} (known: "
                             f"{', '.join(sorted(known))})")
        scenarios = [sc for sc in scenarios if group_of(sc) in wanted]
    out = args.out
    recordings, sim_s, sim_wall = simulate_suite(out / "recordings", scenarios, args.duration_s,
                                                 args.workers, args.renderer)
    df, computed, replay_wall = replay_all(recordings, specs, out, args.workers)
    if not len(df):
        raise SystemExit("no unit finished")
    table = markdown(df, [s.label for s in specs], args.by)
    cmd = "python benchmarks/hard_suite.py " + " ".join(sys.argv[1:] if argv is None else argv)
    groups = len({group_of(sc) for sc in scenarios})
    text = (f"{args.suite.capitalize()} suite: {len(recordings)} recordings in {groups} groups, "
            "trackers "
            f"{', '.join(s.label for s in specs)}; `{cmd.strip()}`\n\n{table}")
    if args.causes:
        runs = scored_runs(out, specs)
        text += "\nEpisodes by cause:\n\n" + causes_markdown(runs, [s.label for s in specs])
    atomic_write_text(out / "hard_suite.md", text)
    print(text)
    if sim_wall:
        print(f"simulated {sim_s:.0f} s of recordings in {sim_wall:.0f} s of worker time "
              f"({sim_s / sim_wall:.2f}x real time per worker)")
    if computed:
        print(f"replayed {computed} units in {replay_wall:.0f} s wall with {args.workers} "
              f"worker(s) ({replay_wall * args.workers / computed:.1f} worker-s a unit)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
