"""Rig geometry: the built-in profile, transforms and the pinhole projection checked by hand."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from replay.errors import ConfigError
from replay.rig import Transform, load_profile


def test_tiago_profile_projects_a_point_ahead_to_the_principal_point() -> None:
    rig = load_profile("tiago-webcam")
    assert rig.source == "profile:tiago-webcam"
    f = 320 / math.tan(math.radians(30))  # 60 deg horizontal FOV over 640 px
    assert rig.camera.K[0, 0] == pytest.approx(f)
    # A point 2 m ahead of the camera at its own height lands on the principal point.
    uv = rig.camera.project(rig.base_to_optical(np.array([[2.2, 0.0, 0.4]])))
    np.testing.assert_allclose(uv, [[320.0, 240.0]])
    # 0.5 m to the left and on the floor: u = 320 - f*0.5/2, v = 240 + f*0.4/2.
    uv = rig.camera.project(rig.base_to_optical(np.array([[2.2, 0.5, 0.0]])))
    np.testing.assert_allclose(uv, [[320 - f * 0.5 / 2, 240 + f * 0.4 / 2]])


def test_laser_to_base_and_back() -> None:
    rig = load_profile("tiago-webcam")
    xyz = rig.laser_to_base(np.array([[1.0, -0.5]]))
    np.testing.assert_allclose(xyz, [[1.202, -0.5, 0.10]])
    np.testing.assert_allclose(rig.base_to_laser(xyz), [[1.0, -0.5]])


def test_quaternion_and_rpy_agree() -> None:
    yaw = 0.7
    a = Transform.from_rpy([1, 2, 3], [0, 0, yaw])
    b = Transform.from_quaternion([1, 2, 3], [0, 0, math.sin(yaw / 2), math.cos(yaw / 2)])
    np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-12)
    assert a.yaw_rad == pytest.approx(yaw)
    np.testing.assert_allclose(
        a.inverse_apply(a.apply(np.array([[0.3, 0.2, 0.1]]))), [[0.3, 0.2, 0.1]]
    )


def test_rig_toml_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such rig profile"):
        load_profile(tmp_path / "nope.toml")
    bad = tmp_path / "rig.toml"
    bad.write_text("[camera]\nwidth = 320\nheight = 240\nfx = 300\n")  # no [laser]
    with pytest.raises(ConfigError, match=r"rig\.toml: bad rig definition"):
        load_profile(bad)
    good = tmp_path / "good.toml"
    good.write_text(
        "[laser]\nxyz = [0.1, 0, 0.2]\n[camera]\nxyz = [0, 0, 1]\nwidth = 320\nheight = 240\n"
        "fx = 300\n"
    )
    rig = load_profile(good)
    assert rig.camera.K[0, 0] == 300
    assert rig.camera.K[0, 2] == 160
    assert rig.source == f"file:{good}"
