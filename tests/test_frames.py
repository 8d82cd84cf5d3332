"""open_frames: roles, pairing, interpolation, rig sources, clocks, damaged input."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import pytest
from bags import NS, T0_NS, BagSpec, tiago_bag, truncated_copy

from replay.config import Clock, FramesConfig, TopicsConfig
from replay.errors import ReplayError, RoleError
from replay.frames import find_roles, open_frames
from replay.rig import BODY_FROM_OPTICAL
from replay.sources import source_for
from replay.writers import BagFormat

CFG = FramesConfig()
SPEC = BagSpec(duration_s=1.0)


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("frames")


def _bag(root: Path, name: str, spec: BagSpec = SPEC, fmt: BagFormat = BagFormat.MCAP) -> Path:
    path = root / name
    return path if path.exists() else tiago_bag(path, fmt, spec)


def _frames(path: Path, cfg: FramesConfig = CFG, **kw: float):  # type: ignore[no-untyped-def]
    with open_frames(path, cfg, **kw) as stream:
        return stream.meta, list(stream), stream.stats


def test_one_frame_per_scan_with_image_pose_truth(root: Path) -> None:
    meta, frames, _ = _frames(_bag(root, "plain"))
    assert meta.format == "ros2-mcap"
    assert meta.name == "plain"
    assert meta.scan_count == 10
    assert [f.index for f in frames] == list(range(10))
    f = frames[3]
    scan_stamp = T0_NS + 3 * NS // 10 + 1000
    assert f.stamp_ns == scan_stamp
    assert f.image is not None
    assert f.image.stamp_ns - f.stamp_ns == 10_000_000
    assert f.image.bgr.shape == (48, 64, 3)
    # odom: x = 0.5 m/s * t, yaw = 0.1 rad/s * t, sampled at 50 Hz, interpolated at the scan
    t = (scan_stamp - T0_NS) / NS
    assert f.pose is not None
    assert (f.pose.x_m, f.pose.yaw_rad) == pytest.approx((0.5 * t, 0.1 * t))
    # truth: target at x = 2 + 0.5 t, others at (5, t)
    assert f.truth is not None
    assert f.truth.target_xy_m == pytest.approx((2.0 + 0.5 * t, 0.0))
    np.testing.assert_allclose(f.truth.others_xy_m, [[5.0, t]])


def test_rig_from_tf_static_and_camera_info(root: Path) -> None:
    meta, _, _ = _frames(_bag(root, "plain"))
    rig = meta.rig
    assert rig.source == "tf_static+camera_info"
    np.testing.assert_allclose(rig.laser_in_base.translation, (0.202, 0, 0.10))
    np.testing.assert_allclose(rig.camera_in_base.translation, (0.20, 0, 0.40))
    np.testing.assert_allclose(rig.camera_in_base.rotation, BODY_FROM_OPTICAL, atol=1e-9)
    assert rig.camera.K[0, 0] == 525.0
    assert rig.laser_frame == "base_laser_link"


def test_rig_falls_back_to_the_profile(root: Path) -> None:
    meta, _, _ = _frames(_bag(root, "nocaminfo", dataclasses.replace(SPEC, camera_info=False)))
    assert meta.rig.source == "tf_static+profile:tiago-webcam"
    assert meta.rig.camera.width == 640
    meta, _, _ = _frames(_bag(root, "nostatic", dataclasses.replace(
        SPEC, camera_info=False, tf_static=False)))
    assert meta.rig.source == "profile:tiago-webcam"
    meta, _, _ = _frames(_bag(root, "plain"), dataclasses.replace(CFG, rig="tiago-webcam"))
    assert meta.rig.source == "profile:tiago-webcam"


def test_image_skew_limit(root: Path) -> None:
    path = _bag(root, "late_images", dataclasses.replace(SPEC, image_offset_ms=40.0))
    _, frames, _stats = _frames(path)
    assert all(f.image is not None for f in frames)
    _, frames, _ = _frames(path, dataclasses.replace(CFG, max_image_skew_ms=30.0))
    assert all(f.image is None for f in frames)


def test_pose_from_tf_when_there_is_no_odometry(root: Path) -> None:
    spec = dataclasses.replace(SPEC, odom=False, tf_odom=True, legacy_tf=True)
    path = _bag(root, "tfodom.bag", spec, BagFormat.ROS1)
    meta, frames, _ = _frames(path)
    assert meta.roles.odom is None
    assert meta.roles.tf == "/tf"
    t = (frames[5].stamp_ns - T0_NS) / NS
    assert frames[5].pose is not None
    assert frames[5].pose.x_m == pytest.approx(0.5 * t)


def test_others_by_index_or_nearest_when_the_count_changes(root: Path) -> None:
    _, frames, _ = _frames(_bag(root, "two_others", dataclasses.replace(SPEC, others=2)))
    assert frames[2].truth is not None
    assert frames[2].truth.others_xy_m.shape == (2, 2)


def test_roles_prefer_tiago_names_and_overrides_win(root: Path) -> None:
    spec = dataclasses.replace(SPEC, scan_topics=("/scan_raw", "/scan", "/front/scan"))
    path = _bag(root, "three_scans", spec)
    meta, _, _ = _frames(path)
    assert meta.roles.scan == "/scan_raw"
    meta, _, _ = _frames(path, FramesConfig(topics=TopicsConfig(scan="front/scan")))
    assert meta.roles.scan == "/front/scan"  # overrides ignore the leading slash
    with pytest.raises(RoleError, match="not in the recording"):
        _frames(path, FramesConfig(topics=TopicsConfig(scan="/rear/scan")))
    with pytest.raises(RoleError, match="has type"):
        _frames(path, FramesConfig(topics=TopicsConfig(scan="/usb_cam/camera_info")))
    with pytest.raises(RoleError, match="image topic /camera/missing"):
        _frames(path, FramesConfig(topics=TopicsConfig(image="/camera/missing")))
    meta, _, _ = _frames(path, FramesConfig(topics=TopicsConfig(truth_target="/ground_truth/target",
                                                                odom="mobile_base_controller/odom")))
    assert meta.roles.odom == "/mobile_base_controller/odom"


def test_ambiguous_scan_topics_name_every_candidate(root: Path) -> None:
    path = _bag(root, "ambiguous", dataclasses.replace(SPEC, scan_topics=("/front", "/rear")))
    with pytest.raises(RoleError) as info:
        _frames(path)
    assert "/front" in str(info.value)
    assert "/rear" in str(info.value)
    assert str(path) in str(info.value)
    with source_for(path) as src:
        result = find_roles(src.readable(), TopicsConfig())
    assert result.roles.scan is None
    assert "scan" in result.errors


def test_no_scan_topic_is_a_role_error(root: Path) -> None:
    path = _bag(root, "noscan", dataclasses.replace(SPEC, scan_topics=()))
    with pytest.raises(RoleError, match="no scan topic"):
        _frames(path)


def test_non_monotonic_stamps_are_sorted(root: Path) -> None:
    _, frames, stats = _frames(_bag(root, "nonmono", dataclasses.replace(SPEC, nonmonotonic=True)))
    stamps = [f.stamp_ns for f in frames]
    assert len(frames) == 10
    assert stamps == sorted(stamps)
    assert stats.nonmonotonic_scans == 5
    assert all(f.image is not None for f in frames)


def test_clock_header_or_log(root: Path) -> None:
    path = _bag(root, "offset", dataclasses.replace(SPEC, clock_offset_s=3.0))
    _, frames, _ = _frames(path)
    assert frames[0].stamp_ns - frames[0].log_ns == 3 * NS
    assert frames[4].image is not None
    assert frames[4].pose is not None
    _, frames, _ = _frames(path, dataclasses.replace(CFG, clock=Clock.LOG))
    assert frames[0].stamp_ns == frames[0].log_ns
    assert frames[4].image is not None
    assert frames[4].pose is not None


def test_start_and_end_seconds(root: Path) -> None:
    _, frames, _ = _frames(_bag(root, "plain"), start_s=0.25, end_s=0.65)
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert (frames[0].log_ns - T0_NS) / NS == pytest.approx(0.3, abs=1e-3)


def test_special_ranges_are_nan(root: Path) -> None:
    spec = dataclasses.replace(SPEC, special_ranges=True, image="jpeg")
    _, frames, _ = _frames(_bag(root, "special.bag", spec, BagFormat.ROS1))
    assert np.isnan(frames[0].scan.ranges_m[:5]).all()
    assert np.isfinite(frames[0].scan.ranges_m[5:]).all()


def test_empty_or_undecodable_images_never_break_the_frames(
        root: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="replay")
    spec = dataclasses.replace(SPEC, broken_images=True)
    _, frames, stats = _frames(_bag(root, "broken.bag", spec, BagFormat.ROS1))
    assert len(frames) == 10
    # images 1, 5, 9 are empty (no image); 3 and 7 start like a JPEG but are garbage
    assert [f.image is not None for f in frames[:4]] == [True, False, True, True]
    assert stats.undecodable_images == 3
    assert sum("unusable" in r.message for r in caplog.records) == 1  # one warning, then counted
    assert frames[0].image is not None
    assert frames[0].image.bgr.shape == (48, 64, 3)
    garbage = frames[3].image
    assert garbage is not None
    with pytest.raises(ReplayError, match="undecodable"):  # fails only when decoded
        _ = garbage.bgr


@pytest.mark.parametrize("encoding", ["rgb8", "mono16", "yuv422_yuy2", "png"])
def test_image_encodings_through_a_bag(root: Path, encoding: str) -> None:
    spec = dataclasses.replace(SPEC, image=encoding, duration_s=0.3)
    _, frames, _ = _frames(_bag(root, f"enc_{encoding}.bag", spec, BagFormat.ROS1))
    assert frames[1].image is not None
    assert frames[1].image.bgr.shape == (48, 64, 3)


@pytest.mark.parametrize(("name", "fmt"), [("big.bag", BagFormat.ROS1),
                                           ("bigdir", BagFormat.MCAP)])
def test_truncated_recording_yields_frames_and_one_warning(root: Path, tmp_path: Path, name: str,
                                                           fmt: BagFormat,
                                                           caplog: pytest.LogCaptureFixture
                                                           ) -> None:
    spec = BagSpec(duration_s=1.0, image="bgr8", image_size=(320, 240), noisy_images=True)
    whole = _bag(root, name, spec, fmt)
    cut = truncated_copy(whole, tmp_path / name, 0.6)
    caplog.set_level(logging.WARNING, logger="replay")
    _, frames, _ = _frames(cut)
    assert 0 < len(frames) < 10
    assert sum("truncated after" in r.message for r in caplog.records) == 1
