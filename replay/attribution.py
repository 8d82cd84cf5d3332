"""Failure attribution: every false-positive and lost episode of a run with its cause (DESIGN 15).

Pure functions over one tracker's per-frame table (``<tracker>.parquet``, DESIGN 11); no I/O.

Episodes: maximal runs of ``false_positive`` frames and of ``lost`` frames; ``unscored`` frames
neither break nor extend them. Two episodes of the same kind whose gap (the frames between them,
stamp to stamp) is shorter than ``merge_gap_s`` are one episode: a lost / reacquired flicker is
one loss with its full duration. The per-frame states stay in the table.

The cause is read at each raw episode's first frame (its onset); a merged episode takes the most
common cause of its parts. The causes are tried in this order:

1. ``init``: the tracker started on the wrong object (its first estimate is a false positive),
   or never started (state ``init``).
2. ``occlusion``: the truth was not visible in the scan (fewer than ``min_returns`` returns within
   0.4 m of it, column ``truth_returns``).
3. ``gate``: the tracker's motion gate excluded the truth (``truth_in_gate`` = 0).
4. ``search``: rho at the truth (``truth_rho``, the best within 0.2 m of it) was better than at the
   chosen point, and for a loss also under the acceptance threshold (``theta`` when given), so a
   candidate there would have won: the truth was never a candidate.
5. ``camera``: the camera was blind (no image, no C_tau, or for a false positive an empty C_p at
   the chosen point) and a seeing camera could have reversed the decision: rho at the truth was
   worse by less than ``camera_margin`` (default 3, the most the camera terms add with
   lambda_6 = lambda_7 = 1).
6. ``scoring``: otherwise: the objective preferred the wrong thing. Trackers without rho (mil)
   end here too, since their own response chose the point.

The detail names the terms that tipped it: for a false positive the differences truth - chosen
of the weighted terms (n6 + n7 as ``camera``), largest first ("n0 +9.1, camera +0.4"); for a loss
the truth's own largest terms ("n0 37.0, n3 4.0"), which kept it over the threshold. For a
tracker that reports its person tracks (``hyp_*`` columns: fusion, legs) it also says when
another of its own tracks held the person at the onset ("the person held by track 4, born 0.8 s
before, 0.53 m from the target"): the identity split, not the objective, is then what to look at.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd

CAUSES = ("scoring", "search", "camera", "gate", "occlusion", "init")
KINDS = ("false_positive", "lost")
#: Scan returns near the truth below which it counts as not visible.
MIN_RETURNS = 3
CAMERA_MARGIN = 3.0
#: How many tipping terms the detail names.
TOP_TERMS = 3
#: A non-target track this near the truth, nearer than the target's, holds the person.
HELD_M = 0.35


@dataclass(frozen=True)
class Episode:
    """One false-positive or lost episode, its duration and its cause."""

    kind: str
    start_frame: int
    end_frame: int
    start_ns: int
    end_ns: int
    frames: int
    cause: str
    detail: str = ""
    #: Raw episodes merged into this one (1 = no flicker).
    merged: int = 1
    #: The class of the next scored frame ("correct" is a re-acquisition), "" at the end.
    then: str = ""

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "duration_s": self.duration_s}

    def text(self, tracker: str = "") -> str:
        """One line for an event log: kind, duration, cause and terms."""
        what = "false positive" if self.kind == "false_positive" else "lost"
        flick = f", {self.merged} flickers merged" if self.merged > 1 else ""
        detail = f" ({self.detail})" if self.detail else ""
        who = f"{tracker} " if tracker else ""
        frames = f"{self.frames} frame" + ("" if self.frames == 1 else "s")
        return (f"{who}{what} for {self.duration_s:.1f} s ({frames}{flick}): "
                f"cause {self.cause}{detail}")


def _col(df: pd.DataFrame, name: str, default: float = math.nan) -> np.ndarray:
    if name not in df.columns:
        return np.full(len(df), default, dtype=float)
    return df[name].to_numpy(dtype=float, na_value=default)


def _terms(df: pd.DataFrame, prefix: str, i: int) -> np.ndarray:
    return np.array([_col(df, f"{prefix}_n{k}")[i] for k in range(8)], dtype=float)


def raw_episodes(classes: Sequence[str], kind: str) -> list[tuple[int, int]]:
    """(first, last) row of each maximal run of ``kind``; ``unscored`` rows are skipped."""
    out: list[tuple[int, int]] = []
    start = last = -1
    for i, c in enumerate(classes):
        if c == "unscored":
            continue
        if c == kind:
            if start < 0:
                start = i
            last = i
        elif start >= 0:
            out.append((start, last))
            start = -1
    if start >= 0:
        out.append((start, last))
    return out


def merge_spans(spans: Sequence[tuple[int, int]], stamps_ns: Sequence[int],
                merge_gap_s: float) -> list[tuple[int, int, int]]:
    """Join spans whose gap (next start - previous end) is under ``merge_gap_s``: (a, b, count)."""
    out: list[tuple[int, int, int]] = []
    for a, b in spans:
        if out and (stamps_ns[a] - stamps_ns[out[-1][1]]) / 1e9 < merge_gap_s:
            out[-1] = (out[-1][0], b, out[-1][2] + 1)
        else:
            out.append((a, b, 1))
    return out


def tipping_terms(truth: np.ndarray, chosen: np.ndarray, top: int = TOP_TERMS) -> str:
    """The positive differences truth - chosen by term, largest first: "n0 +9.1, camera +0.4"."""
    diff = np.nan_to_num(truth - chosen)
    named = [(f"n{k}", float(diff[k])) for k in range(6)] + [("camera", float(diff[6] + diff[7]))]
    named = sorted((p for p in named if p[1] > 0.05), key=lambda p: -p[1])[:top]
    return ", ".join(f"{n} +{v:.1f}" for n, v in named)


def largest_terms(terms: np.ndarray, top: int = TOP_TERMS) -> str:
    """A point's own largest weighted terms: "n0 37.0, n3 4.0"."""
    t = np.nan_to_num(terms)
    named = [(f"n{k}", float(t[k])) for k in range(6)] + [("camera", float(t[6] + t[7]))]
    named = sorted((p for p in named if p[1] > 0.05), key=lambda p: -p[1])[:top]
    return ", ".join(f"{n} {v:.1f}" for n, v in named)


def _blind(df: pd.DataFrame, i: int, kind: str) -> str:
    """Why the camera could not see at row i, or '' when it could."""
    if "camera_used" in df.columns and not bool(df["camera_used"].iloc[i]):
        return "no camera image or sample"
    if "has_c_tau" in df.columns and not bool(df["has_c_tau"].iloc[i]):
        return "no C_tau"
    if kind == "false_positive" and "has_c_p" in df.columns and not bool(df["has_c_p"].iloc[i]):
        return "empty C_p at the chosen point"
    return ""


def _hyps(df: pd.DataFrame, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row i's person tracks: ids, (N, 2) positions, target flags (empty when not reported)."""
    if not {"hyp_id", "hyp_x_m", "hyp_y_m", "hyp_target"} <= set(df.columns):
        return np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0, bool)
    ids, xs, ys, tg = (df[c].iloc[i] for c in ("hyp_id", "hyp_x_m", "hyp_y_m", "hyp_target"))
    if ids is None or len(ids) == 0:
        return np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0, bool)
    return (np.asarray(ids, np.int64), np.column_stack([np.asarray(xs, float),
                                                        np.asarray(ys, float)]),
            np.asarray(tg, bool))


def held_by(df: pd.DataFrame, i: int, radius_m: float = HELD_M) -> str:
    """Who held the person at row i when not the target: "the person held by track K, born
    S s before, D m from the target", or '' (no tracks reported, no truth, or the target
    nearest)."""
    truth = np.array([_col(df, "truth_x_m")[i], _col(df, "truth_y_m")[i]])
    ids, xy, target = _hyps(df, i)
    if not np.isfinite(truth).all() or len(ids) == 0:
        return ""
    d = np.hypot(*(xy - truth).T)
    others = np.flatnonzero(~target & (d <= radius_m))
    if len(others) == 0:
        return ""
    k = int(others[np.argmin(d[others])])
    if target.any() and d[target].min() <= d[k]:
        return ""
    kid = int(ids[k])
    born = next(j for j in range(i + 1) if kid in _hyps(df, j)[0])
    text = f"the person held by track {kid}"
    age_s = (int(df["stamp_ns"].iloc[i]) - int(df["stamp_ns"].iloc[born])) / 1e9
    text += f", born {age_s:.1f} s before"
    b_ids, b_xy, b_target = _hyps(df, born)
    if b_target.any():
        at = b_xy[list(b_ids).index(kid)]
        text += f", {float(np.hypot(*(at - b_xy[b_target][0]))):.2f} m from the target"
    return text


def cause_at(df: pd.DataFrame, i: int, kind: str, *, first_estimate: int | None,
             theta: float | None = None, camera_margin: float = CAMERA_MARGIN,
             min_returns: int = MIN_RETURNS) -> tuple[str, str]:
    """The cause and detail of an episode of ``kind`` whose onset is row ``i``, with who held
    the person when another of the tracker's tracks did (not for ``init`` or ``occlusion``)."""
    cause, detail = _cause_at(df, i, kind, first_estimate=first_estimate, theta=theta,
                              camera_margin=camera_margin, min_returns=min_returns)
    held = "" if cause in ("init", "occlusion") else held_by(df, i)
    return cause, "; ".join(p for p in (detail, held) if p)


def _cause_at(df: pd.DataFrame, i: int, kind: str, *, first_estimate: int | None,
              theta: float | None, camera_margin: float,
              min_returns: int) -> tuple[str, str]:
    state = str(df["state"].iloc[i]) if "state" in df.columns else ""
    if state == "init" or (kind == "false_positive" and first_estimate == i):
        return "init", ("never initialised" if state == "init"
                        else "the first estimate was on another object")
    returns = _col(df, "truth_returns", -1.0)[i]
    if 0 <= returns < min_returns:
        return "occlusion", f"{int(returns)} scan returns near the truth"
    if _col(df, "truth_in_gate")[i] == 0.0:
        return "gate", "the truth was outside the motion gate"
    t_rho = _col(df, "truth_rho")[i]
    c_rho = _col(df, "chosen_rho")[i]
    if not math.isfinite(c_rho):
        c_rho = _col(df, "min_rho")[i]
    if not (math.isfinite(t_rho) and math.isfinite(c_rho)):
        return "scoring", "no rho: the tracker's own response chose"
    truth, chosen = _terms(df, "truth", i), _terms(df, "chosen", i)
    if kind == "false_positive":
        bar, tips = c_rho, tipping_terms(truth, chosen)
    else:
        bar = c_rho if theta is None else min(c_rho, theta)
        tips = largest_terms(truth)
    rhos = f"rho truth {t_rho:.1f} vs chosen {c_rho:.1f}"
    if t_rho < bar:
        return "search", f"{rhos}: the truth was never a candidate"
    blind = _blind(df, i, kind)
    if blind and t_rho - bar < camera_margin:
        return "camera", f"{blind}; {rhos}" + (f"; {tips}" if tips else "")
    return "scoring", tips or rhos


def episodes(df: pd.DataFrame, *, merge_gap_s: float = 0.5, theta: float | None = None,
             camera_margin: float = CAMERA_MARGIN, min_returns: int = MIN_RETURNS,
             classes: Sequence[str] | None = None) -> list[Episode]:
    """Every (merged) false-positive and lost episode of one tracker's table, in time order.

    Args:
        df: the per-frame table (columns of DESIGN 11 plus the rho-at-truth ones).
        merge_gap_s: episodes of one kind closer than this are one.
        theta: the acceptance threshold, when the tracker has one (losses compare with it).
        camera_margin: see the module docstring (``camera``).
        min_returns: see the module docstring (``occlusion``).
        classes: per-frame classes to use instead of ``frame_class`` (e.g. with annotations).
    """
    if len(df) == 0:
        return []
    cls = list(classes) if classes is not None else [str(c) for c in df["frame_class"]]
    stamps = df["stamp_ns"].to_numpy(dtype=np.int64)
    frames = df["frame"].to_numpy(dtype=np.int64)
    has_est = np.isfinite(_col(df, "target_x_m"))
    first = int(np.argmax(has_est)) if has_est.any() else None
    out: list[Episode] = []
    for kind in KINDS:
        raw = raw_episodes(cls, kind)
        causes = [cause_at(df, a, kind, first_estimate=first, theta=theta,
                           camera_margin=camera_margin, min_returns=min_returns) for a, _ in raw]
        j = 0
        for a, b, n in merge_spans(raw, stamps, merge_gap_s):
            cause, detail = _majority(causes[j:j + n])
            j += n
            count = sum(1 for c in cls[a:b + 1] if c == kind)
            # The episode lasts until the next frame: a one-frame episode lasts one period.
            end = int(stamps[b + 1]) if b + 1 < len(stamps) else int(stamps[b])
            then = next((c for c in cls[b + 1:] if c != "unscored"), "")
            out.append(Episode(kind, int(frames[a]), int(frames[b]), int(stamps[a]), end,
                               count, cause, detail, n, then))
    return sorted(out, key=lambda e: (e.start_ns, e.kind))


def _majority(causes: Sequence[tuple[str, str]]) -> tuple[str, str]:
    """The most common cause of merged episodes (ties: the earliest), with its first detail."""
    counts = Counter(c for c, _ in causes)
    best = max(counts.values())
    return next((c, d) for c, d in causes if counts[c] == best)


def cause_counts(eps: Iterable[Episode]) -> dict[str, dict[str, int]]:
    """Episodes per kind and cause: ``{kind: {cause: n}}`` with every cause present."""
    out = {k: dict.fromkeys(CAUSES, 0) for k in KINDS}
    for e in eps:
        out[e.kind][e.cause] += 1
    return out


def total_counts(counts: Iterable[Mapping[str, Mapping[str, int]]]) -> dict[str, dict[str, int]]:
    """The sum of several :func:`cause_counts`."""
    tot: dict[str, Counter[str]] = {k: Counter() for k in KINDS}
    for c in counts:
        for k in KINDS:
            tot[k].update(c.get(k, {}))
    return {k: {cause: int(tot[k][cause]) for cause in CAUSES} for k in KINDS}

