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
    len(beams)
    comp = _components(pts, join_m, max(1, window_beams))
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


def _components(pts: FloatArray, join_m: float, window: int) -> IntArray:
    """Connected components of the points linked to any of the next ``window`` points closer
    than ``join_m``, numbered 0.. in order of their first point.

    Links to the next point make runs (a cumulative sum); the few longer links, over a stray
    point, then merge runs with a small union-find.
    """
    n = len(pts)
    link1 = np.hypot(*(pts[1:] - pts[:-1]).T) < join_m
    run = np.concatenate([[0], np.cumsum(~link1)]).astype(np.int64)
    parent = list(range(int(run[-1]) + 1))

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    merged = False
    for k in range(2, window + 1):
        if k >= n:
            break
        near = np.flatnonzero((np.hypot(*(pts[k:] - pts[:-k]).T) < join_m)
                              & (run[k:] != run[:-k]))
        for i in near.tolist():
            a, b = root(int(run[i])), root(int(run[i + k]))
            if a != b:
                parent[max(a, b)] = min(a, b)
                merged = True
    if not merged:
        return run
    # a root is the lowest run of its component, so sorted roots follow the first points
    roots = np.array([root(r) for r in range(len(parent))], dtype=np.int64)
    return np.asarray(np.searchsorted(np.unique(roots), roots)[run], dtype=np.int64)


def _circle_fit(pts: FloatArray, linearity: float) -> tuple[float, float]:
    """(circularity, radius) of the Kasa least-squares circle through ``pts``."""
    n = len(pts)
    if n < 3:
        return linearity, RADIUS_CAP_M
    c = pts - pts.mean(axis=0)  # centred: the same circle, better conditioned
    a = np.column_stack([c, np.ones(n)])
    b = -(c[:, 0] ** 2 + c[:, 1] ** 2)
    sol, _, rank, sv = np.linalg.lstsq(a, b, rcond=None)
    if rank < 3 or sv[-1] < 1e-6 * sv[0]:
        return linearity, RADIUS_CAP_M
    xc, yc = -sol[0] / 2.0, -sol[1] / 2.0
    r2 = xc * xc + yc * yc - sol[2]
    if not np.isfinite(r2) or r2 <= 0 or r2 > RADIUS_CAP_M**2:
        return linearity, RADIUS_CAP_M
    radius = float(np.sqrt(r2))
    res = radius - np.hypot(c[:, 0] - xc, c[:, 1] - yc)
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


def _seg_sum(values: FloatArray, seg: IntArray, m: int) -> FloatArray:
    return np.asarray(np.bincount(seg, weights=values, minlength=m), dtype=np.float64)


def _seg_median(v: FloatArray, seg: IntArray, starts: IntArray, n: IntArray) -> FloatArray:
    """The median of ``v`` within each segment (points grouped by ``seg`` in order)."""
    order = np.lexsort((v, seg))
    sv = v[order]
    return (sv[starts + (n - 1) // 2] + sv[starts + n // 2]) / 2.0


def scan_features(scan: Scan, clusters: LegClusters) -> FloatArray:
    """(M, N_FEATURES) features of every kept cluster of ``scan``, all clusters at once.

    The same values as :func:`cluster_features` per cluster (a test checks it), computed with
    segment sums so the cost hardly grows with the number of clusters.
    """
    m = len(clusters)
    out = np.zeros((m, N_FEATURES), dtype=np.float64)
    if m == 0:
        return out
    n = np.array([len(b) for b in clusters.beams], dtype=np.int64)
    p = np.concatenate(clusters.points_xy_m)
    beams = np.concatenate(clusters.beams)
    seg = np.repeat(np.arange(m), n)
    starts = np.concatenate([[0], np.cumsum(n)[:-1]])
    ends = starts + n - 1
    nf = n.astype(np.float64)
    x, y = p[:, 0], p[:, 1]
    mean = np.column_stack([_seg_sum(x, seg, m), _seg_sum(y, seg, m)]) / nf[:, None]
    dev = p - mean[seg]
    out[:, 0] = nf
    ss = _seg_sum((dev * dev).sum(axis=1), seg, m)
    out[:, 1] = np.sqrt(np.divide(ss, nf - 1, out=np.zeros(m), where=n > 1))
    med = np.column_stack([_seg_median(x, seg, starts, n), _seg_median(y, seg, starts, n)])
    out[:, 2] = _seg_sum(np.hypot(*(p - med[seg]).T), seg, m) / nf
    out[:, 3] = np.hypot(*(p[ends] - p[starts]).T)
    sxx = _seg_sum(dev[:, 0] ** 2, seg, m)
    syy = _seg_sum(dev[:, 1] ** 2, seg, m)
    sxy = _seg_sum(dev[:, 0] * dev[:, 1], seg, m)
    lam = (sxx + syy) / 2.0 - np.sqrt(((sxx - syy) / 2.0) ** 2 + sxy**2)
    linearity = np.where(n > 2, np.maximum(lam, 0.0), 0.0)
    out[:, 4] = linearity
    out[:, 5], out[:, 6] = _circle_fits(dev, seg, m, n, linearity)
    same = seg[1:] == seg[:-1]
    steps = np.hypot(*(p[1:] - p[:-1]).T)[same]
    sseg = seg[1:][same]
    length = _seg_sum(steps, sseg, m)
    out[:, 7] = length
    mean_step = np.divide(length, nf - 1, out=np.zeros(m), where=n > 1)
    var_step = np.divide(_seg_sum((steps - mean_step[sseg]) ** 2, sseg, m), nf - 1,
                         out=np.zeros(m), where=n > 1)
    out[:, 8] = np.where(n > 2, np.sqrt(var_step), 0.0)
    inner = np.flatnonzero((seg[1:-1] == seg[:-2]) & (seg[1:-1] == seg[2:])) + 1
    if len(inner):
        iseg = seg[inner]
        prev, here, nxt = p[inner - 1], p[inner], p[inner + 1]
        a = np.hypot(*(here - prev).T)
        b = np.hypot(*(nxt - here).T)
        c = np.hypot(*(nxt - prev).T)
        area2 = np.abs((here[:, 0] - prev[:, 0]) * (nxt[:, 1] - prev[:, 1])
                       - (here[:, 1] - prev[:, 1]) * (nxt[:, 0] - prev[:, 0]))
        denom = a * b * c
        k = np.divide(2.0 * area2, denom, out=np.zeros_like(denom), where=denom > 1e-12)
        n_in = np.maximum(nf - 2, 1.0)
        out[:, 9] = _seg_sum(k, iseg, m) / n_in
        out[:, 10] = _seg_sum(_angle_between(here - prev, nxt - here), iseg, m) / n_in
        ins = _angle_between(p[starts[iseg]] - here, p[ends[iseg]] - here)
        ins_mean = _seg_sum(ins, iseg, m) / n_in
        out[:, 11] = np.where(n > 2, ins_mean, 0.0)
        out[:, 12] = np.where(n > 2, np.sqrt(_seg_sum((ins - ins_mean[iseg]) ** 2, iseg, m)
                                             / n_in), 0.0)
    out[:, 13] = np.hypot(mean[:, 0], mean[:, 1])
    out[:, 14] = out[:, 13] / nf
    r = scan.ranges_m
    lo, hi = beams[starts], beams[ends]
    before = np.where(lo > 0, r[np.maximum(lo - 1, 0)], np.nan)
    after = np.where(hi + 1 < r.size, r[np.minimum(hi + 1, r.size - 1)], np.nan)
    with np.errstate(invalid="ignore"):
        out[:, 15] = (np.isfinite(before) & (before < r[lo])).astype(np.float64)
        out[:, 16] = (np.isfinite(after) & (after < r[hi])).astype(np.float64)
    return out


def _circle_fits(dev: FloatArray, seg: IntArray, m: int, n: IntArray,
                 linearity: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Kasa fits of every cluster at once, on points centred on their mean (better conditioned;
    the circle is the same). Degenerate systems (collinear points, n < 3) get the cap."""
    u, v = dev[:, 0], dev[:, 1]
    cols = (u, v, np.ones_like(u))
    ata = np.empty((m, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            ata[:, i, j] = ata[:, j, i] = _seg_sum(cols[i] * cols[j], seg, m)
    rhs = -(u * u + v * v)
    atb = np.stack([_seg_sum(col * rhs, seg, m) for col in cols], axis=1)
    det = np.linalg.det(ata)
    scale = np.trace(ata, axis1=1, axis2=2) ** 3
    ok = (n >= 3) & np.isfinite(det) & (det > 1e-12 * np.maximum(scale, 1e-300))
    safe = np.where(ok[:, None, None], ata, np.eye(3))
    sol = np.linalg.solve(safe, atb[:, :, None])[:, :, 0]
    uc, vc = -sol[:, 0] / 2.0, -sol[:, 1] / 2.0
    r2 = uc * uc + vc * vc - sol[:, 2]
    ok &= np.isfinite(r2) & (r2 > 0) & (r2 <= RADIUS_CAP_M**2)
    radius = np.where(ok, np.sqrt(np.where(ok, r2, 1.0)), RADIUS_CAP_M)
    res = radius[seg] - np.hypot(u - uc[seg], v - vc[seg])
    circ = np.where(ok, _seg_sum(res * res, seg, m), linearity)
    return circ, radius
