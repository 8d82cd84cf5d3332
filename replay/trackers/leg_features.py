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

import itertools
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
_EYE3 = np.eye(3)
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class LegClusters:
    """The kept clusters of one scan.

    Attributes:
        beams: list of (n_k,) beam indices of each cluster's points, in beam order.
        points_xy_m: list of (n_k, 2) laser-frame points of each cluster.
        centroids_xy_m: (M, 2) mean point of each cluster.
        labels: (B,) cluster number of every beam of the scan, -1 for beams in no kept cluster.
        all_beams: the ``beams`` of every cluster one after the other (``beams`` are views of it).
        all_points_xy_m: the ``points_xy_m`` one after the other, likewise.
        sizes: (M,) number of points of each cluster.
    """

    beams: tuple[IntArray, ...]
    points_xy_m: tuple[FloatArray, ...]
    centroids_xy_m: FloatArray
    labels: IntArray
    all_beams: IntArray
    all_points_xy_m: FloatArray
    sizes: IntArray

    def __len__(self) -> int:
        return len(self.beams)

    def subset(self, keep: IntArray) -> LegClusters:
        """The clusters numbered ``keep`` (in that order), renumbered 0.. in ``labels``."""
        keep = np.asarray(keep, dtype=np.int64)
        new = np.full(len(self.beams) + 1, -1, dtype=np.int64)  # index -1 maps beams in none
        new[keep] = np.arange(len(keep))
        beams = tuple(self.beams[k] for k in keep)
        points = tuple(self.points_xy_m[k] for k in keep)
        return LegClusters(
            beams, points, self.centroids_xy_m[keep], new[self.labels],
            np.concatenate(beams) if beams else np.zeros(0, dtype=np.int64),
            np.concatenate(points) if points else np.zeros((0, 2)),
            self.sizes[keep])


def _no_clusters(n_beams: int) -> LegClusters:
    return LegClusters((), (), np.zeros((0, 2)), np.full(n_beams, -1, dtype=np.int64),
                       np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0, dtype=np.int64))


def _pair_sums(values: FloatArray, seg: IntArray, m: int,
               idx: IntArray | None = None) -> FloatArray:
    """Per-segment sums of every column of the (N, k) ``values``: one ``bincount`` over the
    flattened matrix, so each sum adds its rows in order, exactly as a ``bincount`` per column.
    ``idx`` may give the bins, ``(seg[:, None] * k + arange(k)).ravel()``, made once."""
    k = values.shape[1]
    if idx is None:
        idx = (seg[:, None] * k + np.arange(k)).ravel()
    sums = np.bincount(idx, weights=values.ravel(), minlength=m * k)
    return np.asarray(sums, dtype=np.float64).reshape(m, k)


def cluster_legs(scan: Scan, *, join_m: float, window_beams: int, min_points: int,
                 max_range_m: float, points_xy: FloatArray | None = None,
                 valid_beams: IntArray | None = None) -> LegClusters:
    """Group the valid returns of ``scan``: a point joins a cluster when it is closer than
    ``join_m`` to one of its points among the next ``window_beams`` valid returns (a breadth-first
    search over neighbouring beams, run as connected components). Clusters with fewer than
    ``min_points`` points or whose centroid is farther than ``max_range_m`` are dropped.
    Cluster numbers follow the first beam of each cluster. ``valid_beams`` and ``points_xy`` may
    give the valid beams (``flatnonzero(scan.valid)``) and their points
    (``scan.points_xy[valid_beams]``) when the caller has them already."""
    beams = np.flatnonzero(scan.valid) if valid_beams is None else valid_beams
    if len(beams) == 0:
        return _no_clusters(scan.ranges_m.size)
    pts = scan.points_xy[beams] if points_xy is None else points_xy
    comp, ordered = _components(pts, join_m, max(1, window_beams))
    sizes = np.bincount(comp)
    sums = _pair_sums(pts, comp, len(sizes))
    cx = sums[:, 0] / sizes
    cy = sums[:, 1] / sizes
    keep = (sizes >= min_points) & (np.hypot(cx, cy) <= max_range_m)
    kept = np.flatnonzero(keep)
    new = np.full(len(sizes), -1, dtype=np.int64)
    new[kept] = np.arange(len(kept))
    labels_all = np.full(scan.ranges_m.size, -1, dtype=np.int64)
    labels_all[beams] = new[comp]
    if len(kept) == 0:
        return LegClusters((), (), np.zeros((0, 2)), labels_all, np.zeros(0, dtype=np.int64),
                           np.zeros((0, 2)), np.zeros(0, dtype=np.int64))
    # the points grouped by cluster, each cluster's in beam order (a stable sort by component)
    order = None if ordered else np.argsort(comp, kind="stable")
    member = keep[comp] if order is None else keep[comp[order]]
    sel = np.flatnonzero(member) if order is None else order[member]
    all_b, all_p = beams[sel], pts[sel]
    n = sizes[kept]
    bounds = np.concatenate([[0], np.cumsum(n)]).tolist()
    cuts = list(itertools.pairwise(bounds))
    cents = np.stack([cx[kept], cy[kept]], axis=1)
    return LegClusters(tuple(all_b[a:b] for a, b in cuts), tuple(all_p[a:b] for a, b in cuts),
                       cents, labels_all, all_b, all_p, n)


def _components(pts: FloatArray, join_m: float, window: int) -> tuple[IntArray, bool]:
    """Connected components of the points linked to any of the next ``window`` points closer
    than ``join_m``, numbered 0.. in order of their first point; and whether the numbers never
    decrease along the points (every component one run of consecutive points).

    Links to the next point make runs (a cumulative sum); the few longer links, over a stray
    point, then merge runs with a small union-find.
    """
    n = len(pts)
    run = np.zeros(n, dtype=np.int64)
    np.cumsum(np.hypot(*(pts[1:] - pts[:-1]).T) >= join_m, out=run[1:])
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
        return run, True
    # a root is the lowest run of its component, so sorted roots follow the first points
    roots = np.array([root(r) for r in range(len(parent))], dtype=np.int64)
    comp = np.asarray(np.searchsorted(np.unique(roots), roots)[run], dtype=np.int64)
    return comp, bool(np.all(comp[1:] >= comp[:-1]))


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
    dot = u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]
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
    """(M, N_FEATURES) features of every kept cluster of ``scan``, all clusters at once.

    The same values as :func:`cluster_features` per cluster (a test checks it), computed with
    segment sums so the cost hardly grows with the number of clusters. The per-point terms go
    into three matrices, each summed per cluster by one ``bincount`` (rows in order): the
    first needs nothing, the second the means, medians and mean steps, the third the circles.
    Terms of points where they are undefined (the step after a cluster's last point, the
    interior terms at its ends) are 0, which leaves every sum as it would be without them.
    """
    m = len(clusters)
    out = np.zeros((m, N_FEATURES), dtype=np.float64)
    if m == 0:
        return out
    n = clusters.sizes
    p = clusters.all_points_xy_m
    beams = clusters.all_beams
    n_pts = len(p)
    seg = np.repeat(np.arange(m), n)
    ends = np.cumsum(n) - 1
    starts = ends - n + 1
    edges = np.concatenate([starts, ends])
    nf = n.astype(np.float64)
    # n - 1 and n - 2 at least 1: where they are smaller the sums they divide are 0 anyway
    n_less1 = np.maximum(nf - 1, 1.0)
    n_in = np.maximum(nf - 2, 1.0)
    # both passes fill 12 columns and share the bins
    bins = (seg[:, None] * 12 + np.arange(12)).ravel()

    # pass 1: x, y, the step to the next point, curvature, turning angle, inscribed angle
    w1 = np.zeros((n_pts, 12))
    w1[:, :2] = p
    d = p[1:] - p[:-1]
    steps = np.hypot(d[:, 0], d[:, 1])
    w1[:-1, 2] = steps
    if n_pts >= 3:
        # per interior point j, three pairs of vectors: (d_j-1, d_j) for the turning angle,
        # (x_1 - x_j, x_n - x_j) for the inscribed angle, (d_j-1, x_j+1 - x_j-1) for the
        # triangle's area; their cross and dot products as _angle_between computes them
        here = p[1:-1]
        iseg = seg[1:-1]
        uv = np.empty((2, 3, n_pts - 2, 2))
        uv[0, 0], uv[1, 0] = d[:-1], d[1:]
        uv[0, 1] = p[starts[iseg]] - here
        uv[1, 1] = p[ends[iseg]] - here
        uv[0, 2] = d[:-1]
        d2 = uv[1, 2]
        np.subtract(p[2:], p[:-2], out=d2)
        cu, cv = uv[0], uv[1]
        cross = cu[..., 0] * cv[..., 1] - cu[..., 1] * cv[..., 0]
        dot = cu[..., 0] * cv[..., 0] + cu[..., 1] * cv[..., 1]
        w1[1:-1, 4:6] = np.abs(np.arctan2(cross[:2], dot[:2])).T
        denom = steps[:-1] * steps[1:] * np.hypot(d2[:, 0], d2[:, 1])
        # 4 A / (abc) with A = area2 / 2
        w1[1:-1, 3] = np.divide(2.0 * np.abs(cross[2]), denom, out=np.zeros_like(denom),
                                where=denom > 1e-12)
        w1[edges, 3:6] = 0.0
    w1[ends, 2] = 0.0
    s1 = _pair_sums(w1, seg, m, bins)
    mean = s1[:, :2] / nf[:, None]
    length = s1[:, 2]
    mean_step = length / n_less1
    out[:, 9:12] = s1[:, 3:6] / n_in[:, None]
    ins_mean = out[:, 11]

    # pass 2: deviations from the mean and the median, the circle fit's sums, the spreads of
    # the steps and of the inscribed angles
    w2 = np.empty((n_pts, 12))
    dev = w2[:, 5:7]
    np.subtract(p, mean[seg], out=dev)
    sq = w2[:, 2:4]
    np.multiply(dev, dev, out=sq)
    u, v = dev[:, 0], dev[:, 1]
    np.add(sq[:, 0], sq[:, 1], out=w2[:, 0])
    rhs = w2[:, 9]
    np.negative(w2[:, 0], out=rhs)
    w2[:, 1] = np.hypot(*(p - _medians(p, seg, starts, n)[seg]).T)
    np.multiply(u, v, out=w2[:, 4])
    np.multiply(u, rhs, out=w2[:, 7])
    np.multiply(v, rhs, out=w2[:, 8])
    w2[:-1, 10] = (steps - mean_step[seg[:-1]]) ** 2
    w2[:, 11] = (w1[:, 5] - ins_mean[seg]) ** 2
    w2[ends, 10] = 0.0
    w2[edges, 11] = 0.0
    s2 = _pair_sums(w2, seg, m, bins)

    out[:, 0] = nf
    out[:, 1] = np.sqrt(s2[:, 0] / n_less1)
    out[:, 2] = s2[:, 1] / nf
    out[:, 3] = np.hypot(*(p[ends] - p[starts]).T)
    sxx, syy, sxy = s2[:, 2], s2[:, 3], s2[:, 4]
    lam = (sxx + syy) / 2.0 - np.sqrt(((sxx - syy) / 2.0) ** 2 + sxy**2)
    linearity = np.where(n > 2, np.maximum(lam, 0.0), 0.0)
    out[:, 4] = linearity
    out[:, 5], out[:, 6] = _circle_fits(dev, seg, m, nf, s2, linearity)
    out[:, 7] = length
    out[:, 8] = np.sqrt(s2[:, 10] / n_less1)
    out[:, 12] = np.sqrt(s2[:, 11] / n_in)
    out[:, 13] = np.hypot(mean[:, 0], mean[:, 1])
    out[:, 14] = out[:, 13] / nf
    # the beams outside each end, in the ranges padded with an invalid beam at either end
    # (an invalid neighbour, NaN, is never shorter)
    r = scan.ranges_m
    padded = np.empty(r.size + 2)
    padded[0] = padded[-1] = np.nan
    padded[1:-1] = r
    ends_b = beams[edges] + 1
    outside = padded[ends_b + np.repeat([-1, 1], m)]
    with np.errstate(invalid="ignore"):
        out[:, 15:17] = (outside < padded[ends_b]).reshape(2, m).T
    return out


def _medians(p: FloatArray, seg: IntArray, starts: IntArray, n: IntArray) -> FloatArray:
    """(M, 2) coordinate-wise median of each segment's points: x and y of every segment sorted
    in one go, as rows padded with +inf."""
    m = len(n)
    rank = np.arange(len(p)) - starts[seg]
    padded = np.full((m, 2, int(n.max())), np.inf)
    padded[seg, :, rank] = p
    padded.sort(axis=2)
    rows = np.arange(m)
    return (padded[rows, :, (n - 1) // 2] + padded[rows, :, n // 2]) / 2.0


def _circle_fits(dev: FloatArray, seg: IntArray, m: int, nf: FloatArray,
                 s2: FloatArray, linearity: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Kasa fits of every cluster at once, on points ``dev`` (u, v) centred on their mean
    (better conditioned; the circle is the same), from the sums of pass 2 of
    :func:`scan_features`. Degenerate systems (collinear points, n < 3) get the cap."""
    ata = np.empty((m, 3, 3))
    ata[:, 0, 0] = s2[:, 2]
    ata[:, 1, 1] = s2[:, 3]
    ata[:, 0, 1] = ata[:, 1, 0] = s2[:, 4]
    ata[:, 0, 2] = ata[:, 2, 0] = s2[:, 5]
    ata[:, 1, 2] = ata[:, 2, 1] = s2[:, 6]
    ata[:, 2, 2] = nf
    det = np.linalg.det(ata)
    # the trace (at least n >= 3 where it matters), cubed: the scale det is compared with;
    # a NaN det fails the comparison
    ok = (nf >= 3) & (det > 1e-12 * (s2[:, 2] + s2[:, 3] + nf) ** 3)
    safe = np.where(ok[:, None, None], ata, _EYE3)
    sol = np.linalg.solve(safe, s2[:, 7:10, None])[:, :, 0]
    centre = sol[:, :2] / -2.0
    r2 = (centre * centre).sum(axis=1) - sol[:, 2]
    ok &= np.isfinite(r2) & (r2 > 0) & (r2 <= RADIUS_CAP_M**2)
    radius = np.where(ok, np.sqrt(np.where(ok, r2, 1.0)), RADIUS_CAP_M)
    off = dev - centre[seg]
    res = radius[seg] - np.hypot(off[:, 0], off[:, 1])
    circ = np.where(ok, np.bincount(seg, weights=res * res, minlength=m), linearity)
    return circ, radius
