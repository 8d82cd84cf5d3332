"""Laser recordings with truth in the message types people record, written with rosbags.

The scene: a wall at 4 m, the target standing at bearing 0 with its near side at 1.2 m, and a
second person at bearing -0.8 rad with its near side at 1.8 m (the truth is put at their centres,
0.2 m beyond the near side, in the laser frame). The robot stands still in odom or drives forward at
``robot_mps``; truth is published in the laser frame, base_footprint or odom as asked, with or
without a header, one person per message or a list of them.

Types the distro typestores lack (leg_tracker, people_msgs, spencer_tracking_msgs) are
registered from their message definitions (replay.truth_types), so the writers store the
definitions in the bag.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import get_types_from_msg

from replay.truth_types import DEFINITIONS
from replay.writers import BagFormat, RecordingWriter

NS = 1_000_000_000
T0_NS = 1_600_000_000 * NS
BEAMS = 361
ANGLE_MIN = -math.pi / 2
ANGLE_INC = math.pi / (BEAMS - 1)
#: Bearing (rad) and near-side range (m) of the target and the other person.
TARGET = (0.0, 1.2)
OTHER = (-0.8, 1.8)
#: The truth sits at a person's centre, this far beyond the near side.
DEPTH_M = 0.2
#: The profile's laser offset in base_footprint (tiago-webcam): x 0.202 m.
LASER_X_M = 0.202

#: Truth kind -> (message type, topic).
KINDS = {
    "leg_person": ("leg_tracker/msg/Person", "/annotated_person"),
    "leg_person_array": ("leg_tracker/msg/PersonArray", "/people_tracked"),
    "pose_stamped": ("geometry_msgs/msg/PoseStamped", "/ground_truth/target"),
    "point_stamped": ("geometry_msgs/msg/PointStamped", "/annotation/target"),
    "pose": ("geometry_msgs/msg/Pose", "/annotation/pose"),
    "point": ("geometry_msgs/msg/Point", "/annotation/point"),
    "pose_array": ("geometry_msgs/msg/PoseArray", "/ground_truth/people"),
    "people": ("people_msgs/msg/People", "/people_tracked"),
    "position_measurements": ("people_msgs/msg/PositionMeasurementArray", "/people_tracked"),
    "spencer": ("spencer_tracking_msgs/msg/TrackedPersons", "/spencer/person_tracks"),
}
WITH_IDS = {"leg_person", "leg_person_array", "people", "position_measurements", "spencer"}


@dataclass(frozen=True)
class TruthBag:
    kind: str = "leg_person"
    fmt: BagFormat = BagFormat.ROS1
    duration_s: float = 2.0
    scan_hz: float = 10.0
    ids: Sequence[int] = (7,)  # the first is the target, at bearing 0; the second the other
    frame: str = "laser"  # "laser", "base_footprint", "odom" or "" (no frame in the header)
    tf: bool = False  # /tf odom->base_footprint (the robot's pose)
    robot_mps: float = 0.0  # forward speed of the robot in odom
    scan_frame: str = "laser"
    also: str | None = None  # a second truth kind published beside the first (same people)


def register(store: Any) -> None:
    """Register the non-distro truth types in a writer's typestore."""
    for name, text in DEFINITIONS.items():
        if name not in store.types:
            store.register(get_types_from_msg(text, name))


def person_xy(person: tuple[float, float]) -> tuple[float, float]:
    """A person's centre in the laser frame."""
    bearing, near = person
    return (near + DEPTH_M) * math.cos(bearing), (near + DEPTH_M) * math.sin(bearing)


def ranges(people: Sequence[tuple[float, float]]) -> np.ndarray:
    angles = ANGLE_MIN + ANGLE_INC * np.arange(BEAMS)
    r = np.full(BEAMS, 4.0)
    for bearing, near in people:
        r[np.abs(angles - bearing) < 0.15 / near] = near
    return r


def _point(store: Any, x: float, y: float) -> Any:
    return store.types["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)


def _pose(store: Any, x: float, y: float) -> Any:
    t = store.types
    return t["geometry_msgs/msg/Pose"](position=_point(store, x, y),
                                       orientation=t["geometry_msgs/msg/Quaternion"](0, 0, 0, 1))


def _messages(w: RecordingWriter, spec: TruthBag, stamp: int,
              people: Sequence[tuple[int, float, float]]) -> list[Any]:
    """The truth messages of one scan for ``people`` = [(id, x, y)] in the truth frame."""
    store, t = w.store, w.store.types
    header = w.msgs.header(stamp, spec.frame)
    k = spec.kind
    if k == "leg_person":
        return [t["leg_tracker/msg/Person"](pose=_pose(store, x, y), id=i) for i, x, y in people]
    if k == "leg_person_array":
        return [t["leg_tracker/msg/PersonArray"](header=header, people=[
            t["leg_tracker/msg/Person"](pose=_pose(store, x, y), id=i) for i, x, y in people])]
    if k == "pose_stamped":
        return [t["geometry_msgs/msg/PoseStamped"](header=header, pose=_pose(store, x, y))
                for _, x, y in people[:1]]
    if k == "point_stamped":
        return [t["geometry_msgs/msg/PointStamped"](header=header, point=_point(store, x, y))
                for _, x, y in people[:1]]
    if k == "pose":
        return [_pose(store, x, y) for _, x, y in people[:1]]
    if k == "point":
        return [_point(store, x, y) for _, x, y in people[:1]]
    if k == "pose_array":
        return [t["geometry_msgs/msg/PoseArray"](header=header, poses=[
            _pose(store, x, y) for _, x, y in people])]
    if k == "people":
        return [t["people_msgs/msg/People"](header=header, people=[t["people_msgs/msg/Person"](
            name=str(i), position=_point(store, x, y), velocity=_point(store, 0, 0),
            reliability=1.0, tagnames=[], tags=[]) for i, x, y in people])]
    if k == "position_measurements":
        return [t["people_msgs/msg/PositionMeasurementArray"](header=header, people=[
            t["people_msgs/msg/PositionMeasurement"](
                header=header, name="leg_detector", object_id=f"Person{i}",
                pos=_point(store, x, y), reliability=1.0, covariance=np.zeros(9),
                initialization=0) for i, x, y in people], cooccurrence=np.zeros(0, np.float32))]
    if k == "spencer":
        cov = np.zeros(36)
        return [t["spencer_tracking_msgs/msg/TrackedPersons"](header=header, tracks=[
            t["spencer_tracking_msgs/msg/TrackedPerson"](
                track_id=i, is_occluded=False, is_matched=True, detection_id=0,
                age=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
                pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(store, x, y),
                                                                covariance=cov),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](
                    twist=t["geometry_msgs/msg/Twist"](
                        linear=t["geometry_msgs/msg/Vector3"](0, 0, 0),
                        angular=t["geometry_msgs/msg/Vector3"](0, 0, 0)), covariance=cov))
            for i, x, y in people])]
    raise ValueError(k)


def _in_frame(spec: TruthBag, xy_laser: tuple[float, float], robot_x: float
              ) -> tuple[float, float]:
    x, y = xy_laser
    if spec.frame == "base_footprint":
        return x + LASER_X_M, y
    if spec.frame == "odom":
        return x + LASER_X_M + robot_x, y
    return x, y


def write_truth_bag(path: Path, spec: TruthBag) -> Path:
    """Write a laser recording with truth of ``spec.kind``; returns ``path``."""
    kinds = [spec.kind] + ([spec.also] if spec.also else [])
    with RecordingWriter(path, spec.fmt) as w:
        register(w.store)
        w.add_topic("/scan", "sensor_msgs/msg/LaserScan")
        for kind in kinds:
            w.add_topic(KINDS[kind][1], KINDS[kind][0])
        if spec.tf:
            w.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        persons = [TARGET, OTHER][:len(spec.ids)]
        for n in range(round(spec.duration_s * spec.scan_hz)):
            stamp = T0_NS + int(n * NS / spec.scan_hz)
            robot_x = spec.robot_mps * n / spec.scan_hz
            if spec.tf:
                w.write("/tf", stamp, w.msgs.tf([(stamp, "odom", "base_footprint",
                                                  (robot_x, 0.0, 0.0), (0, 0, 0, 1))]))
            w.write("/scan", stamp + 1, w.msgs.laser_scan(
                stamp, spec.scan_frame, angle_min=ANGLE_MIN, angle_increment=ANGLE_INC,
                range_min=0.05, range_max=5.6, ranges=ranges(persons)))
            people = [(i, *_in_frame(spec, person_xy(p), robot_x))
                      for i, p in zip(spec.ids, persons, strict=False)]
            for kind in kinds:
                for msg in _messages(w, replace(spec, kind=kind), stamp, people):
                    w.write(KINDS[kind][1], stamp + 2, msg)
    return path
