"""CLEAR MOT through py-motmetrics, against a small case counted by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from replay.clear_mot import aggregate, clear_mot, hypotheses
from replay.trackers.base import PersonTrack, State, TrackStep

NAN = math.nan


def table() -> pd.DataFrame:
    """Five frames: target truth T at (0, 0), another person O (id 9) at (3, 0).

    f0: track 1 (target) 0.1 m from T, track 2 0.2 m from O         -> 2 matches
    f1: track 1 (target) 0.3 m from T, nothing near O               -> 1 match, 1 miss
    f2: track 1 0.1 m from O, track 3 (target) 0.4 m from T         -> 2 identity switches
    f3: no O; track 3 (target) on T, track 5 far from everybody     -> 1 match, 1 false positive
    f4: no truth at all (left out)
    """
    rows = [
        ((0.0, 0.0), [(3.0, 0.0)], [(1, 0.1, 0.0, True), (2, 3.2, 0.0, False)]),
        ((0.0, 0.0), [(3.0, 0.0)], [(1, 0.3, 0.0, True)]),
        ((0.0, 0.0), [(3.0, 0.0)], [(1, 3.1, 0.0, False), (3, 0.0, 0.4, True)]),
        ((0.0, 0.0), [], [(3, 0.0, 0.0, True), (5, 5.0, 5.0, False)]),
        ((NAN, NAN), [], [(3, 0.0, 0.0, True)]),
    ]
    return pd.DataFrame({
        "stamp_ns": np.arange(len(rows)) * 100_000_000,
        "truth_x_m": [r[0][0] for r in rows], "truth_y_m": [r[0][1] for r in rows],
        "others_x_m": [[o[0] for o in r[1]] for r in rows],
        "others_y_m": [[o[1] for o in r[1]] for r in rows],
        "others_id": [["9"] * len(r[1]) for r in rows],
        "hyp_id": [[h[0] for h in r[2]] for r in rows],
        "hyp_x_m": [[h[1] for h in r[2]] for r in rows],
        "hyp_y_m": [[h[2] for h in r[2]] for r in rows],
        "hyp_target": [[h[3] for h in r[2]] for r in rows],
    })


def test_target_and_others() -> None:
    m = clear_mot(table())
    assert m["others"] is True
    assert m["objects"] == 2 + 2 + 2 + 1
    assert (m["misses"], m["false_positives"], m["id_switches"]) == (1, 1, 2)
    assert m["mota"] == pytest.approx(1 - (1 + 1 + 2) / 7)
    assert m["motp"] == pytest.approx((0.1 + 0.2 + 0.3 + 0.4 + 0.1 + 0.0) / 6)
    assert m["mot_frames"] == 4


def test_target_only_counts_the_target_hypothesis() -> None:
    m = clear_mot(table(), others=False)
    assert m["objects"] == 4
    assert (m["misses"], m["false_positives"], m["id_switches"]) == (0, 0, 1)  # 1 -> 3 at f2
    assert m["mota"] == pytest.approx(1 - 1 / 4)
    assert m["motp"] == pytest.approx((0.1 + 0.3 + 0.4 + 0.0) / 4)


def test_the_radius_decides_a_match() -> None:
    m = clear_mot(table(), 0.25, others=False)  # 0.3 and 0.4 m are now too far
    # f1: miss + FP; f2: miss + FP; f0 matches track 1, f3 track 3: a switch
    assert (m["misses"], m["false_positives"], m["id_switches"]) == (2, 2, 1)
    assert m["mota"] == pytest.approx(1 - (2 + 2 + 1) / 4)


def test_group_from_summed_counts() -> None:
    a, b = clear_mot(table()), clear_mot(table(), others=False)
    g = aggregate([a, b, {"mota": None, "objects": None}])
    assert g["objects"] == 11
    assert g["mota"] == pytest.approx(1 - (1 + 1 + 2 + 0 + 0 + 1) / 11)
    assert g["motp"] == pytest.approx((1.1 + 0.8) / (6 + 4))


def test_no_truth_gives_nothing() -> None:
    df = table().iloc[[4]]
    assert clear_mot(df)["mota"] is None


def test_hypotheses_of_a_step() -> None:
    def shift(p: np.ndarray) -> np.ndarray:
        return p + np.array([1.0, 0.0])
    plain = TrackStep(0, 0, State.TRACKING, target_xy_m=(2.0, 0.5))
    assert hypotheses(plain, shift) == ((0, 3.0, 0.5, True),)
    assert hypotheses(TrackStep(0, 0, State.SEARCHING), shift) == ()
    tracked = TrackStep(0, 0, State.TRACKING, target_xy_m=(2.0, 0.5), tracks=(
        PersonTrack(4, (2.0, 0.5), is_target=True), PersonTrack(6, (1.0, -1.0))))
    assert hypotheses(tracked, shift) == ((4, 3.0, 0.5, True), (6, 2.0, -1.0, False))
