"""The rig from /tf when a recording has no /tf_static, the warning when a profile stands in,
and rig TOML files without a camera."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from replay.config import FramesConfig
from replay.frames import open_frames
from replay.rig import load_profile
from replay.writers import BagFormat, RecordingWriter
from tests.bags import ANGLE_INC, ANGLE_MIN, NS, T0_NS, person_ranges

YAW = math.radians(42.0)


def laser_on_tf(path: Path, *, moving: bool = False, scans: int = 10) -> Path:
    """Scans in ``laser`` plus /tf with odom->base_footprint and base_footprint->laser at
    (0.85, 0.235) m, 42 deg yaw (``moving``: the mount's x changes every message)."""
    with RecordingWriter(path, BagFormat.MCAP) as w:
        m = w.msgs
        w.add_topic("/scan", "sensor_msgs/msg/LaserScan")
        w.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        q = (0.0, 0.0, math.sin(YAW / 2), math.cos(YAW / 2))
        for i in range(scans):
            t = T0_NS + i * NS // 10
            x = 0.85 + (0.01 * i if moving else 0.0)
            w.write("/tf", t, m.tf([(t, "odom", "base_footprint", (0.1 * i, 0, 0), (0, 0, 0, 1)),
                                    (t, "base_footprint", "laser", (x, 0.235, 0.3), q)]))
            w.write("/scan", t + 1000, m.laser_scan(
                t + 1000, "laser", angle_min=ANGLE_MIN, angle_increment=ANGLE_INC,
                range_min=0.02, range_max=5.6, ranges=person_ranges(i)))
    return path


def test_laser_mount_comes_from_tf_when_static_there(tmp_path: Path) -> None:
    with open_frames(laser_on_tf(tmp_path / "tf.mcap"), FramesConfig()) as fs:
        rig = fs.meta.rig
    assert rig.source.startswith("tf+")
    assert rig.laser_frame == "laser"
    np.testing.assert_allclose(rig.laser_in_base.translation, [0.85, 0.235, 0.3], atol=1e-9)
    assert rig.laser_in_base.yaw_rad == pytest.approx(YAW)
    # A return 1 m straight ahead of the laser: (0.85 + cos 42, 0.235 + sin 42) in the base.
    xyz = rig.laser_to_base(np.array([[1.0, 0.0]]))[0]
    assert xyz[0] == pytest.approx(0.85 + 0.7431448, abs=1e-6)
    assert xyz[1] == pytest.approx(0.235 + 0.6691306, abs=1e-6)


def test_moving_mount_is_not_taken_and_the_profile_is_named(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    moving = laser_on_tf(tmp_path / "moving.mcap", moving=True)
    with caplog.at_level(logging.WARNING, logger="replay"), open_frames(moving,
                                                                          FramesConfig()) as fs:
        rig = fs.meta.rig
    assert rig.source == "profile:tiago-webcam"
    np.testing.assert_allclose(rig.laser_in_base.translation, [0.202, 0.0, 0.10])
    warned = [r.getMessage() for r in caplog.records if "laser frame laser" in r.getMessage()]
    assert len(warned) == 1
    assert "profile:tiago-webcam" in warned[0]


def test_explicit_rig_wins_without_warning(tmp_path: Path,
                                           caplog: pytest.LogCaptureFixture) -> None:
    rec = laser_on_tf(tmp_path / "m.mcap", moving=True)
    with caplog.at_level(logging.WARNING, logger="replay"), open_frames(
            rec, FramesConfig(rig="tiago-webcam")) as fs:
        assert fs.meta.rig.source == "profile:tiago-webcam"
    assert not caplog.records


def test_rig_toml_without_camera_loads(tmp_path: Path) -> None:
    toml = tmp_path / "laser_only.toml"
    toml.write_text('[laser]\nframe_id = "laser"\nxyz = [0.85, 0.235, 0.3]\n'
                    f"rpy = [0.0, 0.0, {YAW!r}]\n")
    rig = load_profile(toml)
    assert rig.laser_frame == "laser"
    assert rig.laser_in_base.yaw_rad == pytest.approx(YAW)
    assert (rig.camera.width, rig.camera.height) == (640, 480)  # the built-in camera stands in
    with open_frames(laser_on_tf(tmp_path / "m.mcap", moving=True),
                     FramesConfig(rig=str(toml))) as fs:
        assert fs.meta.rig.source == f"file:{toml}"
