"""Leg features on hand-made clusters, with the expected values written as arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from replay.trackers.leg_features import (
    FEATURE_NAMES,
    RADIUS_CAP_M,
    cluster_features,
    cluster_legs,
    occlusion_flags,
    scan_features,
)
from replay.types import Scan


def feats(pts: list[tuple[float, float]] | np.ndarray, **kw: bool) -> dict[str, float]:
    return dict(zip(FEATURE_NAMES, cluster_features(np.asarray(pts), **kw), strict=True))


def test_line() -> None:
    f = feats([(1.0, -0.15), (1.0, -0.05), (1.0, 0.05), (1.0, 0.15)])
    assert f["n_points"] == 4
    assert f["std_m"] == pytest.approx(math.sqrt((0.15**2 + 0.05**2 + 0.05**2 + 0.15**2) / 3))
    assert f["mean_dev_median_m"] == pytest.approx((0.15 + 0.05 + 0.05 + 0.15) / 4)
    assert f["width_m"] == pytest.approx(0.3)
    assert f["linearity"] == pytest.approx(0.0, abs=1e-12)
    assert f["circularity"] == pytest.approx(0.0, abs=1e-12)  # a line is the infinite circle
    assert f["radius_m"] == RADIUS_CAP_M
    assert f["boundary_length_m"] == pytest.approx(3 * 0.1)
    assert f["boundary_regularity_m"] == pytest.approx(0.0, abs=1e-12)
    assert f["mean_curvature"] == pytest.approx(0.0, abs=1e-9)
    assert f["mean_angular_diff_rad"] == pytest.approx(0.0, abs=1e-9)
    assert f["inscribed_angle_mean_rad"] == pytest.approx(math.pi)
    assert f["inscribed_angle_std_rad"] == pytest.approx(0.0, abs=1e-9)
    assert f["range_m"] == pytest.approx(1.0)
    assert f["range_per_point_m"] == pytest.approx(1.0 / 4)


def test_circle_arc() -> None:
    r, cx = 0.1, 2.0
    phis = np.radians([120.0, 150.0, 180.0, 210.0, 240.0])  # the side facing the laser
    pts = np.column_stack([cx + r * np.cos(phis), r * np.sin(phis)])
    f = feats(pts)
    assert f["n_points"] == 5
    assert f["radius_m"] == pytest.approx(r)
    assert f["circularity"] == pytest.approx(0.0, abs=1e-12)
    chord = 2 * r * math.sin(math.radians(15.0))  # 30 deg apart
    assert f["boundary_length_m"] == pytest.approx(4 * chord)
    assert f["boundary_regularity_m"] == pytest.approx(0.0, abs=1e-12)
    assert f["width_m"] == pytest.approx(2 * r * math.sin(math.radians(60.0)))
    assert f["mean_curvature"] == pytest.approx(1 / r)
    assert f["mean_angular_diff_rad"] == pytest.approx(math.radians(30.0))
    # points on a 120 deg arc see its chord under pi - 120/2 deg
    assert f["inscribed_angle_mean_rad"] == pytest.approx(math.pi - math.radians(60.0))
    assert f["inscribed_angle_std_rad"] == pytest.approx(0.0, abs=1e-9)
    mean_x = cx + r * (-0.5 - math.sqrt(3) / 2 - 1.0 - math.sqrt(3) / 2 - 0.5) / 5
    assert f["range_m"] == pytest.approx(mean_x)
    assert f["range_per_point_m"] == pytest.approx(mean_x / 5)
    # the coordinate-wise median: x of cos 150 deg (the middle of the sorted cosines), y = 0
    dev = [math.hypot(x - (cx - r * math.sqrt(3) / 2), y) for x, y in pts]
    assert f["mean_dev_median_m"] == pytest.approx(sum(dev) / 5)
    assert f["linearity"] > 0


def test_single_point() -> None:
    f = feats([(3.0, 4.0)], occluded_left=True)
    assert f["n_points"] == 1
    assert f["range_m"] == pytest.approx(5.0)
    assert f["range_per_point_m"] == pytest.approx(5.0)
    assert f["radius_m"] == RADIUS_CAP_M
    assert f["occluded_left"] == 1.0
    assert f["occluded_right"] == 0.0
    zero = [k for k in FEATURE_NAMES if k not in
            ("n_points", "range_m", "range_per_point_m", "radius_m", "occluded_left")]
    assert all(f[k] == 0.0 for k in zero)


def scan_of(ranges: list[float], inc_deg: float = 1.0) -> Scan:
    r = np.asarray(ranges, dtype=np.float64)
    return Scan(0, "laser", -math.radians(inc_deg) * (len(r) // 2), math.radians(inc_deg),
                0.02, 20.0, r)


def test_clusters_and_occlusion() -> None:
    # 1 deg apart at 2 m: neighbours 2 * 2 * sin(0.5 deg) = 0.035 m apart
    ranges = [3.0, 3.0, 3.0, 2.0, 2.0, 2.0, 2.0, np.nan, 2.0, 5.0, 5.0]
    scan = scan_of(ranges)
    c = cluster_legs(scan, join_m=0.13, window_beams=3, min_points=3, max_range_m=10.0)
    # the 3 m run, and the 2 m run with one NaN beam inside (joined over it); 5 m has 2 points
    assert [b.tolist() for b in c.beams] == [[0, 1, 2], [3, 4, 5, 6, 8]]
    assert c.labels.tolist() == [0, 0, 0, 1, 1, 1, 1, -1, 1, -1, -1]
    # the 3 m cluster ends next to a shorter beam on its left; the 2 m one is not occluded
    assert occlusion_flags(scan, c.beams[0]) == (False, True)
    assert occlusion_flags(scan, c.beams[1]) == (False, False)
    f = scan_features(scan, c)
    assert f.shape == (2, len(FEATURE_NAMES))
    assert f[:, 0].tolist() == [3, 5]
    # 10 m range limit drops far clusters
    far = cluster_legs(scan, join_m=0.13, window_beams=3, min_points=3, max_range_m=2.5)
    assert [b.tolist() for b in far.beams] == [[3, 4, 5, 6, 8]]


def test_empty_scan() -> None:
    scan = scan_of([np.nan] * 5)
    c = cluster_legs(scan, join_m=0.13, window_beams=3, min_points=3, max_range_m=10.0)
    assert len(c) == 0
    assert scan_features(scan, c).shape == (0, len(FEATURE_NAMES))


def test_scan_features_equal_the_per_cluster_reference() -> None:
    rng = np.random.default_rng(3)
    angles = np.radians(np.linspace(-120, 120, 683))
    ranges = np.full(683, 4.0)
    for centre in (60, 200, 330, 420, 600):  # leg-like bumps, one a flat board
        w = 6 + centre % 7
        ranges[centre - w:centre + w] = 1.0 + centre / 300 - 0.05 * np.cos(
            np.linspace(-1.2, 1.2, 2 * w)) * (centre != 420)
    ranges += rng.normal(0, 0.01, 683)
    ranges[rng.random(683) < 0.03] = np.nan
    scan = Scan(0, "laser", float(angles[0]), float(angles[1] - angles[0]), 0.02, 20.0, ranges)
    c = cluster_legs(scan, join_m=0.13, window_beams=3, min_points=1, max_range_m=10.0)
    assert len(c) >= 5
    fast = scan_features(scan, c)
    for i, (beams, pts) in enumerate(zip(c.beams, c.points_xy_m, strict=True)):
        right, left = occlusion_flags(scan, beams)
        ref = cluster_features(pts, occluded_right=right, occluded_left=left)
        np.testing.assert_allclose(fast[i], ref, rtol=1e-6, atol=1e-9, err_msg=f"cluster {i}")


def test_a_subset_of_clusters_keeps_each_ones_features_and_renumbers_the_labels() -> None:
    angles = np.radians(np.linspace(-120, 120, 683))
    ranges = np.full(683, 4.0)
    for centre in (60, 200, 330, 420, 600):
        ranges[centre - 8:centre + 8] = 1.0 + centre / 300
    scan = Scan(0, "laser", float(angles[0]), float(angles[1] - angles[0]), 0.02, 20.0, ranges)
    c = cluster_legs(scan, join_m=0.13, window_beams=3, min_points=3, max_range_m=10.0)
    keep = np.array([3, 1])
    sub = c.subset(keep)
    assert len(sub) == 2
    np.testing.assert_array_equal(sub.sizes, c.sizes[keep])
    np.testing.assert_array_equal(sub.labels[c.labels == 3], 0)
    np.testing.assert_array_equal(sub.labels[c.labels == 1], 1)
    assert set(sub.labels[(c.labels != 1) & (c.labels != 3)]) == {-1}
    np.testing.assert_allclose(scan_features(scan, sub), scan_features(scan, c)[keep])


def test_a_stray_return_does_not_split_a_cluster() -> None:
    # a far return between two near ones: the near points link over it (window 3), the stray
    # point stands alone; with window 1 the near run splits in two
    scan = scan_of([2.0, 2.0, 2.0, 4.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0])
    c = cluster_legs(scan, join_m=0.13, window_beams=3, min_points=1, max_range_m=10.0)
    assert [b.tolist() for b in c.beams] == [[0, 1, 2, 4, 5, 6], [3], [7, 8, 9]]
    one = cluster_legs(scan, join_m=0.13, window_beams=1, min_points=1, max_range_m=10.0)
    assert [b.tolist() for b in one.beams] == [[0, 1, 2], [3], [4, 5, 6], [7, 8, 9]]
