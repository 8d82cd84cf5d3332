"""The robot-centred top-down map (replay.rerun_follow), read back from the .rrd: the robot sits
at the origin on every frame while it drives a curve in odom, and the people keep their place
relative to it."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun.blueprint as rrb
from test_rerun_log import Rrd, _frames, _meta

from replay.blueprint import FOLLOW_BOUNDS_M, top_down_view
from replay.rerun_follow import VIEW, odom_to_view
from replay.rerun_log import RerunSink
from replay.sinks import ScoredStep
from replay.types import Frame, Pose2D, Truth

#: The robot drives a left-hand curve: 0.4 m a frame while turning 0.3 rad a frame.
STEP_M, TURN_RAD = 0.4, 0.3
#: The target walks 1.5 m straight ahead of the robot, 0.5 m to its left.
AHEAD_M, LEFT_M = 1.5, 0.5
OTHER_ODOM = (3.0, 1.0)


def _pose(i: int) -> Pose2D:
    x = y = yaw = 0.0
    for _ in range(i):
        x, y = x + STEP_M * math.cos(yaw), y + STEP_M * math.sin(yaw)
        yaw += TURN_RAD
    return Pose2D(x, y, yaw)


def _curve() -> list[tuple[Frame, dict[str, ScoredStep]]]:
    out = []
    for frame, steps in _frames():
        pose = _pose(frame.index)
        target = pose.to_odom(np.array([[AHEAD_M, LEFT_M]]))[0]
        truth = Truth((float(target[0]), float(target[1])), np.array([OTHER_ODOM]))
        moved = dataclasses.replace(frame, pose=pose, truth=truth)
        est = {t: dataclasses.replace(s, odom_xy_m=(float(target[0]), float(target[1])))
               for t, s in steps.items()}
        out.append((moved, est))
    return out


def write_rrd(path: Path, frames: Sequence[tuple[Frame, dict[str, ScoredStep]]],
              summary: Mapping[str, Any]) -> Path:
    """A run of ``frames`` (test_rerun_log's trackers and rig) logged to ``path``."""
    sink = RerunSink(rrd_path=path)
    sink.open(_meta())
    for frame, steps in frames:
        sink.frame(frame, steps)
    sink.close(summary)
    return path


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Rrd:
    return Rrd(write_rrd(tmp_path_factory.mktemp("follow") / "replay.rrd", _curve(),
                         {"trackers": {}}))


def _transforms(rrd: Rrd) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """frame -> (M, t) of ``follow/odom`` as the viewer reads it (Rerun stores column-major)."""
    tab = rrd.table("/follow/odom")
    mats = next(n for n in tab.column_names if n.endswith("mat3x3"))
    trans = next(n for n in tab.column_names if n.endswith("translation"))
    out = {}
    for f, m, t in zip(tab.column("frame").to_pylist(), tab.column(mats).to_pylist(),
                       tab.column(trans).to_pylist(), strict=True):
        out[f] = (np.array(m[0]).reshape(3, 3).T, np.array(t[0]))
    return out


def test_robot_sits_at_the_origin_of_the_follow_view_while_it_moves(rrd: Rrd) -> None:
    tfs = _transforms(rrd)
    robot_odom = [np.array(v[0]) for v in rrd.column("/follow/odom/path/robot", "positions")]
    assert len(tfs) == len(robot_odom) == 6
    # the robot really moved in odom: about 1.8 m and 1.5 rad along the curve
    assert np.hypot(*(robot_odom[-1] - robot_odom[0])) > 1.5
    for i in (1, 3, 5):
        m, t = tfs[i]
        p = np.array([*robot_odom[i], 0.0])
        assert m @ p + t == pytest.approx(np.zeros(3), abs=1e-4), i
        # heading up the screen (view -y): a point 1 m ahead of the robot lands at (0, -1)
        pose = _pose(i)
        ahead = np.array([pose.x_m + math.cos(pose.yaw_rad), pose.y_m + math.sin(pose.yaw_rad), 0])
        assert m @ ahead + t == pytest.approx([0.0, -1.0, 0.0], abs=1e-4), i


def test_people_keep_their_place_around_the_robot(rrd: Rrd) -> None:
    tfs = _transforms(rrd)
    targets = [np.array(v[0]) for v in rrd.column("/follow/odom/truth/target", "positions")]
    estimates = [np.array(v[0]) for v in rrd.column("/follow/odom/alg1/estimate", "positions")]
    others = [np.array(v[0]) for v in rrd.column("/follow/odom/truth/others", "positions")]
    for i in (0, 2, 4, 5):
        m, t = tfs[i]
        # 1.5 m ahead is 1.5 m up, 0.5 m left is 0.5 m left: (-0.5, -1.5) in the view
        for xy in (targets[i], estimates[i]):
            assert m @ np.array([*xy, 0.0]) + t == pytest.approx([-LEFT_M, -AHEAD_M, 0.0],
                                                                  abs=1e-4)
        # the other person stands still in odom, so it moves in the view as the robot turns
        assert others[i] == pytest.approx(OTHER_ODOM)
    seen = [tfs[i][0] @ np.array([*OTHER_ODOM, 0.0]) + tfs[i][1] for i in (0, 5)]
    assert np.hypot(*(seen[1] - seen[0])[:2]) > 1.0


def test_robot_drawings_and_scan_are_in_the_robot_frame(rrd: Rrd) -> None:
    robot = rrd.table("/follow/robot")
    mat = next(n for n in robot.column_names if n.endswith("mat3x3"))
    assert pytest.approx(VIEW) == np.array(robot.column(mat).to_pylist()[0][0]).reshape(3, 3).T
    scan = [np.array(v) for v in rrd.column("/follow/robot/scan", "positions")]
    # the synthetic person 1.2 m ahead of the laser is in every frame's scan, ahead of the robot
    assert all(np.min(np.abs(s[:, 1])) < 0.05 and np.any(np.abs(s[:, 0] - 1.2) < 0.6)
               for s in scan)
    assert "/follow/robot/camera_wedge" in rrd.chunks
    assert "/follow/robot/body" in rrd.chunks


def test_odom_to_view_without_a_pose_is_the_view_mapping() -> None:
    m, t = odom_to_view(None)
    assert m == pytest.approx(VIEW)
    assert t == pytest.approx(np.zeros(3))
    # base +y (left) is view -x (left on the screen); the mapping mirrors, as the view's y is down
    assert VIEW @ np.array([0.0, 1.0, 0.0]) == pytest.approx([-1.0, 0.0, 0.0])
    assert np.linalg.det(VIEW) == pytest.approx(-1.0)


def test_top_down_view_is_a_fixed_window_on_the_follow_tree() -> None:
    view = top_down_view(["alg1", "fusion"])
    assert isinstance(view, rrb.Spatial2DView)
    assert str(view.origin).strip("/") == "follow"
    assert "VisualBounds2D" in view.properties
    (x0, x1), (y0, y1) = FOLLOW_BOUNDS_M
    assert x0 < 0 < x1
    assert y0 < 0 < y1
    assert x1 - x0 <= 10
    assert y1 - y0 <= 10
    # the trails: the robot's, the people's and each tracker's
    assert {str(p).strip("/") for p in view.visualizer_overrides} == {
        "follow/odom/path/robot", "follow/odom/path/truth", "follow/odom/path/others",
        "follow/odom/path/alg1", "follow/odom/path/fusion"}
