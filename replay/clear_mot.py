"""CLEAR MOT beside mu, computed by py-motmetrics (the reference implementation), at 0.75 m.

Ground truth objects and hypotheses per frame come from the per-frame table:

* **Objects.** The target is one ground-truth object. When the run has other people's truth
  (``truth_others``, or the other ids of the target's topic), each of them is an object too, by
  its id (``others_id``; the list index when the truth has no ids).
* **Hypotheses** (``hyp_*`` columns, in the truth's frame): the tracker's person tracks
  (``TrackStep.tracks``), or its target estimate as the one hypothesis of trackers that report
  no tracks. Without other people's truth, only the target hypothesis counts: the score then
  asks whether the tracker follows its one person, not how many people it sees.
* Frames without any truth are left out (unscored), as for mu.
* Distances are Euclidean metres; a pair further apart than ``radius_m`` cannot match. MOTP is
  therefore the mean distance (m) of the matched pairs (lower is better).

Per group, the counts are summed and MOTA and MOTP computed from the sums, which is what
motmetrics' ``OVERALL`` row does.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

RADIUS_M = 0.75
#: Keys of the per-run block, in order (``summary.json`` ``clear_mot`` and the score rows).
KEYS = ("mota", "motp", "misses", "false_positives", "id_switches", "objects", "detections",
        "mot_frames")
_METRICS = {"mota": "mota", "motp": "motp", "misses": "num_misses",
            "false_positives": "num_false_positives", "id_switches": "num_switches",
            "objects": "num_objects", "detections": "num_detections", "mot_frames": "num_frames"}


def _lists(df: pd.DataFrame, name: str) -> list[Any]:
    if name not in df.columns:
        return [[] for _ in range(len(df))]
    return [[] if v is None else list(v) for v in df[name]]


def _floats(df: pd.DataFrame, name: str) -> np.ndarray:
    if name not in df.columns:
        return np.full(len(df), np.nan)
    return df[name].to_numpy(dtype=float, na_value=np.nan)


def has_others(df: pd.DataFrame) -> bool:
    """Whether the table holds other people's truth anywhere."""
    return any(len(v) for v in _lists(df, "others_x_m"))


def clear_mot(df: pd.DataFrame, radius_m: float = RADIUS_M, *,
              others: bool | None = None) -> dict[str, Any]:
    """MOTA, MOTP, misses, false positives, identity switches of one tracker's table.

    ``others``: count other people as objects and every track as a hypothesis (default: when
    the table has other people's truth). Empty (all None) when no frame has truth.
    """
    import motmetrics as mm

    use_others = has_others(df) if others is None else others
    table = df.sort_values("stamp_ns", kind="stable") if "stamp_ns" in df.columns else df
    tx, ty = _floats(table, "truth_x_m"), _floats(table, "truth_y_m")
    ox, oy, oid = (_lists(table, c) for c in ("others_x_m", "others_y_m", "others_id"))
    hid, hx, hy, htarget = (_lists(table, c) for c in ("hyp_id", "hyp_x_m", "hyp_y_m",
                                                       "hyp_target"))
    gt_ids: dict[str, int] = {}
    acc = mm.MOTAccumulator(auto_id=False)
    frames = 0
    for i in range(len(table)):
        objs: list[int] = []
        pts: list[tuple[float, float]] = []
        if math.isfinite(tx[i]) and math.isfinite(ty[i]):
            objs.append(gt_ids.setdefault("target", len(gt_ids)))
            pts.append((tx[i], ty[i]))
        if use_others:
            for k, (x, y) in enumerate(zip(ox[i], oy[i], strict=True)):
                key = "p:" + (str(oid[i][k]) if k < len(oid[i]) else f"#{k}")
                if math.isfinite(x) and math.isfinite(y):
                    objs.append(gt_ids.setdefault(key, len(gt_ids)))
                    pts.append((float(x), float(y)))
        if not objs:
            continue
        hyps = [(int(h), float(x), float(y)) for h, x, y, t in
                zip(hid[i], hx[i], hy[i], htarget[i] or [False] * len(hid[i]), strict=True)
                if (use_others or t) and math.isfinite(x) and math.isfinite(y)]
        g = np.asarray(pts, dtype=float).reshape(-1, 2)
        h = np.asarray([(x, y) for _, x, y in hyps], dtype=float).reshape(-1, 2)
        d = np.hypot(g[:, None, 0] - h[None, :, 0], g[:, None, 1] - h[None, :, 1])
        d[d > radius_m] = np.nan
        acc.update(objs, [k for k, _, _ in hyps], d, frameid=frames)
        frames += 1
    if frames == 0:
        return {k: None for k in KEYS} | {"radius_m": radius_m, "others": use_others}
    with warnings.catch_warnings():  # motmetrics' pandas use warns on some pandas versions
        warnings.simplefilter("ignore")
        row = mm.metrics.create().compute(acc, metrics=list(_METRICS.values()),
                                          name="run").iloc[0]
    out: dict[str, Any] = {}
    for key, metric in _METRICS.items():
        v = float(row[metric])
        out[key] = v if key in ("mota", "motp") else int(v)
    if not math.isfinite(out["motp"]):
        out["motp"] = None
    return out | {"radius_m": radius_m, "others": use_others}


def aggregate(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """MOTA and MOTP of a group from its runs' summed counts (motmetrics' OVERALL)."""
    used = [r for r in rows if r.get("objects") is not None]
    sums = {k: int(sum(int(r[k]) for r in used)) for k in
            ("misses", "false_positives", "id_switches", "objects", "detections")}
    dist = sum(float(r["motp"]) * int(r["detections"]) for r in used
               if r.get("motp") is not None)
    mota = (1.0 - (sums["misses"] + sums["false_positives"] + sums["id_switches"])
            / sums["objects"]) if sums["objects"] else None
    motp = dist / sums["detections"] if sums["detections"] else None
    return {"mota": mota, "motp": motp, **sums}


def hypotheses(step: Any, to_truth_frame: Any) -> tuple[tuple[int, float, float, bool], ...]:
    """A step's hypotheses ``(id, x, y, is_target)`` in the truth's frame.

    ``to_truth_frame`` moves (N, 2) laser-frame points into the frame the truth is in. Trackers
    without person tracks have their target estimate as the one hypothesis (id 0).
    """
    tracks = getattr(step, "tracks", ())
    if tracks:
        pts = np.asarray([t.xy_m for t in tracks], dtype=float).reshape(-1, 2)
        ids = [int(t.track_id) for t in tracks]
        flags = [bool(t.is_target) for t in tracks]
    elif step.target_xy_m is not None:
        pts = np.asarray([step.target_xy_m], dtype=float)
        ids, flags = [0], [True]
    else:
        return ()
    xy = to_truth_frame(pts)
    return tuple((ids[k], float(xy[k, 0]), float(xy[k, 1]), flags[k]) for k in range(len(ids)))
