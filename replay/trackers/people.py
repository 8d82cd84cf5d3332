"""Light multi-person tracking for fusion: person-like clusters, one constant-velocity filter per
person, and gated Hungarian association (issue 10).

Everything here is in one 2D world frame (odom, or the laser frame without odometry).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from replay.trackers.clusters import cluster_scan
from replay.trackers.kalman import CvState
from replay.types import FloatArray, Scan

#: Cost of a forbidden pair in the assignment (outside the gate); never chosen over a real one.
FORBIDDEN = 1e9


def person_detections(scan: Scan, *, gap_m: float, min_returns: int, max_width_m: float,
                      merge_m: float) -> FloatArray:
    """(M, 2) laser-frame centres of person-like clusters.

    A cluster (``cluster_scan``) with at least ``min_returns`` returns whose points span at most
    ``max_width_m`` is a leg or a body. Clusters whose centroids are nearer than ``merge_m`` are
    paired, nearest pairs first and each cluster at most once (two legs), into one person at the
    mean of their points; so two people side by side are never chained into one.
    """
    c = cluster_scan(scan, gap_m)
    if len(c.sizes) == 0:
        return np.zeros((0, 2))
    pts = scan.points_xy[c.beams]
    lo = np.full((len(c.sizes), 2), np.inf)
    hi = np.full((len(c.sizes), 2), -np.inf)
    np.minimum.at(lo, c.labels, pts)
    np.maximum.at(hi, c.labels, pts)
    span = np.hypot(*(hi - lo).T)
    keep = np.flatnonzero((c.sizes >= min_returns) & (span <= max_width_m))
    if len(keep) == 0:
        return np.zeros((0, 2))
    cents = c.centroids_xy_m[keep]
    sizes = c.sizes[keep].astype(np.float64)
    d = np.hypot(*(cents[:, None, :] - cents[None, :, :]).transpose(2, 0, 1))
    mate = np.full(len(keep), -1)
    ii, jj = np.nonzero(np.triu(d < merge_m, 1))
    for k in np.argsort(d[ii, jj], kind="stable"):  # nearest pairs first, each leg once
        i, j = ii[k], jj[k]
        if mate[i] < 0 and mate[j] < 0:
            mate[i], mate[j] = j, i
    out = []
    for i in range(len(keep)):
        if mate[i] < 0:
            out.append(cents[i])
        elif i < mate[i]:
            m = [i, mate[i]]
            out.append((cents[m] * sizes[m, None]).sum(axis=0) / sizes[m].sum())
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


@dataclass(frozen=True, eq=False)
class Track:
    """One person: an id, a filter, and when it was last seen."""

    track_id: int
    state: CvState
    last_seen_ns: int
    hits: int = 1


def assign(states: list[CvState], dets: FloatArray, meas_std_m: float,
           gates_chi2: list[float]) -> dict[int, int]:
    """Gated Hungarian association: track index -> detection index.

    The cost of a pair is the negative log-likelihood up to a constant, ``d^2 + ln det S``, so a
    confident track beats a broad one at the same distance; pairs with ``d^2`` over the track's
    gate are forbidden.
    """
    if not states or len(dets) == 0:
        return {}
    cost = np.full((len(states), len(dets)), FORBIDDEN)
    for i, (s, g) in enumerate(zip(states, gates_chi2, strict=True)):
        d2 = s.mahalanobis2(dets, meas_std_m)
        logdet = math.log(float(np.linalg.det(s.innovation_cov(meas_std_m))))
        cost[i] = np.where(d2 <= g, d2 + logdet, FORBIDDEN)
    rows, cols = linear_sum_assignment(cost)
    return {int(r): int(c) for r, c in zip(rows, cols, strict=True) if cost[r, c] < FORBIDDEN}


def nearest(points: npt.ArrayLike, dets: FloatArray, radius_m: float) -> npt.NDArray[np.int64]:
    """For each (N, 2) point, the index of the nearest detection within ``radius_m``, else -1."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(dets) == 0:
        return np.full(len(p), -1, dtype=np.int64)
    d = np.hypot(*(p[:, None, :] - dets[None, :, :]).transpose(2, 0, 1))
    idx = np.argmin(d, axis=1)
    return np.where(d[np.arange(len(p)), idx] <= radius_m, idx, -1).astype(np.int64)
