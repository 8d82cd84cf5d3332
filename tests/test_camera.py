"""C_p through the rig (DESIGN 5.3), histograms and missing-camera rules (5.1), safe TrackerMIL."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from replay.config import LrfImageConfig, MilParams
from replay.lrf_image import laser_to_px
from replay.rig import load_profile
from replay.trackers.base import Box
from replay.trackers.camera import (
    CpBoxes,
    HsImage,
    SafeMil,
    c_p_boxes,
    camera_terms,
    corr,
    corr_rows,
    hs_hist,
    mil_params,
)

RIG = load_profile("tiago-webcam")  # laser (0.202, 0, 0.1), camera (0.2, 0, 0.4), 640x480, 60 deg
LRF = LrfImageConfig()
F = 320 / math.tan(math.radians(30))  # focal length in px: (640 / 2) / tan(60 deg / 2)


def boxes_at(xy_laser_m: list[tuple[float, float]], width_m: float = 0.5,
             height_m: float = 1.0) -> CpBoxes:
    px = laser_to_px(np.array(xy_laser_m), LRF)
    return c_p_boxes(px, RIG, LRF, person_width_m=width_m, person_height_m=height_m)


def test_c_p_matches_a_hand_computed_pinhole_box() -> None:
    b = boxes_at([(2.0, 0.0)])
    # Ground point in base_footprint: (0.202 + 2.0, 0, 0); the camera is at (0.20, 0, 0.40).
    depth = 0.202 + 2.0 - 0.20
    u_left, u_right = 320 - F * 0.25 / depth, 320 + F * 0.25 / depth  # +-0.25 m across the ray
    v_top, v_bottom = 240 - F * (1.0 - 0.40) / depth, 240 + F * 0.40 / depth  # z = 1.0 and 0
    x0, y0 = math.floor(u_left), math.floor(v_top)
    assert b.valid.tolist() == [True]
    assert b.box(0) == Box(x0, y0, math.ceil(u_right) - x0, math.ceil(v_bottom) - y0)


def test_c_p_rectangle_faces_the_camera_ray() -> None:
    # A point about 18 deg to the left: the rectangle is perpendicular to the ray, so its corners
    # are at different depths; project them by hand.
    gx, gy = 0.202 + 1.5, 0.5  # ground point in base
    ray = np.array([gx - 0.20, gy])
    perp = np.array([-ray[1], ray[0]]) / np.linalg.norm(ray)
    us, vs = [], []
    for side in (+1, -1):
        cx, cy = np.array([gx, gy]) + side * 0.25 * perp
        for z in (0.0, 1.0):
            depth, right, down = cx - 0.20, -cy, 0.40 - z
            us.append(320 + F * right / depth)
            vs.append(240 + F * down / depth)
    b = boxes_at([(1.5, 0.5)])
    x0, y0 = max(0, math.floor(min(us))), max(0, math.floor(min(vs)))
    assert b.box(0) == Box(x0, y0, min(640, math.ceil(max(us))) - x0,
                           min(480, math.ceil(max(vs))) - y0)


def test_c_p_empty_cases() -> None:
    b = boxes_at([
        (-1.0, 0.0),  # behind the camera
        (0.0, 0.0),  # 0.202 - 0.20 = 0.002 m in front of the camera < 0.1 m
        (0.5, 2.4),  # far outside the field of view
        (1.0, 0.0),  # a normal point, for contrast
    ])
    assert b.valid.tolist() == [False, False, False, True]
    assert b.box(0) is None
    assert b.xywh[0].tolist() == [0, 0, 0, 0]


def test_c_p_empty_when_clipping_keeps_under_a_quarter() -> None:
    # At depth z, the box half-width is F * 0.25 / z around u = 320 - F * y / z. Put the centre
    # just beyond the right image edge: less than half of the box stays -> clipped share < 50%.
    x = 2.0
    depth = 0.202 + x - 0.20
    half_w = F * 0.25 / depth
    # Keep a share s of the width: u_left = 640 - s * 2 * half_w, so -F * y / z = 320 - ...
    def y_keeping(share: float) -> float:
        u_left = 640 - share * 2 * half_w
        return -(u_left + half_w - 320) * depth / F
    b = boxes_at([(x, y_keeping(0.20)), (x, y_keeping(0.30))])
    assert b.valid.tolist() == [False, True]


def test_histogram_index_image_equals_opencv_hist() -> None:
    rng = np.random.default_rng(0)
    bgr = (rng.random((48, 64, 3)) * 255).astype(np.uint8)
    for x, y, w, h in [(0, 0, 64, 48), (3, 5, 17, 11)]:
        np.testing.assert_array_equal(HsImage(bgr).hist((x, y, w, h)),
                                      hs_hist(bgr[y : y + h, x : x + w]))
        # stride 2: exactly the pixels with even row and column inside the box
        rows = [r for r in range(y, y + h) if r % 2 == 0]
        cols = [c for c in range(x, x + w) if c % 2 == 0]
        np.testing.assert_array_equal(HsImage(bgr, 2).hist((x, y, w, h)),
                                      hs_hist(np.ascontiguousarray(bgr[np.ix_(rows, cols)])))
    h = hs_hist(bgr)
    assert h.shape == (30, 32)
    assert float(h.min()) == 0.0
    assert float(h.max()) == 1.0
    assert corr(h, h) == pytest.approx(1.0)


def test_correlation_is_opencvs_histcmp_correl() -> None:
    rng = np.random.default_rng(1)
    bgr = (rng.random((60, 80, 3)) * 255).astype(np.uint8)
    hs = HsImage(bgr)
    boxes = np.array([[0, 0, 40, 30], [10, 5, 50, 50], [30, 20, 50, 40]])
    rows = hs.hists(boxes)
    ref = hs.hist((5, 5, 30, 30))
    expected = [cv2.compareHist(r.astype(np.float32), ref.astype(np.float32).reshape(-1),
                                cv2.HISTCMP_CORREL) for r in rows]
    np.testing.assert_allclose(corr_rows(rows, ref), expected, atol=1e-6)
    # A constant histogram: OpenCV's convention is 1.
    assert corr_rows(np.zeros((1, 960)), ref)[0] == 1.0


def two_colour_image() -> np.ndarray:
    img = np.zeros((480, 640, 3), np.uint8)
    img[:, :320] = (200, 40, 40)  # blue-ish left half
    img[:, 320:] = (40, 40, 200)  # red-ish right half
    img[::7, :] //= 2  # some saturation/value spread
    return img


def test_missing_camera_rules() -> None:
    img = two_colour_image()
    hs = HsImage(img)
    boxes = CpBoxes(np.array([[10, 10, 100, 100], [400, 10, 100, 100], [0, 0, 0, 0]]),
                    np.array([True, True, False]))
    s = hs.hist((10, 10, 100, 100))  # the sample: blue
    tau = hs.hist((20, 20, 100, 100))  # the camera tracker is on blue too

    # No image: n6 = n7 = 0 for every candidate.
    assert camera_terms(None, boxes, s, tau, 0.8).tolist() == [[0, 0]] * 3
    # With an image and C_tau: blue matches (n6 = |1 - 1| = 0, n7 = 0); red does not; an
    # empty C_p costs n6 = n7 = 1.
    t = camera_terms(hs, boxes, s, tau, 0.8)
    red = hs.hist((400, 10, 100, 100))
    assert t[0].tolist() == pytest.approx([0.0, 0.0], abs=1e-6)
    assert t[1, 0] == pytest.approx(abs(corr(s, tau) - corr(red, tau)))
    assert t[1, 1] == 1.0
    assert t[2].tolist() == [1.0, 1.0]
    # No C_tau: n6 = 0, n7 still compares with S; the empty-C_p rule still wins.
    t = camera_terms(hs, boxes, s, None, 0.8)
    assert t.tolist() == [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0]]


def test_mil_params_are_the_papers() -> None:
    p = mil_params(MilParams())
    assert (p.samplerInitInRadius, p.samplerSearchWinSize, p.samplerInitMaxNegNum) == (3, 25, 65)
    assert (p.samplerTrackInRadius, p.samplerTrackMaxPosNum, p.samplerTrackMaxNegNum) == (
        4, 100000, 65)
    assert p.featureSetNumFeatures == 250


def test_safe_mil_never_raises() -> None:
    img = cv2.GaussianBlur(two_colour_image(), (5, 5), 2)
    mil = SafeMil(MilParams())
    assert mil.update(img) is None  # no tracker yet
    assert not mil.start(img, Box(0, 0, 0, 10))  # empty box
    assert not mil.start(img, Box(0, -10, 100, 500))  # taller than the image
    assert not mil.active
    assert mil.start(img, Box(250, 150, 140, 200))
    rect = mil.update(img)
    assert rect is not None
    assert not mil.start(img, Box(600, 0, 100, 480))  # refused: keeps the previous tracker
    assert mil.active
    assert mil.update(img) is not None
