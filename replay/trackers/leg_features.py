"""Scan clustering and per-cluster geometric features for the leg detector (``legs``).

After the published description of Leigh, Pineau, Olmedo and Zhang, "Person Tracking and
Following with 2D Laser Scanners" (ICRA 2015), whose features extend those of Arras, Mozos and
Burgard (ICRA 2007). Everything is numpy; the clustering is one connected-components search.

Notation: a cluster holds the n points x_1 .. x_n (laser-frame metres, in beam order), with mean
xbar, coordinate-wise median x~, r_j = ||x_j|| the range of point j, and
d_j = ||x_{j+1} - x_j|| (j = 1 .. n-1) the boundary steps.

Feature vector, in the order of :data:`FEATURE_NAMES`:

 0. ``n_points``: n.
 1. ``std_m``: sqrt(1/(n-1) * sum_j ||x_j - xbar||^2) (0 for n = 1).
 2. ``mean_dev_median_m``: 1/n * sum_j ||x_j - x~||.
 3. ``width_m``: ||x_n - x_1||, the first to the last point.
 4. ``linearity``: sum_j (x_j . u - c)^2, the squared residuals of the total-least-squares line
    (u the unit normal, the eigenvector of the smallest eigenvalue of the scatter matrix,
    c = xbar . u); it equals that smallest eigenvalue.
 5. ``circularity``: sum_j (R - ||x_j - x_c||)^2, the squared residuals of the algebraic
    least-squares circle (Kasa fit: x^2 + y^2 + D x + E y + F = 0, x_c = (-D/2, -E/2),
    R = sqrt(||x_c||^2 - F)). Collinear points (or n < 3) have no circle: R is capped at
    :data:`RADIUS_CAP_M` and the circularity is the linearity (a line is the infinite circle).
 6. ``radius_m``: R, capped at :data:`RADIUS_CAP_M`.
 7. ``boundary_length_m``: sum_j d_j.
 8. ``boundary_regularity_m``: the standard deviation of the d_j (population, 0 for n < 3).
 9. ``mean_curvature``: the mean over interior points j = 2 .. n-1 of
    k_j = 4 A_j / (a_j b_j c_j), the curvature of the circle through x_{j-1}, x_j, x_{j+1}
    (A_j the triangle's area, a_j b_j c_j its side lengths; 0 for a degenerate triangle).
10. ``mean_angular_diff_rad``: the mean over interior points of the unsigned turning angle
    between x_j - x_{j-1} and x_{j+1} - x_j.
11. ``inscribed_angle_mean_rad``: the mean over interior points of the angle at x_j between
    x_1 - x_j and x_n - x_j (the inscribed angle variance of Xavier et al., 2005: an arc
    gives a constant angle, pi minus half the arc's central angle; a line gives pi).
12. ``inscribed_angle_std_rad``: the standard deviation (population) of those angles.
13. ``range_m``: ||xbar||, the distance from the laser to the cluster.
14. ``range_per_point_m``: ||xbar|| / n. (The issue's "range divided by the number of
    points"; a near object gives many points, a far one few.)
15. ``occluded_right``: 1 when the beam just before the cluster's first beam (lower bearing,
    the robot's right) is valid and shorter than r_1 (something in front hides the cluster's
    right end), else 0.
16. ``occluded_left``: the same at the beam just after the last beam against r_n.

Interior-point features (9 .. 12) are 0 for clusters with fewer than 3 points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from replay.types import FloatArray, Scan

FEATURE_NAMES = (
    "n_points", "std_m", "mean_dev_median_m", "width_m", "linearity", "circularity", "radius_m",
    "boundary_length_m", "boundary_regularity_m", "mean_curvature", "mean_angular_diff_rad",
    "inscribed_angle_mean_rad", "inscribed_angle_std_rad", "range_m", "range_per_point_m",
    "occluded_right", "occluded_left",
)
N_FEATURES = len(FEATURE_NAMES)
#: The radius reported for clusters without a finite circle fit.
RADIUS_CAP_M = 10.0
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class LegClusters:
    """The kept clusters of one scan.

    Attributes:
        beams: list of (n_k,) beam indices of each cluster's points, in beam order.
        points_xy_m: list of (n_k, 2) laser-frame points of each cluster.
        centroids_xy_m: (M, 2) mean point of each cluster.
        labels: (B,) cluster number of every beam of the scan, -1 for beams in no kept cluster.
    """

    beams: tuple[IntArray, ...]
    points_xy_m: tuple[FloatArray, ...]
    centroids_xy_m: FloatArray
    labels: IntArray

    def __len__(self) -> int:
        return len(self.beams)


def cluster_legs(scan: Scan, *, join_m: float, window_beams: int, min_points: int,
                 max_range_m: float) -> LegClusters:
    """Group the valid returns of ``scan``: a point joins a cluster when it is closer than
    ``join_m`` to one of its points among the next ``window_beams`` valid returns (a breadth-first
    search over neighbouring beams, run as connected components). Clusters with fewer than
    ``min_points`` points or whose centroid is farther than ``max_range_m`` are dropped.
    Cluster numbers follow the first beam of each cluster."""
    beams = np.flatnonzero(scan.valid)
    labels_all = np.full(scan.ranges_m.size, -1, dtype=np.int64)
    if len(beams) == 0:
        return LegClusters((), (), np.zeros((0, 2)), labels_all)
    pts = scan.points_xy[beams]
    n = len(beams)
    rows, cols = [], []
    for k in range(1, max(1, window_beams) + 1):
        if k >= n:
            break
        near = np.hypot(*(pts[k:] - pts[:-k]).T) < join_m
        idx = np.flatnonzero(near)
        rows.append(idx)
        cols.append(idx + k)
    r = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
    graph = coo_matrix((np.ones(len(r), dtype=np.int8), (r, c)), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    # connected_components numbers components by their lowest node: already in beam order
    sizes = np.bincount(comp)
    cx = np.bincount(comp, weights=pts[:, 0]) / sizes
    cy = np.bincount(comp, weights=pts[:, 1]) / sizes
    keep = (sizes >= min_points) & (np.hypot(cx, cy) <= max_range_m)
    kept = np.flatnonzero(keep)
    order = np.argsort(comp, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    out_b, out_p = [], []
    for new, k in enumerate(kept):
        members = order[bounds[k]:bounds[k + 1]]
        out_b.append(beams[members])
        out_p.append(pts[members])
        labels_all[beams[members]] = new
    cents = np.stack([cx[kept], cy[kept]], axis=1) if len(kept) else np.zeros((0, 2))
    return LegClusters(tuple(out_b), tuple(out_p), cents, labels_all)


def _circle_fit(pts: FloatArray, linearity: float) -> tuple[float, float]:
    """(circularity, radius) of the Kasa least-squares circle through ``pts``."""
    n = len(pts)
    if n < 3:
        return linearity, RADIUS_CAP_M
    a = np.column_stack([pts, np.ones(n)])
    b = -(pts[:, 0] ** 2 + pts[:, 1] ** 2)
    sol, _, rank, sv = np.linalg.lstsq(a, b, rcond=None)
    if rank < 3 or sv[-1] < 1e-9 * max(1.0, sv[0]):
        return linearity, RADIUS_CAP_M
    xc, yc = -sol[0] / 2.0, -sol[1] / 2.0
    r2 = xc * xc + yc * yc - sol[2]
    if not np.isfinite(r2) or r2 <= 0 or r2 > RADIUS_CAP_M**2:
        return linearity, RADIUS_CAP_M
    radius = float(np.sqrt(r2))
    res = radius - np.hypot(pts[:, 0] - xc, pts[:, 1] - yc)
    return float(res @ res), radius


def _angle_between(u: FloatArray, v: FloatArray) -> FloatArray:
    """Unsigned angles between rows of ``u`` and ``v`` (0 where either is zero)."""
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    dot = np.einsum("ij,ij->i", u, v)
    return np.abs(np.arctan2(cross, dot))


def cluster_features(pts: FloatArray, *, occluded_right: bool = False,
                     occluded_left: bool = False) -> FloatArray:
    """The (N_FEATURES,) feature vector of one cluster's (n, 2) points (module docstring)."""
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    n = len(p)
    f = np.zeros(N_FEATURES, dtype=np.float64)
    f[0] = n
    mean = p.mean(axis=0)
    dev = p - mean
    f[1] = np.sqrt((dev * dev).sum() / (n - 1)) if n > 1 else 0.0
    f[2] = np.hypot(*(p - np.median(p, axis=0)).T).mean()
    f[3] = float(np.hypot(*(p[-1] - p[0])))
    scatter = dev.T @ dev
    linearity = float(max(0.0, np.linalg.eigvalsh(scatter)[0])) if n > 2 else 0.0
    f[4] = linearity
    f[5], f[6] = _circle_fit(p, linearity)
    steps = np.hypot(*(p[1:] - p[:-1]).T)
    f[7] = steps.sum()
    f[8] = steps.std() if n > 2 else 0.0
    if n > 2:
        prev, here, nxt = p[:-2], p[1:-1], p[2:]
        a, b, c = steps[:-1], steps[1:], np.hypot(*(nxt - prev).T)
        area2 = np.abs((here[:, 0] - prev[:, 0]) * (nxt[:, 1] - prev[:, 1])
                       - (here[:, 1] - prev[:, 1]) * (nxt[:, 0] - prev[:, 0]))
        denom = a * b * c
        # 4 A / (abc) with A = area2 / 2
        k = np.divide(2.0 * area2, denom, out=np.zeros_like(denom), where=denom > 1e-12)
        f[9] = k.mean()
        f[10] = _angle_between(here - prev, nxt - here).mean()
        ins = _angle_between(p[0] - here, p[-1] - here)
        f[11] = ins.mean()
        f[12] = ins.std()
    f[13] = float(np.hypot(*mean))
    f[14] = f[13] / n
    f[15] = float(occluded_right)
    f[16] = float(occluded_left)
    return f


def occlusion_flags(scan: Scan, beams: IntArray) -> tuple[bool, bool]:
    """(right, left): whether the beam just outside each end of the cluster is valid and shorter."""
    r = scan.ranges_m
    lo, hi = int(beams[0]), int(beams[-1])
    right = lo > 0 and bool(np.isfinite(r[lo - 1])) and bool(r[lo - 1] < r[lo])
    left = hi + 1 < r.size and bool(np.isfinite(r[hi + 1])) and bool(r[hi + 1] < r[hi])
    return right, left


def scan_features(scan: Scan, clusters: LegClusters) -> FloatArray:
    """(M, N_FEATURES) features of every kept cluster of ``scan``."""
    out = np.zeros((len(clusters), N_FEATURES), dtype=np.float64)
    for i, (beams, pts) in enumerate(zip(clusters.beams, clusters.points_xy_m, strict=True)):
        right, left = occlusion_flags(scan, beams)
        out[i] = cluster_features(pts, occluded_right=right, occluded_left=left)
    return out
