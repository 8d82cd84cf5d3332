"""LRF_img geometry (DESIGN 4): forward down, left to the right, 1 px = 1 cm, joined returns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from replay.config import LrfImageConfig
from replay.lrf_image import laser_to_px, lrf_image, lrf_patch, patch_stack, px_to_laser
from replay.types import Scan

CFG = LrfImageConfig()  # n = 500 px for 5 m: res = 5.0 / 500 = 0.01 m


def beams_scan(ranges: list[float], angle_min: float, inc: float) -> Scan:
    return Scan(0, "base_laser_link", angle_min, inc, 0.02, 5.6, np.array(ranges, dtype=float))


def test_pixel_convention_forward_down_left_right() -> None:
    # row = n/2 + x/res, col = n/2 + y/res
    px = laser_to_px(np.array([[1.0, 0.0], [0.0, 1.0], [-0.5, -2.0]]), CFG)
    assert px.tolist() == [[250 + 100, 250], [250, 250 + 100], [250 - 50, 250 - 200]]
    back = px_to_laser(px, CFG)
    np.testing.assert_allclose(back, [[1.0, 0.0], [0.0, 1.0], [-0.5, -2.0]], atol=1e-12)


def test_single_returns_and_dropping_outside() -> None:
    # Beams straight ahead (1.2 m), straight left (0.8 m), and an invalid one.
    s = beams_scan([1.2, 0.8, float("nan")], 0.0, math.pi / 2)
    img = lrf_image(s, CFG)
    assert img.dtype == np.uint8
    assert img.shape == (500, 500)
    assert img[250 + 120, 250] == 1
    assert img[250, 250 + 80] == 1
    assert int(img.sum()) == 2  # 1.2 m and 0.8 m apart: not joined
    far = lrf_image(beams_scan([3.0], 0.0, 0.1), CFG)  # x = 3 m > 2.5 m: outside the square
    assert int(far.sum()) == 0


def test_close_returns_are_joined_by_a_line() -> None:
    # Two returns ahead at 1.00 m, bearings +-0.04 rad: 2 * 1.0 * sin(0.04) = 0.080 m apart < 0.10.
    s = beams_scan([1.0, 1.0], -0.04, 0.08)
    img = lrf_image(s, CFG)
    rows, cols = np.nonzero(img)
    # The points land at col 250 -+ 1.0*sin(0.04)/0.01 = 250 -+ 4 and row 250 + 1.0*cos(0.04)/0.01.
    row = 250 + round(100 * math.cos(0.04))
    assert sorted(set(rows.tolist())) == [row]
    assert cols.min() == 250 - 4
    assert cols.max() == 250 + 4
    assert int(img.sum()) == 9  # a 1-px line over cols 246..254

    # 0.3 rad apart at 1 m: 2 * sin(0.15) = 0.30 m > 0.10 m: two separate pixels.
    assert int(lrf_image(beams_scan([1.0, 1.0], -0.15, 0.3), CFG).sum()) == 2


def test_invalid_beam_between_still_joins_neighbours() -> None:
    # Consecutive *valid* returns are joined even across a NaN (dropout) beam.
    s = beams_scan([1.0, float("nan"), 1.0], -0.04, 0.04)
    assert int(lrf_image(s, CFG).sum()) == 9


def test_patch_is_zero_padded_at_the_border() -> None:
    img = np.zeros((500, 500), np.uint8)
    img[0:5, 0:5] = 1
    p = lrf_patch(img, (0, 0), 75)
    assert p.shape == (75, 75)
    # Centre (0, 0): patch row i is image row i - 37, so image rows 0..4 are patch rows 37..41.
    expected = np.zeros((75, 75), np.uint8)
    expected[37:42, 37:42] = 1
    np.testing.assert_array_equal(p, expected)
    # Far outside the image: all zero.
    assert int(lrf_patch(img, (-300, 900), 75).sum()) == 0


@pytest.mark.parametrize("d", [75, 10])
def test_patch_stack_matches_single_crops(d: int) -> None:
    rng = np.random.default_rng(3)
    img = (rng.random((500, 500)) < 0.05).astype(np.uint8)
    centres = np.array([[0, 0], [250, 250], [499, 10], [-20, 260], [520, 520], [-80, -80]])
    stack = patch_stack(img, centres, d)
    assert stack.shape == (len(centres), d, d)
    padded = np.pad(img, 200)
    for (r, c), p in zip(centres, stack, strict=True):
        top, left = r - d // 2 + 200, c - d // 2 + 200
        np.testing.assert_array_equal(p, padded[top : top + d, left : left + d])
