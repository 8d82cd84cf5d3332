"""Table 1 style corpus reports: Markdown and CSV tables, bootstrap intervals on mu, and plots.

``build_report`` turns a :class:`replay.corpus.CorpusScore` into tables; ``write_report`` writes
``table1.md``, ``table1.csv``, ``runs.csv``, ``score.json`` and three PNGs (``mu.png``,
``error_vs_distance.png``, ``fp_topview.png``) into a folder, each atomically.

Table rows follow the paper's Table 1 (average human walking speed, average distance traveled by
robot, total false positives number, number of experiments, total accuracy score), then the
average person distance l and path length L, mu's 95% bootstrap interval (runs resampled with
replacement within the group, fixed seed, percentile interval) and the continuous metrics of
DESIGN 7.2 over the group's scored runs: shares, precisions, episodes per minute, lock lengths
and distances are means of the per-run values; the median error and time to re-acquire are
medians of the per-run medians; re-acquisitions are a total. Columns are ``<tracker> <group>``.

``PAPER_TABLE1`` holds the paper's own Table 1 (an optional reference column block); its
``mu_eq5`` row is Eq. 5 on the printed inputs, which differs from the printed mu for alg1 in the
real world (0.98, printed 0.89).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from replay.atomic import atomic_path, atomic_write_text
from replay.corpus import CorpusScore
from replay.report_field import FIELD_ROWS, MOT_ROWS, put_field_rows
from replay.scoring import mu as eq5

#: The paper's Table 1: column -> (tracker, environment, speed m/s, l per run m, L m, N_f, N, mu).
PAPER_TABLE1: dict[str, dict[str, Any]] = {
    "paper MIL sim 0.5": {"tracker": "mil", "env": "simulation", "speed_mps": 0.5, "robot_m": 28.2,
                          "L_m": 38.0, "N_f": 41, "N": 100, "mu_printed": 0.67},
    "paper MIL sim 0.9": {"tracker": "mil", "env": "simulation", "speed_mps": 0.9, "robot_m": 24.1,
                          "L_m": 38.0, "N_f": 49, "N": 100, "mu_printed": 0.57},
    "paper Alg1 sim 0.5": {"tracker": "alg1", "env": "simulation", "speed_mps": 0.5,
                           "robot_m": 38.0, "L_m": 38.0, "N_f": 0, "N": 100, "mu_printed": 1.0},
    "paper Alg1 sim 0.9": {"tracker": "alg1", "env": "simulation", "speed_mps": 0.9,
                           "robot_m": 38.0, "L_m": 38.0, "N_f": 0, "N": 100, "mu_printed": 1.0},
    "paper MIL real": {"tracker": "mil", "env": "real world", "speed_mps": 0.5, "robot_m": 19.1,
                       "L_m": 30.0, "N_f": 14, "N": 30, "mu_printed": 0.59},
    "paper Alg1 real": {"tracker": "alg1", "env": "real world", "speed_mps": 0.5, "robot_m": 28.9,
                        "L_m": 30.0, "N_f": 0, "N": 30, "mu_printed": 0.89},
}


def paper_mu_eq5(entry: Mapping[str, Any]) -> float:
    """Eq. 5 on a Table 1 column (the paper's robot distance per run stands for l)."""
    n = int(entry["N"])
    rows = [{"l_m": entry["robot_m"], "L_m": entry["L_m"], "fp": int(i < entry["N_f"])}
            for i in range(n)]
    return float(eq5(rows)["mu"])


def bootstrap_mu(rows: Sequence[Mapping[str, Any]], *, n_boot: int = 2000, seed: int = 0,
                 level: float = 0.95) -> tuple[float | None, float | None]:
    """Percentile interval of mu, resampling the scored runs with replacement."""
    lk, Lk = ("l_s", "L_s") if any(r.get("mu_basis") == "time" for r in rows) else ("l_m", "L_m")
    used = [r for r in rows if r.get("scored") and r.get(Lk) is not None]
    if not used:
        return None, None
    l_m = np.array([float(r[lk]) for r in used])
    L_m = np.array([float(r[Lk]) for r in used])
    fp = np.array([float(r["fp"]) for r in used])
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(used), size=(n_boot, len(used)))
    sum_L = L_m[idx].sum(axis=1)
    ratio = np.divide(l_m[idx].sum(axis=1), sum_L, out=np.full(n_boot, np.nan), where=sum_L > 0)
    samples = 0.5 * (1.0 + ratio - fp[idx].mean(axis=1))
    samples = samples[np.isfinite(samples)]
    if not samples.size:
        return None, None
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(samples, [a, 1.0 - a])
    return float(lo), float(hi)


# --------------------------------------------------------------------------- the table

#: (row label, how to compute it from a group's rows and aggregate, number format).
_MEAN, _MEDIAN, _SUM = "mean", "median", "sum"
CONTINUOUS_ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("Share of frames correct", "share_correct", _MEAN, "{:.3f}"),
    ("Share of frames false positive", "share_false_positive", _MEAN, "{:.3f}"),
    ("Share of frames lost", "share_lost", _MEAN, "{:.3f}"),
    ("FP episodes per minute", "fp_episodes_per_min", _MEAN, "{:.2f}"),
    ("Precision at 0.3 m", "precision_0_3m", _MEAN, "{:.3f}"),
    ("Precision at 0.5 m", "precision_0_5m", _MEAN, "{:.3f}"),
    ("Precision at 0.75 m", "precision_0_75m", _MEAN, "{:.3f}"),
    ("Median error on correct frames, m", "median_error_correct_m", _MEDIAN, "{:.3f}"),
    ("Longest continuous lock, s", "longest_lock_s", _MEAN, "{:.1f}"),
    ("Longest continuous lock, m", "longest_lock_m", _MEAN, "{:.1f}"),
    ("Re-acquisitions (total)", "reacquisitions", _SUM, "{:.0f}"),
    ("Median time to re-acquire, s", "median_time_to_reacquire_s", _MEDIAN, "{:.2f}"),
    ("Robot distance up to the first FP, m", "robot_m_to_first_fp", _MEAN, "{:.1f}"),
)


def _stat(values: Sequence[Any], how: str) -> float | None:
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    arr = arr[np.isfinite(arr)]
    if not arr.size:
        return None
    if how == _MEDIAN:
        return float(np.median(arr))
    return float(arr.sum() if how == _SUM else arr.mean())


def _fmt(v: Any, fmt: str = "{:.2f}") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt.format(v) if isinstance(v, int | float) else str(v)


@dataclass(frozen=True)
class Report:
    """A built report: the wide table (row label -> column -> cell text) and its inputs."""

    columns: list[str]
    rows: list[tuple[str, dict[str, str]]]
    corpus: CorpusScore
    intervals: dict[tuple[str, str], tuple[float | None, float | None]]
    paper_reference: bool

    def markdown(self) -> str:
        head = "| | " + " | ".join(self.columns) + " |"
        sep = "|---|" + "---|" * len(self.columns)
        body = [f"| {label} | " + " | ".join(cells.get(c, "") for c in self.columns) + " |"
                for label, cells in self.rows]
        c = self.corpus
        lines = ["# Accuracy on the corpus (paper Table 1 layout)", "",
                 f"Grouped by: {c.group_by or 'nothing (all runs)'}. "
                 f"Runs: {len({r.get('recording_path') or r['recording'] for r in c.runs})} "
                 "recordings, "
                 f"{len(c.runs)} tracker runs. mu = 0.5 * (1 + sum(l)/sum(L) - N_f/N) (Eq. 5).",
                 "", head, sep, *body, ""]
        unscored = [r for r in c.runs if not r["scored"]]
        if unscored:
            lines += ["## Unscored runs (left out of mu)", ""]
            lines += [f"- {r['recording']} / {r['tracker']}: {r['note']}" for r in unscored]
            lines.append("")
        if c.disagreements:
            lines += ["## Where truth and annotations disagree", "",
                      "| recording | tracker | from s | to s | annotation | id | truth | frames |",
                      "|---|---|---|---|---|---|---|---|"]
            for d in c.disagreements:
                lines.append(
                    f"| {d['recording']} | {d['tracker']} | {_fmt(d['t_s'])} | "
                    f"{_fmt(d['t_end_s'])} | {d['annotation'] or '(none)'} | "
                    f"{d['annotation_id'] or '-'} | {d['truth']} | {d['frames']} |")
            lines.append("")
        lines += self._causes_lines()
        if self.paper_reference:
            lines += ["The `paper ...` columns are the paper's Table 1; `mu by Eq. 5` recomputes "
                      "mu from its printed inputs (alg1 real world: 0.98, printed 0.89).", ""]
        return "\n".join(lines)

    def _causes_lines(self) -> list[str]:
        """Episodes per cause and group (replay.attribution), false positives then losses."""
        from replay.attribution import CAUSES

        groups = [(t, g, agg) for t, gs in self.corpus.groups.items() for g, agg in gs.items()]
        if not groups:
            return []
        lines = ["## Failure causes (episodes per cause)", "",
                 "| tracker | group | kind | " + " | ".join(CAUSES) + " |",
                 "|---|---|---|" + "---|" * len(CAUSES)]
        for t, g, agg in groups:
            for kind, key in (("false positive", "fp"), ("lost", "lost")):
                cells = " | ".join(str(agg.get(f"{key}_{c}", 0)) for c in CAUSES)
                lines.append(f"| {t} | {g} | {kind} | {cells} |")
        return [*lines, ""]

    def csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["row", *self.columns])
        for label, cells in self.rows:
            w.writerow([label, *(cells.get(c, "") for c in self.columns)])
        return buf.getvalue()


def build_report(corpus: CorpusScore, *, paper_reference: bool = False, n_boot: int = 2000,
                 seed: int = 0) -> Report:
    """The Table 1 style table of a scored corpus (see the module docstring)."""
    by_group: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in corpus.runs:
        g = str(r.get(corpus.group_by, "unknown")) if corpus.group_by else "all"
        by_group.setdefault((r["tracker"], g), []).append(r)
    keys = [(t, g) for t, groups in corpus.groups.items() for g in groups]
    columns = [f"{t} {g}" if corpus.group_by else t for t, g in keys]
    intervals = {k: bootstrap_mu(by_group[k], n_boot=n_boot, seed=seed) for k in keys}
    table: dict[str, dict[str, str]] = {}

    def put(label: str, col: str, text: str) -> None:
        table.setdefault(label, {})[col] = text

    for (t, g), col in zip(keys, columns, strict=True):
        agg = corpus.groups[t][g]
        rows = [r for r in by_group[(t, g)] if r["scored"]]
        lo, hi = intervals[(t, g)]
        put("Average human walking speed, m/s", col, _fmt(agg["mean_speed_mps"]))
        put("Average distance traveled by robot, m", col, _fmt(agg["mean_robot_m"], "{:.1f}"))
        put("Total false positives number", col, _fmt(agg["N_f"], "{:d}"))
        put("Number of experiments", col, _fmt(agg["N"], "{:d}"))
        put("Total accuracy score", col, _fmt(agg["mu"]))
        put("mu 95% bootstrap interval", col,
            "-" if lo is None else f"[{_fmt(lo)}, {_fmt(hi)}]")
        put("Average distance traveled by person l, m", col, _fmt(agg["mean_l_m"], "{:.1f}"))
        put("Average path length L, m", col, _fmt(agg["mean_L_m"], "{:.1f}"))
        put("Unscored runs", col, _fmt(agg["unscored"], "{:d}"))
        for label, key, how, fmt in CONTINUOUS_ROWS:
            put(label, col, _fmt(_stat([r.get(key) for r in rows], how), fmt))
        put_field_rows(put, col, agg, rows)
    if paper_reference:
        for col, e in PAPER_TABLE1.items():
            columns.append(col)
            put("Average human walking speed, m/s", col, _fmt(e["speed_mps"], "{:.1f}"))
            put("Average distance traveled by robot, m", col, _fmt(e["robot_m"], "{:.1f}"))
            put("Total false positives number", col, str(e["N_f"]))
            put("Number of experiments", col, str(e["N"]))
            put("Total accuracy score", col, _fmt(e["mu_printed"]))
            put("mu by Eq. 5", col, _fmt(paper_mu_eq5(e)))
            put("Average path length L, m", col, _fmt(e["L_m"], "{:.1f}"))
    order = ["Average human walking speed, m/s", "Average distance traveled by robot, m",
             "Total false positives number", "Number of experiments", "Total accuracy score",
             "mu by Eq. 5", "mu 95% bootstrap interval", "Average distance traveled by person l, m",
             "Average path length L, m", *FIELD_ROWS, "Unscored runs",
             *(r[0] for r in CONTINUOUS_ROWS), *MOT_ROWS]
    rows_out = [(label, table[label]) for label in order if label in table]
    return Report(columns, rows_out, corpus, intervals, paper_reference)


# --------------------------------------------------------------------------- plots


def _save(fig: Any, path: Path) -> None:
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")


def _plot_mu(report: Report, path: Path) -> None:
    import matplotlib.pyplot as plt

    c = report.corpus
    groups = sorted({g for gs in c.groups.values() for g in gs},
                    key=lambda g: (not _is_num(g), float(g) if _is_num(g) else 0.0, g))
    trackers = list(c.groups)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(groups) * max(1, len(trackers))), 3.6))
    width = 0.8 / max(1, len(trackers))
    for k, t in enumerate(trackers):
        xs, ys, err_lo, err_hi = [], [], [], []
        for j, g in enumerate(groups):
            agg = c.groups[t].get(g)
            if agg is None or agg["mu"] is None:
                continue
            lo, hi = report.intervals.get((t, g), (None, None))
            xs.append(j + (k - (len(trackers) - 1) / 2) * width)
            ys.append(agg["mu"])
            err_lo.append(agg["mu"] - (lo if lo is not None else agg["mu"]))
            err_hi.append((hi if hi is not None else agg["mu"]) - agg["mu"])
        ax.bar(xs, ys, width=width, label=t, yerr=[err_lo, err_hi], capsize=4)
    if report.paper_reference and c.group_by == "speed":
        labelled = False
        for t in trackers:
            for j, g in enumerate(groups):
                ref = [e for e in PAPER_TABLE1.values() if e["tracker"] == t
                       and e["env"] == "simulation" and _is_num(g)
                       and abs(e["speed_mps"] - float(g)) < 1e-9]
                if ref:
                    k = trackers.index(t)
                    ax.plot(j + (k - (len(trackers) - 1) / 2) * width, ref[0]["mu_printed"],
                            ls="none", marker="D", color="k", markersize=7,
                            label=None if labelled else "paper Table 1")
                    labelled = True
    ax.set_xticks(range(len(groups)), groups)
    ax.set_xlabel(c.group_by or "")
    ax.set_ylabel("mu (Eq. 5), 95% bootstrap interval")
    ax.set_ylim(0, 1.05)
    ax.legend()
    ax.set_title("Accuracy score per tracker and group")
    _save(fig, path)
    plt.close(fig)


def _is_num(g: str) -> bool:
    try:
        float(g)
    except ValueError:
        return False
    return True


def _plot_error_vs_distance(frames: Mapping[str, pd.DataFrame], path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for t, f in sorted(frames.items()):
        dist = np.hypot(f["truth_x_m"] - f["robot_x_m"], f["truth_y_m"] - f["robot_y_m"])
        err = f["error_m"].to_numpy(dtype=float)
        ok = np.isfinite(dist) & np.isfinite(err)
        if not ok.any():
            continue
        d, e = dist[ok].to_numpy(), np.maximum(err[ok], 0.01)
        ax.scatter(d, e, s=2, alpha=0.15)
        # 12 bins over the distances seen (a following robot keeps the person near one range).
        edges = np.linspace(d.min(), d.max() + 1e-9, 13) if d.max() > d.min() else np.array(
            [d.min() - 0.05, d.max() + 0.05])
        which = np.clip(np.digitize(d, edges) - 1, 0, len(edges) - 2)
        centers, med = [], []
        for b in np.unique(which):
            sel = which == b
            if sel.sum() >= 3:
                centers.append(float(edges[b] + edges[b + 1]) / 2)
                med.append(float(np.median(e[sel])))
        ax.plot(centers, med, "-o", markersize=3, label=f"{t} (median per bin)")
    ax.axhline(0.75, color="grey", ls="--", lw=1, label="fp_radius_m 0.75")
    ax.set_xlabel("person's distance from the robot, m")
    ax.set_ylabel("error to truth, m (log)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    _save(fig, path)
    plt.close(fig)


def _plot_fp_topview(frames: Mapping[str, pd.DataFrame], path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    first = next(iter(dict(sorted(frames.items())).values()), None)
    if first is not None:
        for _, f in first.groupby("recording", sort=True):
            ax.plot(f["truth_x_m"], f["truth_y_m"], color="0.8", lw=0.8)
    for t, f in sorted(frames.items()):
        fp = f[f["frame_class"] == "false_positive"]
        ax.scatter(fp["odom_x_m"], fp["odom_y_m"], s=6, label=f"{t} false positives ({len(fp)})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("odom x, m")
    ax.set_ylabel("odom y, m")
    ax.set_title("False-positive estimates (grey: target truth paths)")
    ax.legend(fontsize=8)
    _save(fig, path)
    plt.close(fig)


def _runs_csv(runs: Sequence[Mapping[str, Any]]) -> str:
    if not runs:
        return ""
    df = pd.DataFrame(list(runs))
    return df.to_csv(index=False, lineterminator="\n")


def write_report(report: Report, out_dir: Path) -> list[Path]:
    """Write the tables, the score JSON and the plots into ``out_dir``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in (("table1.md", report.markdown()), ("table1.csv", report.csv()),
                       ("runs.csv", _runs_csv(report.corpus.runs)),
                       ("score.json", report.corpus.to_json())):
        atomic_write_text(out_dir / name, text)
        written.append(out_dir / name)
    _plot_mu(report, out_dir / "mu.png")
    written.append(out_dir / "mu.png")
    if report.corpus.frames:
        _plot_error_vs_distance(report.corpus.frames, out_dir / "error_vs_distance.png")
        _plot_fp_topview(report.corpus.frames, out_dir / "fp_topview.png")
        written += [out_dir / "error_vs_distance.png", out_dir / "fp_topview.png"]
    return written

