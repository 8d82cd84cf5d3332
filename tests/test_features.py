"""Features n0..n5 and rho on hand-drawn patches (DESIGN 5.1, 5.2); expected values by hand."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from replay.config import Alg1Config, N0Columns
from replay.lrf_image import lrf_patch
from replay.trackers.features import (
    PatchFeatures,
    n0_distance,
    patch_features,
    rho,
    rho_terms,
    sunflower_offsets,
)

D = 75
CFG = Alg1Config()

# Two leg arcs: the near sides of two legs. Forward is down, so an arc's middle has the lowest row.
LEG_A = {10: 40, 11: 38, 12: 37, 13: 37, 14: 37, 15: 38, 16: 40}  # column: f
LEG_B = {30: 42, 31: 40, 32: 39, 33: 40, 34: 42}


def blank() -> np.ndarray:
    return np.zeros((D, D), np.uint8)


def legs() -> np.ndarray:
    p = blank()
    for col, row in {**LEG_A, **LEG_B}.items():
        p[row, col] = 1
        p[row + 4, col] = 1  # a far-side pixel: f keeps only the lowest row
    return p


def feats(*patches: np.ndarray, cfg: Alg1Config = CFG) -> PatchFeatures:
    return patch_features(np.stack(patches), cfg)


def n_of(p: np.ndarray) -> list[float]:
    return feats(p).n[0].tolist()


def test_horizontal_line_is_a_wall() -> None:
    p = blank()
    p[30, 5:60] = 1  # columns 5..59
    f = feats(p)
    assert f.f[0, 5:60].tolist() == [30] * 55
    assert f.f[0, :5].tolist() == [0] * 5
    # n1: constant, no minimum; n2: the two ends (4|5 and 59|60); n3 = 60 - 5; n4 = 30 - 30
    assert n_of(p) == [0, 2, 60 - 5, 0, 1]


def test_diagonal_line_is_a_wall() -> None:
    p = blank()
    cv2.line(p, (5, 10), (54, 59), 1)  # (x, y): a 45-degree line, f(x) = x + 5 on x = 5..54
    f = feats(p)
    np.testing.assert_array_equal(f.f[0, 5:55], np.arange(5, 55) + 5)
    # |pearson(x, x + 5)| = 1 >= 0.9; steps of 1 px are not jumps (jump_px = 2)
    assert n_of(p) == [0, 2, 55 - 5, 59 - 10, 1]


def test_two_leg_arcs() -> None:
    p = legs()
    f = feats(p)
    for col, row in {**LEG_A, **LEG_B}.items():
        assert f.f[0, col] == row
    n1, n2, n3, n4, n5 = n_of(p)
    assert n1 == 1 + 1  # the 37-plateau of leg A (merged) and the 39 of leg B
    assert n2 == 2 + 2  # each arc starts and ends once; in-arc steps are <= 2 px
    assert n3 == len(LEG_A) + len(LEG_B)
    assert n4 == 42 - 37
    xs = np.array(sorted({**LEG_A, **LEG_B}))
    r = np.corrcoef(xs, [{**LEG_A, **LEG_B}[x] for x in xs])[0, 1]
    assert abs(r) < 0.9
    assert n5 == 0


def test_minima_rules() -> None:
    p = blank()
    # One run: 20, 10, 10, 20 (a merged plateau minimum), then a run ending low: 30, 25.
    for col, row in {0: 20, 1: 10, 2: 10, 3: 20, 5: 30, 6: 25}.items():
        p[row, col] = 1
    n1, n2, *_ = n_of(p)
    assert n1 == 1  # the end of a run (25) is not a minimum
    # |10-20| > 2 twice, |20-10| > 2 ... : x=0,2 in run 1; 3|4 and 4|5 edges; |25-30| > 2; 6|7 edge
    assert n2 == 2 + 2 + 1 + 1
    # A step inside a run that is not a minimum: 20, 10, 10, 5 -> no minimum
    q = blank()
    for col, row in {0: 20, 1: 10, 2: 10, 3: 5}.items():
        q[row, col] = 1
    assert n_of(q)[0] == 0


def test_empty_patch() -> None:
    f = feats(blank())
    assert f.f[0].tolist() == [0] * D
    assert not f.support.any()
    assert n_of(blank()) == [0, 0, 0, 0, 0]


def test_short_line_is_not_a_wall() -> None:
    p = blank()
    p[30, 5:14] = 1  # |U| = 9 < line_min_px = 10
    assert n_of(p)[4] == 0


def test_patch_at_the_image_edge_is_zero_padded() -> None:
    img = np.zeros((500, 500), np.uint8)
    img[2, 0:20] = 1  # a line along the top edge, columns 0..19
    p = lrf_patch(img, (0, 0), D)  # patch row = image row + 37, patch col = image col + 37
    f = feats(p)
    assert f.support[0].tolist() == [37 <= c < 37 + 20 for c in range(D)]
    assert f.f[0, 37:57].tolist() == [2 + 37] * 20
    assert f.f[0, :37].tolist() == [0] * 37  # the zero padding left of the image
    assert n_of(p) == [0, 2, 20, 0, 1]  # edges 36|37 and 56|57


def test_rho_on_two_known_points() -> None:
    ref = feats(legs())
    wall = blank()
    wall[30, 5:60] = 1
    cand = feats(wall)
    camera = np.array([[0.5, 1.0]])  # n6, n7
    # all: max |f_P - f_C| = 30 (a wall column where the legs are empty); legs vs line:
    #   |2-0| + |4-2| + |12-55| + |5-0| + |0-1| + n6 + n7
    expected_all = 30 + 2 + 2 + 43 + 5 + 1 + 0.5 + 1.0
    assert rho(ref, cand, camera, CFG)[0] == pytest.approx(expected_all)
    # common: only the 12 leg columns (all inside 5..59); the largest is |42 - 30| = 12
    common = dataclasses.replace(CFG, n0_columns=N0Columns.COMMON)
    assert rho(ref, cand, camera, common)[0] == pytest.approx(12 + 2 + 2 + 43 + 5 + 1 + 1.5)
    # Weights multiply their own term only.
    weighted = dataclasses.replace(CFG, lambda_3=0.5, lambda_6=10.0)
    assert rho(ref, cand, camera, weighted)[0] == pytest.approx(expected_all - 43 / 2 + 9 * 0.5)
    terms = rho_terms(ref, cand, camera, CFG)[0]
    assert terms.tolist() == [30, 2, 2, 43, 5, 1, 0.5, 1.0]
    # rho(P, P) = 0
    assert rho(ref, ref, np.zeros((1, 2)), CFG)[0] == 0.0


def test_n0_common_with_no_shared_column_costs_d() -> None:
    ref = feats(legs())
    other = blank()
    other[20, 50:70] = 1  # columns 50..69 share nothing with the legs' columns
    assert n0_distance(ref, feats(other), N0Columns.COMMON)[0] == D
    assert n0_distance(ref, feats(other), N0Columns.ALL)[0] == 42  # leg B's column 30 vs empty


def test_vectorised_over_candidates_equals_one_by_one() -> None:
    rng = np.random.default_rng(7)
    stack = (rng.random((40, D, D)) < 0.004).astype(np.uint8)
    stack[5] = legs()
    stack[6] = 0
    together = patch_features(stack, CFG)
    for i in range(len(stack)):
        alone = patch_features(stack[i : i + 1], CFG)
        np.testing.assert_array_equal(together.n[i], alone.n[0])
        np.testing.assert_array_equal(together.f[i], alone.f[0])


def test_candidate_pattern() -> None:
    k, eps = 100, 75.0
    o = sunflower_offsets(k, eps)
    assert o.shape == (k, 2)
    assert o.dtype == np.int64
    assert np.all(np.hypot(o[:, 0], o[:, 1]) <= eps)
    assert len(np.unique(o, axis=0)) == k
    np.testing.assert_array_equal(o, sunflower_offsets(k, eps))  # deterministic
    # i = 1: r = 75 * sqrt(0.5 / 100), angle = pi * (3 - sqrt(5)) (the golden angle)
    r1, a1 = 75 * np.sqrt(0.5 / 100), np.pi * (3 - np.sqrt(5))
    assert o[0].tolist() == [round(r1 * np.cos(a1)), round(r1 * np.sin(a1))]
    # The pattern covers the disc: the farthest point is near the rim, the mean near the centre.
    assert np.hypot(o[:, 0], o[:, 1]).max() > 0.95 * eps
    assert np.abs(o.mean(axis=0)).max() < 3
