"""Light multi-person tracking for fusion: person-like clusters, one constant-velocity filter per
person, and gated Hungarian association (issue 10).

Everything here is in one 2D world frame (odom, or the laser frame without odometry).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from replay.trackers.kalman import CvState
from replay.trackers.leg_features import cluster_legs, scan_features
from replay.trackers.leg_forest import LegForest
from replay.types import FloatArray, Scan

IntArray = npt.NDArray[np.int64]

#: Cost of a forbidden pair in the assignment (outside the gate); never chosen over a real one.
FORBIDDEN = 1e9


@dataclass(frozen=True, eq=False)
class Track:
    """One person: an id, a filter, when it was last seen, and how far it has walked.

    ``walked_m`` is the largest distance of a measured position from where the track started:
    a person who walks past gets there, a door frame, a chair leg or a wall end seen as a leg
    stays where it was (its filter's drift while coasting does not count).
    """

    track_id: int
    state: CvState
    last_seen_ns: int
    #: where and when it started (world frame, m; ns)
    origin: tuple[float, float]
    born_ns: int
    hits: int = 1
    walked_m: float = 0.0
    #: started where something had stood for a while before (``FusionTracker._fixed``)
    fixed: bool = False
    #: how far from the target's position it started (m; inf: no target then)
    born_from_target_m: float = math.inf

    def measured(self, state: CvState, stamp_ns: int) -> Track:
        """This track after a measurement: ``state`` updated, seen at ``stamp_ns``."""
        x, y = (float(v) for v in state.position)
        ox, oy = self.origin
        return replace(self, state=state, last_seen_ns=stamp_ns, hits=self.hits + 1,
                       walked_m=max(self.walked_m, math.hypot(x - ox, y - oy)))


def assign(states: list[CvState], dets: FloatArray, meas_std_m: float,
           gates_chi2: list[float],
           allowed: npt.NDArray[np.bool_] | None = None) -> dict[int, int]:
    """Gated Hungarian association: track index -> detection index.

    The cost of a pair is the negative log-likelihood up to a constant, ``d^2 + ln det S``, so a
    confident track beats a broad one at the same distance; pairs with ``d^2`` over the track's
    gate, or not ``allowed`` (tracks x detections), are forbidden.
    """
    if not states or len(dets) == 0:
        return {}
    cost = np.full((len(states), len(dets)), FORBIDDEN)
    for i, (s, g) in enumerate(zip(states, gates_chi2, strict=True)):
        d2 = s.mahalanobis2(dets, meas_std_m)
        logdet = math.log(float(np.linalg.det(s.innovation_cov(meas_std_m))))
        cost[i] = np.where(d2 <= g, d2 + logdet, FORBIDDEN)
    if allowed is not None:
        cost[~allowed] = FORBIDDEN
    rows, cols = linear_sum_assignment(cost)
    return {int(r): int(c) for r, c in zip(rows, cols, strict=True) if cost[r, c] < FORBIDDEN}


def across(v: FloatArray, h: FloatArray) -> FloatArray:
    """How far each 2-vector of ``v`` reaches across the unit direction ``h``: |v x h| (the two
    broadcast over their leading axes)."""
    return np.asarray(np.abs(v[..., 0] * h[..., 1] - v[..., 1] * h[..., 0]), dtype=np.float64)


def nearest(points: npt.ArrayLike, dets: FloatArray, radius_m: float) -> npt.NDArray[np.int64]:
    """For each (N, 2) point, the index of the nearest detection within ``radius_m``, else -1."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(dets) == 0:
        return np.full(len(p), -1, dtype=np.int64)
    d = np.hypot(*(p[:, None, :] - dets[None, :, :]).transpose(2, 0, 1))
    idx = np.argmin(d, axis=1)
    return np.where(d[np.arange(len(p)), idx] <= radius_m, idx, -1).astype(np.int64)


@dataclass(frozen=True, eq=False)
class Detections:
    """The person-like detections of one scan (laser frame).

    Attributes:
        xy: (M, 2) centres of the detections (one leg, or a pair of legs at the mean of their
            points).
        leg: (M,) whether a detection holds a cluster the leg classifier calls a leg.
        target: the index of the detection formed around the target's prediction, or -1.
        sep: (M, 2) a pair's second cluster minus its first (the stride), zero for a single
            cluster; None when not recorded.
    """

    xy: FloatArray
    leg: npt.NDArray[np.bool_]
    target: int = -1
    sep: FloatArray | None = None

    def single(self, i: int) -> bool:
        """Whether detection ``i`` is one cluster (one leg, or a skirt), not a pair."""
        return self.sep is None or not bool(np.any(self.sep[i]))

    def __len__(self) -> int:
        return len(self.xy)


def _pair_mean(cents: FloatArray, sizes: FloatArray, members: list[int]) -> FloatArray:
    return np.asarray((cents[members] * sizes[members, None]).sum(axis=0) / sizes[members].sum(),
                      dtype=np.float64)


#: A person's prediction for pairing: (xy, S, gate chi2, headings or None), laser frame; S is
#: the innovation covariance of a measurement by a pair of legs, the headings (H, 2) unit
#: vectors along which the person's legs may part.
Prior = tuple[FloatArray, FloatArray, float, "FloatArray | None"]


def _claim(cents: FloatArray, sizes: FloatArray, free: npt.NDArray[np.bool_], ii: IntArray,
           jj: IntArray, prior: Prior, lateral_m: float | FloatArray, single_var_m2: float
           ) -> list[int] | None:
    """Of the free single clusters and free pairs ``(ii, jj)`` inside the gate, the most likely
    measurement of the person: the smallest ``d^2 + ln det`` (ties: singles first, then pair
    order). A single cluster measures the person's centre with ``single_var_m2`` more variance
    (one leg is up to half a stride off it), so a pair about the prediction beats one of its
    legs that the lagging prediction happens to be nearer. With headings, a pair more than
    ``lateral_m`` (one value, or one per heading) apart across every one of them is no
    option."""
    xy, s, gate, heading = prior
    if heading is not None and len(ii):
        sep = cents[ii] - cents[jj]
        h = np.asarray(heading, dtype=np.float64).reshape(-1, 2)
        lat = across(sep[:, None, :], h[None, :, :])
        keep = (lat <= np.broadcast_to(lateral_m, len(h))[None, :]).any(axis=1)
        ii, jj = ii[keep], jj[keep]
    both = free[ii] & free[jj]
    ii, jj = ii[both], jj[both]
    singles = np.flatnonzero(free)
    if len(singles) + len(ii) == 0:
        return None
    w_i, w_j = sizes[ii], sizes[jj]
    means = np.vstack([cents[singles], (cents[ii] * w_i[:, None] + cents[jj] * w_j[:, None])
                       / (w_i + w_j)[:, None]])
    r = means - xy
    s_one = s + single_var_m2 * np.eye(2)
    d2 = _d2(r, s)
    inside = np.flatnonzero(d2 <= gate)  # the gate is the motion gate, for every option
    cost = np.concatenate([_d2(r[:len(singles)], s_one) + math.log(np.linalg.det(s_one)),
                           d2[len(singles):] + math.log(np.linalg.det(s))])
    if not len(inside):
        return None
    k = int(inside[np.argmin(cost[inside])])
    return [int(singles[k])] if k < len(singles) else [int(ii[k - len(singles)]),
                                                        int(jj[k - len(singles)])]


def _d2(r: FloatArray, s: FloatArray) -> FloatArray:
    """r^T S^-1 r per row of (N, 2) ``r``."""
    return np.asarray(((r @ np.linalg.inv(s)) * r).sum(axis=1), dtype=np.float64)


def pair_clusters(cents: FloatArray, sizes: FloatArray, leg: npt.NDArray[np.bool_],
                  merge_m: float, prior: tuple[FloatArray, FloatArray, float] | None = None,
                  legs_only: bool = False, heading: FloatArray | None = None,
                  lateral_m: float | FloatArray = math.inf, radial_lateral_m: float = math.inf,
                  others: Sequence[Prior] = (), single_var_m2: float = 0.0) -> Detections:
    """Clusters (centroids ``cents``, point counts ``sizes``, leg flags ``leg``) paired into
    people.

    With a ``prior`` ``(xy, S, gate chi2)`` (the target's prediction and its innovation
    covariance), the target's legs are paired first, by the prediction: of every single cluster
    and every pair nearer than ``merge_m``, the most likely measurement of it inside the gate
    (``_claim``: a single cluster counts ``single_var_m2`` more variance) is the target's
    detection; with ``legs_only`` only leg clusters qualify there, and with a ``heading`` (unit
    vectors (H, 2) or (2,): the target's direction of walking, the way its last stride
    pointed) a pair whose legs are more than ``lateral_m`` (one value, or one per heading)
    apart across every one of them is not one person (legs part along the way one faces);
    the ``others`` take its first value. Each of ``others`` (the other person
    tracks' predictions, with their own headings) then pairs its legs the same way from the
    clusters left. The rest are paired nearest pairs first, each cluster at most once, and a
    pair is a leg detection when either cluster is a leg; there no heading is known (a new
    person, the start), so a pair whose legs are more than ``radial_lateral_m`` apart across the
    pair's own bearing from the sensor is not one person: two people walking side by side,
    away from or towards the sensor, are not paired leg with leg across them.
    """
    n = len(cents)
    used = np.zeros(n, dtype=bool)
    out: list[FloatArray] = []
    out_leg: list[bool] = []
    out_sep: list[FloatArray] = []
    target = -1
    d = np.hypot(*(cents[:, None, :] - cents[None, :, :]).transpose(2, 0, 1)) if n else \
        np.zeros((0, 0))
    near_i, near_j = np.nonzero(np.triu(d < merge_m, 1))  # every pair nearer than merge_m
    ok = leg if legs_only else np.ones(n, dtype=bool)
    claims = [] if prior is None else [(*prior, heading)]
    for c, p in enumerate([*claims, *others]):
        lat = lateral_m if c == 0 and claims else float(np.atleast_1d(lateral_m)[0])
        best = _claim(cents, sizes, ok & ~used, near_i, near_j, p, lat,
                      single_var_m2) if n else None
        if best is None:
            continue
        if c == 0 and claims:
            target = len(out)
        used[best] = True
        out.append(_pair_mean(cents, sizes, best))
        out_leg.append(bool(leg[best].any()))
        out_sep.append(cents[best[-1]] - cents[best[0]])
    if math.isfinite(radial_lateral_m) and len(near_i):
        mid = (cents[near_i] + cents[near_j]) / 2.0
        ray = mid / np.maximum(np.hypot(*mid.T), 1e-9)[:, None]
        sep = cents[near_i] - cents[near_j]
        keep = across(sep, ray) <= radial_lateral_m
        near_i, near_j = near_i[keep], near_j[keep]
    mate = np.full(n, -1)
    for k in np.argsort(d[near_i, near_j], kind="stable"):  # nearest pairs first, each leg once
        i, j = near_i[k], near_j[k]
        if not (used[i] or used[j]) and mate[i] < 0 and mate[j] < 0:
            mate[i], mate[j] = j, i
    for i in range(n):
        if used[i]:
            continue
        if mate[i] < 0:
            out.append(cents[i])
            out_leg.append(bool(leg[i]))
            out_sep.append(np.zeros(2))
        elif i < mate[i]:
            out.append(_pair_mean(cents, sizes, [i, int(mate[i])]))
            out_leg.append(bool(leg[i] or leg[mate[i]]))
            out_sep.append(cents[mate[i]] - cents[i])
    return Detections(np.asarray(out, dtype=np.float64).reshape(-1, 2),
                      np.asarray(out_leg, dtype=bool), target,
                      np.asarray(out_sep, dtype=np.float64).reshape(-1, 2))


def leg_clusters(scan: Scan, *, join_m: float, window_beams: int, min_points: int,
                 max_width_m: float, forest: LegForest | None,
                 p_leg_min: float) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """(centroids (M, 2), point counts (M,), leg flags (M,)) of the person-sized clusters.

    The clusters are the leg detector's (``cluster_legs``, so its classifier sees the clusters
    it was trained on); a cluster whose points span at most ``max_width_m`` is kept, and it is a
    leg when the ``forest``'s P(leg) is at least ``p_leg_min`` (never without a forest).
    """
    c = cluster_legs(scan, join_m=join_m, window_beams=window_beams, min_points=min_points,
                     max_range_m=math.inf)
    if len(c) == 0:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=bool)
    span = np.array([float(np.hypot(*(p.max(axis=0) - p.min(axis=0)))) for p in c.points_xy_m])
    keep = np.flatnonzero(span <= max_width_m)
    sizes = c.sizes[keep].astype(np.float64)
    cents = c.centroids_xy_m[keep]
    if forest is None or len(keep) == 0:
        return cents, sizes, np.zeros(len(keep), dtype=bool)
    p_leg = forest.predict(scan_features(scan, c.subset(keep)))
    return cents, sizes, p_leg >= p_leg_min
