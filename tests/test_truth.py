"""Truth from the message types people record (replay.truth): roles, ids, stamps, frames.

Every bag is written with rosbags in tmp_path (tests/truth_bags.py); ROS 1 bags carry the
definitions of the custom types (leg_tracker, people_msgs, spencer_tracking_msgs) inside.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from truth_bags import (
    KINDS,
    LASER_X_M,
    OTHER,
    TARGET,
    WITH_IDS,
    TruthBag,
    person_xy,
    write_truth_bag,
)

from replay.config import FramesConfig, TopicsConfig
from replay.frames import open_frames
from replay.info import recording_info
from replay.truth import layout_of
from replay.writers import BagFormat, typestore_for

FORMATS = (BagFormat.ROS1, BagFormat.MCAP)
TX, TY = person_xy(TARGET)
OX, OY = person_xy(OTHER)


def _bag(tmp_path: Path, spec: TruthBag) -> Path:
    name = f"{spec.kind}_{spec.fmt.value}" + (".bag" if spec.fmt is BagFormat.ROS1 else "")
    return write_truth_bag(tmp_path / name, spec)


def _frames(path: Path, topics: TopicsConfig | None = None) -> list:
    with open_frames(path, FramesConfig(topics=topics or TopicsConfig())) as fs:
        return list(fs)


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.value)
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_info_finds_every_truth_type(tmp_path: Path, kind: str, fmt: BagFormat) -> None:
    path = _bag(tmp_path, TruthBag(kind=kind, fmt=fmt))
    info = recording_info(path)
    msgtype, topic = KINDS[kind]
    assert info.roles["truth_target"] == topic
    assert info.truth is not None
    assert info.truth["target_type"] == msgtype
    assert info.truth["frames_with_truth"] == info.frames == 20
    if kind in WITH_IDS:
        assert info.truth["target_id"] in ("7", "Person7")
        assert info.truth["how"] == "the only id"
    assert not [p for p in info.problems if "truth" in p]
    frames = _frames(path)
    # laser frame -> base_footprint through the profile rig (laser 0.202 m ahead); no pose
    first = frames[0].truth
    assert first is not None
    assert first.target_xy_m is not None
    assert first.target_xy_m == pytest.approx((TX + LASER_X_M, TY), abs=1e-9)


def test_layouts_from_the_definitions() -> None:
    from truth_bags import register

    store = typestore_for(BagFormat.ROS1)
    register(store)
    defs = store.fielddefs
    spencer = layout_of("spencer_tracking_msgs/msg/TrackedPersons", defs)
    assert spencer is not None
    assert (spencer.list_field, spencer.position, spencer.id_field) == (
        "tracks", ("pose", "pose", "position"), "track_id")
    pm = layout_of("people_msgs/msg/PositionMeasurementArray", defs)
    assert pm is not None
    assert (pm.position, pm.id_field, pm.element_header) == (
        ("pos",), "object_id", True)
    leg = layout_of("leg_tracker/msg/Person", defs)
    assert leg is not None
    assert (leg.list_field, leg.position, leg.header) == (
        None, ("pose", "position"), False)
    assert layout_of("nav_msgs/msg/Odometry", defs) is None  # a pose, but never truth
    assert layout_of("sensor_msgs/msg/LaserScan", defs) is None


@pytest.mark.parametrize(("kind", "stamps"), [("point_stamped", "header"), ("point", "log time")])
def test_stamps_from_the_header_else_the_log_time(tmp_path: Path, kind: str, stamps: str
                                                  ) -> None:
    info = recording_info(_bag(tmp_path, TruthBag(kind=kind, fmt=BagFormat.MCAP)))
    assert info.truth is not None
    assert info.truth["stamps"] == stamps


@pytest.mark.parametrize(("frame", "into"), [
    ("laser", "the scan's frame -> robot frame (no odometry or tf)"),
    ("", "no frame: the scan's frame -> robot frame (no odometry or tf)"),
    ("base_footprint", "base_footprint -> robot frame (no odometry or tf)"),
])
def test_frames_without_tf(tmp_path: Path, frame: str, into: str) -> None:
    path = _bag(tmp_path, TruthBag(kind="pose_stamped", fmt=BagFormat.ROS1, frame=frame))
    info = recording_info(path)
    assert info.truth is not None
    assert list(info.truth["into"]) == [into]
    xy = _frames(path)[5].truth.target_xy_m  # type: ignore[union-attr]
    assert xy == pytest.approx((TX + LASER_X_M, TY), abs=1e-9)


@pytest.mark.parametrize(("frame", "into"), [("laser", "the scan's frame -> odom through the pose"),
                                        ("odom", "odom")])
def test_into_odom_through_tf(tmp_path: Path, frame: str, into: str) -> None:
    spec = TruthBag(kind="people", fmt=BagFormat.MCAP, frame=frame, tf=True, robot_mps=0.5)
    path = _bag(tmp_path, spec)
    info = recording_info(path)
    assert info.truth is not None
    assert list(info.truth["into"]) == [into]
    frames = _frames(path)
    for k in (0, 10, 19):  # the robot is at 0.5 m/s * k / 10 Hz in odom
        xy = frames[k].truth.target_xy_m  # type: ignore[union-attr]
        assert xy == pytest.approx((TX + LASER_X_M + 0.05 * k, TY), abs=1e-9)


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.value)
def test_several_ids_target_and_others(tmp_path: Path, fmt: BagFormat) -> None:
    path = _bag(tmp_path, TruthBag(kind="leg_person", fmt=fmt, ids=(7, 9)))
    info = recording_info(path)
    assert info.truth is not None
    assert info.truth["ids"] == {"7": 20, "9": 20}
    assert info.truth["target_id"] == "7"  # a tie: the smaller id
    assert "--topic truth_target=/annotated_person#ID" in info.truth["how"]
    frames = _frames(path)
    truth = frames[3].truth
    assert truth is not None
    assert truth.target_xy_m == pytest.approx((TX + LASER_X_M, TY))
    assert truth.others_ids == ("9",)
    assert truth.others_xy_m[0] == pytest.approx((OX + LASER_X_M, OY))
    # the other id as the target: truth_others takes the rest
    picked = _frames(path, TopicsConfig(truth_target="/annotated_person#9"))[3].truth
    assert picked is not None
    assert picked.target_xy_m == pytest.approx((OX + LASER_X_M, OY))
    assert picked.others_ids == ("7",)


def test_list_without_ids_is_told_apart_by_index(tmp_path: Path) -> None:
    path = _bag(tmp_path, TruthBag(kind="pose_array", fmt=BagFormat.MCAP, ids=(1, 2)))
    info = recording_info(path)
    assert info.truth is not None
    assert info.truth["ids"] == {"#0": 20, "#1": 20}
    truth = _frames(path)[0].truth
    assert truth is not None
    assert truth.others_ids == ("#1",)


def test_several_candidates_are_listed(tmp_path: Path) -> None:
    spec = TruthBag(kind="point_stamped", also="pose", fmt=BagFormat.MCAP)
    info = recording_info(_bag(tmp_path, spec))
    assert info.roles["truth_target"] is None
    assert info.truth is not None
    assert info.truth["candidates"] == ["/annotation/pose (geometry_msgs/msg/Pose)",
                                        "/annotation/target (geometry_msgs/msg/PointStamped)"]
    text = " ".join(info.problems)
    assert "ambiguous truth_target topic" in text
    assert "/annotation/target" in text
    assert "/annotation/pose" in text


def test_name_rank_decides_between_candidates(tmp_path: Path) -> None:
    spec = TruthBag(kind="pose_stamped", also="leg_person_array", fmt=BagFormat.ROS1)
    info = recording_info(_bag(tmp_path, spec))
    assert info.roles["truth_target"] == "/ground_truth/target"
    assert info.truth is not None
    assert len(info.truth["candidates"]) == 2


def test_an_override_without_a_position_is_refused(tmp_path: Path) -> None:
    from replay.errors import RoleError

    path = _bag(tmp_path, TruthBag(kind="pose", fmt=BagFormat.MCAP))
    with pytest.raises(RoleError, match="carries no pose or position"):
        _frames(path, TopicsConfig(truth_target="/scan"))


def test_person_types_without_a_recorded_definition() -> None:
    from rosbags.typesys import Stores, get_typestore

    from replay.sources.base import _from_fallback

    typs = _from_fallback("spencer_tracking_msgs/msg/TrackedPersons",
                          get_typestore(Stores.ROS2_JAZZY))
    assert "spencer_tracking_msgs/msg/TrackedPerson" in typs
    assert "geometry_msgs/msg/PoseWithCovariance" in typs
    assert layout_of("spencer_tracking_msgs/msg/TrackedPersons", typs) is not None
