"""Scoring: per-frame classes, the paper's run-end rule and accuracy score mu, continuous metrics.

Pure functions over a run's per-frame table (``runs/<recording>/<tracker>.parquet``, DESIGN 11)
plus, optionally, annotation events (DESIGN 8). No file I/O here.

Choices the paper and DESIGN leave open, fixed here:

* **Per frame** (DESIGN 7): an estimate within ``fp_radius_m`` of the target truth and not strictly
  nearer to another person is ``correct``; any other estimate is a ``false_positive`` (an object or
  an identity switch); no estimate is ``lost``; no truth is ``unscored``.
* **Lost streak**: a maximal run of consecutive ``lost`` frames (unscored frames are skipped, they
  neither break nor extend it). Its length is the stamp of its last lost frame minus the stamp of
  its first; it is *longer than* ``lost_timeout_s`` when that difference exceeds the timeout.
  This is causal: at that frame a robot that stops when it loses the person has stopped. The run
  then ends at the *start* of the streak.
* **Run end**: the first false-positive frame, or the start of a long lost streak, whichever is
  first; otherwise the last frame. ``l_m`` is the target's truth path length from the first frame
  to the end frame, ``L_m`` over the whole table; path lengths join consecutive finite positions
  (a gap in truth is bridged by a straight segment).
* **Without truth** the distances are the robot's odometry path (``robot_x_m``, ``robot_y_m``) and
  the classes come from annotations: on a truth-free frame an ``ok`` span wins over a
  ``false_positive`` span, which wins over a ``lost`` span; an unmarked frame is ``correct`` when
  the tracker has an estimate and ``lost`` otherwise (the annotator reviewed the run and saw no
  problem). A point event (no ``t_end_ns``) marks the frame nearest to ``t_ns``. Event times are
  compared with the frame stamps (``stamp_ns``, the ``ros_time`` timeline).
* A tracker's run counts as annotated when it has at least one ``false_positive``, ``lost`` or
  ``ok`` event for that tracker (or for tracker ``"*"``). ``note`` and ``candidate`` events never
  score. A run with neither truth nor such events is **unscored** (``scored: false``), never
  perfect, and :func:`mu` leaves it out with a note.
* **Both truth and annotations**: truth decides truth frames; every place where they disagree is
  listed in :attr:`RunScore.disagreements` (an annotated span whose frames truth classes
  otherwise, and a truth false-positive episode that no annotation touches).

mu (paper Eq. 5) over N runs of one tracker and group: ``0.5 * (1 + sum(l)/sum(L) - N_f/N)``.

* **mu without odometry** (``mu_basis``): when the table has no robot pose at all, distances
  walked cannot be measured (truth in the robot frame moves with the robot), so l and L are
  times instead: ``l_s`` is the scored (annotated) time from the first frame to the end of the
  run, ``L_s`` the scored time of the whole table, both summed over consecutive scored frames.
  ``l_m``/``L_m`` are then None and ``mu_basis`` is ``"time"``; with odometry it is
  ``"distance"`` and nothing else changes. A group takes the time basis when any of its runs
  has it. CLEAR MOT (replay.clear_mot) is scored beside mu, in ``RunScore.clear_mot``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from replay.config import ScoringConfig
from replay.jsonable import jsonable
from replay.sinks import FrameClass

if TYPE_CHECKING:
    from replay.annotations import AnnotationEvent

CORRECT = FrameClass.CORRECT
FALSE_POSITIVE = FrameClass.FALSE_POSITIVE
LOST = FrameClass.LOST
UNSCORED = FrameClass.UNSCORED

#: Radii (m) of the continuous precision metrics (DESIGN 7.2).
PRECISION_RADII_M = (0.3, 0.5, 0.75)
#: Annotation kinds that score a frame.
SCORING_KINDS = ("false_positive", "lost", "ok")

FloatArray = npt.NDArray[np.float64]


# --------------------------------------------------------------------------- per frame


def _finite_xy(xy: tuple[float, float] | None) -> tuple[float, float] | None:
    if xy is None or not (math.isfinite(xy[0]) and math.isfinite(xy[1])):
        return None
    return (float(xy[0]), float(xy[1]))


def classify_frame(
    est_odom_xy: tuple[float, float] | None,
    truth_xy: tuple[float, float] | None,
    others_xy: np.ndarray,
    fp_radius_m: float,
) -> tuple[str, float]:
    """One frame's class and error (DESIGN 7); error_m is NaN when undefined."""
    est = _finite_xy(est_odom_xy)
    truth = _finite_xy(truth_xy)
    if truth is None:
        return UNSCORED, math.nan
    if est is None:
        return LOST, math.nan
    error_m = math.hypot(est[0] - truth[0], est[1] - truth[1])
    if error_m > fp_radius_m:
        return FALSE_POSITIVE, error_m
    others = np.asarray(others_xy, dtype=float).reshape(-1, 2)
    if len(others):
        d_others = np.hypot(others[:, 0] - est[0], others[:, 1] - est[1])
        d_others = d_others[np.isfinite(d_others)]
        if len(d_others) and float(d_others.min()) < error_m:
            return FALSE_POSITIVE, error_m
    return CORRECT, error_m


def _col(df: pd.DataFrame, name: str) -> FloatArray:
    if name not in df.columns:
        return np.full(len(df), np.nan)
    return df[name].to_numpy(dtype=float, na_value=np.nan)


def _others_min_dist(df: pd.DataFrame, est_x: FloatArray, est_y: FloatArray) -> FloatArray:
    """Distance from each estimate to the nearest other person (inf when there is none)."""
    out = np.full(len(df), np.inf)
    if "others_x_m" not in df.columns or "others_y_m" not in df.columns:
        return out
    for i, (ox, oy) in enumerate(zip(df["others_x_m"], df["others_y_m"], strict=True)):
        if ox is None or oy is None or not math.isfinite(est_x[i]):
            continue
        ox_a = np.asarray(ox, dtype=float)
        oy_a = np.asarray(oy, dtype=float)
        if ox_a.size == 0 or ox_a.shape != oy_a.shape:
            continue
        d = np.hypot(ox_a - est_x[i], oy_a - est_y[i])
        d = d[np.isfinite(d)]
        if d.size:
            out[i] = float(d.min())
    return out


def classify_table(df: pd.DataFrame, cfg: ScoringConfig) -> pd.DataFrame:
    """A copy of ``df`` with ``frame_class`` and ``error_m`` recomputed from its odom columns.

    A row whose estimate exists only in the laser frame (no pose: ``target_x_m`` finite but
    ``odom_x_m`` NaN) keeps the class and error it already has, since the runner compared it with
    truth moved into the laser frame.
    """
    out = df.copy()
    ex, ey = _col(df, "odom_x_m"), _col(df, "odom_y_m")
    tx, ty = _col(df, "truth_x_m"), _col(df, "truth_y_m")
    has_est = np.isfinite(ex) & np.isfinite(ey)
    has_truth = np.isfinite(tx) & np.isfinite(ty)
    err = np.where(has_est & has_truth, np.hypot(ex - tx, ey - ty), np.nan)
    nearer_other = _others_min_dist(df, ex, ey) < np.where(np.isfinite(err), err, -np.inf)
    cls = np.full(len(df), UNSCORED, dtype=object)
    cls[has_truth & ~has_est] = LOST
    correct = has_truth & has_est & (err <= cfg.fp_radius_m) & ~nearer_other
    cls[has_truth & has_est] = FALSE_POSITIVE
    cls[correct] = CORRECT
    laser_only = np.isfinite(_col(df, "target_x_m")) & ~has_est
    if "frame_class" in df.columns and laser_only.any():
        cls[laser_only] = df["frame_class"].to_numpy(dtype=object)[laser_only]
        if "error_m" in df.columns:
            err[laser_only] = _col(df, "error_m")[laser_only]
    out["frame_class"] = pd.Series(cls, index=df.index, dtype=object).astype(str)
    out["error_m"] = err
    return out


# --------------------------------------------------------------------------- geometry helpers


def path_length_m(x: FloatArray, y: FloatArray) -> float:
    """Length of the polyline through the finite points, in order."""
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return 0.0
    return float(np.hypot(np.diff(x[ok]), np.diff(y[ok])).sum())


def _cum_path_m(x: FloatArray, y: FloatArray) -> FloatArray:
    """Cumulative path length at each row (NaN rows carry the previous value)."""
    ok = np.isfinite(x) & np.isfinite(y)
    seg = np.zeros(len(x))
    idx = np.flatnonzero(ok)
    if len(idx) >= 2:
        seg[idx[1:]] = np.hypot(np.diff(x[idx]), np.diff(y[idx]))
    return np.cumsum(seg)


def runs_of(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Maximal runs of True as (first, last) indices, inclusive."""
    if not mask.any():
        return []
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    d = np.diff(padded)
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


# --------------------------------------------------------------------------- annotations -> frames


def _event_tracker_matches(ev: AnnotationEvent, tracker: str) -> bool:
    return ev.tracker in ("*", "") or not tracker or ev.tracker == tracker


def _event_mask(ev: AnnotationEvent, stamps: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
    mask = np.zeros(len(stamps), dtype=bool)
    if not len(stamps):
        return mask
    if ev.t_end_ns is None:
        mask[int(np.argmin(np.abs(stamps - int(ev.t_ns))))] = True
    else:
        mask |= (stamps >= int(ev.t_ns)) & (stamps <= int(ev.t_end_ns))
    return mask


def _apply_annotations(
    cls: npt.NDArray[np.object_],
    has_est: npt.NDArray[np.bool_],
    stamps: npt.NDArray[np.int64],
    events: Sequence[AnnotationEvent],
) -> tuple[npt.NDArray[np.object_], list[dict[str, Any]]]:
    """Effective classes on truth-free frames, and where annotations disagree with truth."""
    out = cls.copy()
    truth_free = cls == UNSCORED
    marks = {k: np.zeros(len(cls), dtype=bool) for k in SCORING_KINDS}
    disagreements: list[dict[str, Any]] = []
    expect = {"false_positive": FALSE_POSITIVE, "lost": LOST, "ok": CORRECT}
    for ev in events:
        m = _event_mask(ev, stamps)
        kind = str(ev.kind)
        marks[kind] |= m
        truth_here = cls[m & ~truth_free]
        wrong = truth_here[truth_here != expect[kind]]
        if len(wrong):
            values, counts = np.unique(wrong.astype(str), return_counts=True)
            disagreements.append({
                "t_ns": int(ev.t_ns), "t_end_ns": None if ev.t_end_ns is None else int(ev.t_end_ns),
                "annotation_id": ev.id, "annotation": kind,
                "truth": str(values[int(np.argmax(counts))]),
                "frames": len(wrong), "frames_in_span": int(m.sum()),
            })
    # Truth false-positive episodes that no annotation touches.
    any_mark = marks["false_positive"] | marks["lost"] | marks["ok"]
    for a, b in runs_of(cls == FALSE_POSITIVE):
        if not any_mark[a:b + 1].any():
            disagreements.append({
                "t_ns": int(stamps[a]), "t_end_ns": int(stamps[b]), "annotation_id": None,
                "annotation": None, "truth": FALSE_POSITIVE, "frames": b - a + 1,
                "frames_in_span": b - a + 1,
            })
    default = np.where(has_est, CORRECT, LOST).astype(object)
    eff = default.copy()
    eff[marks["lost"]] = LOST
    eff[marks["false_positive"]] = FALSE_POSITIVE
    eff[marks["ok"] & has_est] = CORRECT
    out[truth_free] = eff[truth_free]
    disagreements.sort(key=lambda d: (d["t_ns"], d["annotation_id"] or ""))
    return out, disagreements


# --------------------------------------------------------------------------- run score


@dataclass(frozen=True)
class RunScore:
    """One tracker's score on one recording: the paper protocol and the continuous metrics.

    ``paper`` holds ``ended_by`` (``false_positive`` | ``lost`` | ``end``), ``end_stamp_ns``,
    ``l_m``, ``L_m``, ``robot_m`` and ``fp`` (0/1); all None when ``scored`` is False.
    """

    scored: bool
    source: str  # "truth" | "annotations" | "truth+annotations" | "none"
    paper: dict[str, Any]
    continuous: dict[str, Any]
    #: Places where truth and annotations disagree (empty unless both exist).
    disagreements: list[dict[str, Any]] = field(default_factory=list)
    #: Why the run is unscored, or other remarks; "" when there is nothing to say.
    note: str = ""
    #: CLEAR MOT at ``fp_radius_m`` (replay.clear_mot.KEYS); empty when unscored.
    clear_mot: dict[str, Any] = field(default_factory=dict)
    #: Every (merged) false-positive and lost episode with its cause (replay.attribution).
    episodes: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN becomes None)."""
        return jsonable(asdict(self))


_UNSCORED_PAPER = {"ended_by": None, "end_stamp_ns": None, "l_m": None, "L_m": None,
                   "robot_m": None, "fp": None, "mu_basis": None, "l_s": None, "L_s": None}


def _run_end(cls: npt.NDArray[np.object_], stamps: npt.NDArray[np.int64],
             lost_timeout_s: float) -> tuple[str, int]:
    """(ended_by, end row index) by the paper's rule (module docstring)."""
    n = len(cls)
    fp_rows = np.flatnonzero(cls == FALSE_POSITIVE)
    first_fp = int(fp_rows[0]) if len(fp_rows) else n
    scored_rows = np.flatnonzero(cls != UNSCORED)
    first_long_lost = n
    timeout_ns = lost_timeout_s * 1e9
    for a, b in runs_of(cls[scored_rows] == LOST):
        ra, rb = int(scored_rows[a]), int(scored_rows[b])
        if stamps[rb] - stamps[ra] > timeout_ns:
            first_long_lost = ra
            break
    if first_fp == n and first_long_lost == n:
        return "end", n - 1
    if first_fp <= first_long_lost:
        return "false_positive", first_fp
    return "lost", first_long_lost


def _median(values: Iterable[float]) -> float:
    arr = np.asarray(list(values), dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(np.median(arr)) if arr.size else math.nan


def _continuous(cls: npt.NDArray[np.object_], err: FloatArray, stamps: npt.NDArray[np.int64],
                dist_cum: FloatArray, robot_cum: FloatArray, has_truth_err: bool) -> dict[str, Any]:
    """The metrics of DESIGN 7.2 over the whole table (the tracker keeps running after an FP)."""
    scored = np.flatnonzero(cls != UNSCORED)
    c = cls[scored]
    t = stamps[scored]
    n = len(scored)
    duration_s = float(stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else 0.0
    out: dict[str, Any] = {
        "frames": len(cls), "frames_scored": n,
        "share_correct": float(np.mean(c == CORRECT)) if n else math.nan,
        "share_false_positive": float(np.mean(c == FALSE_POSITIVE)) if n else math.nan,
        "share_lost": float(np.mean(c == LOST)) if n else math.nan,
    }
    fp_eps = runs_of(c == FALSE_POSITIVE)
    out["fp_episodes"] = len(fp_eps)
    out["fp_episodes_per_min"] = len(fp_eps) / (duration_s / 60.0) if duration_s > 0 else math.nan
    with_est = np.isin(c, (CORRECT, FALSE_POSITIVE))
    e = err[scored][with_est]
    for r in PRECISION_RADII_M:
        key = f"precision_{str(r).replace('.', '_')}m"
        out[key] = float(np.mean(e <= r)) if has_truth_err and e.size else math.nan
    out["median_error_correct_m"] = (_median(err[scored][c == CORRECT]) if has_truth_err
                                     else math.nan)
    locks = runs_of(c == CORRECT)
    best_s, best_m = 0.0, 0.0
    for a, b in locks:
        ra, rb = scored[a], scored[b]
        best_s = max(best_s, float(stamps[rb] - stamps[ra]) / 1e9)
        best_m = max(best_m, float(dist_cum[rb] - dist_cum[ra]))
    out["longest_lock_s"], out["longest_lock_m"] = best_s, best_m
    gaps_s = [float(t[a2] - t[b1 + 1]) / 1e9 for (_, b1), (a2, _) in itertools.pairwise(locks)]
    out["reacquisitions"] = len(gaps_s)
    out["median_time_to_reacquire_s"] = _median(gaps_s)
    fp_all = np.flatnonzero(cls == FALSE_POSITIVE)
    end_row = int(fp_all[0]) if len(fp_all) else len(cls) - 1
    out["robot_m_to_first_fp"] = float(robot_cum[end_row]) if len(cls) else math.nan
    return out


def _classes(df: pd.DataFrame, cfg: ScoringConfig, tracker: str,
             annotations: Sequence[AnnotationEvent],
             ) -> tuple[pd.DataFrame, npt.NDArray[np.object_], str, list[dict[str, Any]]]:
    """(classified table, effective classes, source, disagreements) of a table in stamp order."""
    events = [ev for ev in annotations
              if str(ev.kind) in SCORING_KINDS and _event_tracker_matches(ev, tracker)]
    table = classify_table(df, cfg)
    cls = table["frame_class"].to_numpy(dtype=object)
    has_truth = bool((cls != UNSCORED).any())
    if not has_truth and not events:
        return table, cls, "none", []
    source = "truth+annotations" if has_truth and events else ("truth" if has_truth
                                                                else "annotations")
    disagreements: list[dict[str, Any]] = []
    if events:
        has_est = np.isfinite(_col(table, "odom_x_m")) | np.isfinite(_col(table, "target_x_m"))
        stamps = table["stamp_ns"].to_numpy(dtype=np.int64)
        cls, disagreements = _apply_annotations(cls, has_est, stamps, events)
    return table, cls, source, disagreements


def effective_classes(df: pd.DataFrame, cfg: ScoringConfig, *, tracker: str = "",
                      annotations: Sequence[AnnotationEvent] = ()) -> npt.NDArray[np.object_]:
    """The per-frame classes scoring uses (truth, then annotations on truth-free frames).

    In ``df``'s row order; all ``unscored`` when the run is unscored.
    """
    if len(df) == 0:
        return np.zeros(0, dtype=object)
    order = np.argsort(df["stamp_ns"].to_numpy(dtype=np.int64), kind="stable")
    sorted_df = df.iloc[order].reset_index(drop=True)
    _, cls, _, _ = _classes(sorted_df, cfg, tracker, annotations)
    out = np.empty(len(df), dtype=object)
    out[order] = cls
    return out


def score_run(df: pd.DataFrame, cfg: ScoringConfig, *, tracker: str = "",
              annotations: Sequence[AnnotationEvent] = (), theta: float | None = None
              ) -> RunScore:
    """Score one tracker's per-frame table by the paper's protocol plus the continuous metrics.

    Truth frames are classed again from the odom columns (:func:`classify_table`); ``annotations``
    (any trackers; those for ``tracker`` or ``"*"`` are used) class the truth-free frames.
    ``theta`` (the tracker's acceptance threshold, if any) refines the causes of losses.
    """
    from replay.attribution import episodes

    df = df.sort_values("stamp_ns", kind="stable").reset_index(drop=True) if len(df) else df
    if len(df) == 0:
        return RunScore(False, "none", dict(_UNSCORED_PAPER), {}, note="the table has no frames")
    table, cls, source, disagreements = _classes(df, cfg, tracker, annotations)
    if source == "none":
        return RunScore(False, "none", dict(_UNSCORED_PAPER), {},
                        note="no truth and no annotations")
    err = table["error_m"].to_numpy(dtype=float)
    stamps = table["stamp_ns"].to_numpy(dtype=np.int64)
    has_truth = "truth" in source
    robot_cum = _cum_path_m(_col(table, "robot_x_m"), _col(table, "robot_y_m"))
    if has_truth:
        dist_cum = _cum_path_m(_col(table, "truth_x_m"), _col(table, "truth_y_m"))
    else:
        dist_cum = robot_cum
    ended_by, end_row = _run_end(cls, stamps, cfg.lost_timeout_s)
    paper = {
        "ended_by": ended_by, "end_stamp_ns": int(stamps[end_row]),
        "l_m": float(dist_cum[end_row]), "L_m": float(dist_cum[-1]),
        "robot_m": float(robot_cum[end_row]), "fp": int(ended_by == "false_positive"),
    }
    paper.update(time_basis(table, cls, end_row))
    continuous = _continuous(cls, err, stamps, dist_cum, robot_cum, has_truth)
    note = "" if has_truth else "distances are the robot's odometry path (no truth)"
    if paper["mu_basis"] == "time":
        note = "no odometry: l and L are the scored time (mu_basis time)"
    from replay.clear_mot import clear_mot

    mot = clear_mot(df, cfg.fp_radius_m)
    eps = episodes(table, merge_gap_s=cfg.merge_gap_s, theta=theta, classes=list(cls))
    return RunScore(True, source, paper, continuous, disagreements, note, clear_mot=mot,
                    episodes=[e.to_dict() for e in eps])


def time_basis(table: pd.DataFrame, cls: npt.NDArray[np.object_], end_row: int
               ) -> dict[str, Any]:
    """``mu_basis``, ``l_s`` and ``L_s`` (module docstring); l_m/L_m None on the time basis."""
    stamps = table["stamp_ns"].to_numpy(dtype=np.int64)
    idx = np.flatnonzero(cls != UNSCORED)
    seg = np.zeros(len(stamps))
    if len(idx) >= 2:
        seg[idx[1:]] = np.diff(stamps[idx]) / 1e9
    cum = np.cumsum(seg)
    out: dict[str, Any] = {"mu_basis": "distance", "l_s": float(cum[end_row]),
                           "L_s": float(cum[-1])}
    if not np.isfinite(_col(table, "robot_x_m")).any():
        out.update(mu_basis="time", l_m=None, L_m=None)
    return out


# --------------------------------------------------------------------------- mu


def mu(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Paper Eq. 5 over a group of runs: ``N``, ``N_f``, ``sum_l_m``, ``sum_L_m``, ``mu``.

    Each row needs ``l_m``, ``L_m`` and ``fp``. Rows with ``scored`` False (or any of those None or
    NaN) are left out and counted in ``unscored`` with a note. ``mu`` is None when no run is left
    or the summed path length is zero.
    """
    used: list[Mapping[str, Any]] = []
    basis = "time" if any(r.get("mu_basis") == "time" for r in runs) else "distance"
    lk, Lk = ("l_s", "L_s") if basis == "time" else ("l_m", "L_m")
    for r in runs:
        vals = (r.get(lk), r.get(Lk), r.get("fp"))
        if r.get("scored", True) is False or any(
                v is None or (isinstance(v, float) and not math.isfinite(v)) for v in vals):
            continue
        used.append(r)
    n = len(used)
    n_f = int(sum(int(r["fp"]) for r in used))
    sum_l = float(sum(float(r[lk]) for r in used))
    sum_L = float(sum(float(r[Lk]) for r in used))
    out: dict[str, Any] = {"N": n, "N_f": n_f, "sum_l_m": sum_l, "sum_L_m": sum_L,
                           "mu": None, "unscored": len(runs) - n, "note": "",
                           "mu_basis": basis}
    if basis == "time":
        out.update(sum_l_m=None, sum_L_m=None, sum_l_s=sum_l, sum_L_s=sum_L)
    notes = []
    if len(runs) - n:
        notes.append(f"{len(runs) - n} unscored run(s) left out")
    if basis == "time":
        notes.append("l and L are scored times (mu_basis time: no odometry)")
    if n and sum_L > 0:
        out["mu"] = 0.5 * (1.0 + sum_l / sum_L - n_f / n)
    elif n:
        notes.append("total path length is zero")
    else:
        notes.append("no scored runs")
    out["note"] = "; ".join(notes)
    return out
