"""mu without odometry: l and L are scored times (mu_basis time); with odometry nothing changes."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from replay.config import ScoringConfig
from replay.scoring import mu, score_run

NS = 1_000_000_000
T0 = 1_600_000_000 * NS
CFG = ScoringConfig()  # fp_radius_m 0.75, lost_timeout_s 2.0
NAN = math.nan


def table(*, odometry: bool) -> pd.DataFrame:
    """Ten frames at 1 Hz; truth on frames 2..9 at (2, 0); the estimate is right on 2..6,
    0.9 m off (a false positive) on 7, right again after. Robot pose NaN without odometry."""
    n = 10
    est_x = np.array([NAN, NAN, 2.0, 2.1, 2.0, 1.9, 2.0, 2.9, 2.0, 2.0])
    truth_x = np.array([NAN, NAN] + [2.0] * 8)
    robot = np.arange(n) * 0.5 if odometry else np.full(n, NAN)
    return pd.DataFrame({
        "frame": np.arange(n), "stamp_ns": T0 + np.arange(n) * NS,
        "target_x_m": est_x, "target_y_m": np.zeros(n),
        "odom_x_m": est_x, "odom_y_m": np.zeros(n),
        "truth_x_m": truth_x + (robot if odometry else 0.0), "truth_y_m": np.zeros(n),
        "robot_x_m": robot, "robot_y_m": np.zeros(n) if odometry else np.full(n, NAN),
        "others_x_m": [[] for _ in range(n)], "others_y_m": [[] for _ in range(n)],
    }).assign(odom_x_m=lambda d: d.odom_x_m + (robot if odometry else 0.0))


def test_without_odometry_l_and_L_are_times() -> None:
    s = score_run(table(odometry=False), CFG)
    p = s.paper
    assert p["mu_basis"] == "time"
    assert p["ended_by"] == "false_positive"
    # scored frames 2..9; the run ends at frame 7: l = 7 - 2 s, L = 9 - 2 s
    assert p["l_s"] == pytest.approx(7 - 2)
    assert p["L_s"] == pytest.approx(9 - 2)
    assert p["l_m"] is None
    assert p["L_m"] is None
    assert "mu_basis time" in s.note
    group = mu([{**p, "scored": True}])
    assert group["mu_basis"] == "time"
    assert group["sum_l_s"] == pytest.approx(5.0)
    assert group["sum_L_s"] == pytest.approx(7.0)
    assert group["mu"] == pytest.approx(0.5 * (1 + 5 / 7 - 1 / 1))


def test_with_odometry_nothing_changes() -> None:
    s = score_run(table(odometry=True), CFG)
    p = s.paper
    assert p["mu_basis"] == "distance"
    # truth walks 0.5 m per frame from frame 2: l = 5 * 0.5 m, L = 7 * 0.5 m
    assert p["l_m"] == pytest.approx(5 * 0.5)
    assert p["L_m"] == pytest.approx(7 * 0.5)
    group = mu([{**p, "scored": True}])
    assert group["mu_basis"] == "distance"
    assert group["mu"] == pytest.approx(0.5 * (1 + 2.5 / 3.5 - 1 / 1))
    assert "sum_l_s" not in group


def test_a_group_with_a_time_run_uses_times_for_all() -> None:
    a = {**score_run(table(odometry=False), CFG).paper, "scored": True}
    b = {**score_run(table(odometry=True), CFG).paper, "scored": True}
    group = mu([a, b])
    assert group["mu_basis"] == "time"
    assert group["mu"] == pytest.approx(0.5 * (1 + (5 + 5) / (7 + 7) - 2 / 2))


def test_corpus_groups_carry_the_basis() -> None:
    from replay.corpus import aggregate

    row = {"tracker": "t", **score_run(table(odometry=False), CFG).paper, "scored": True}
    agg = aggregate([row], None)["t"]["all"]
    assert agg["mu_basis"] == "time"
    assert agg["sum_L_s"] == pytest.approx(7.0)
