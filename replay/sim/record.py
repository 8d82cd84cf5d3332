"""Run one scenario and write it as a recording (through replay.writers, never by hand).

Time: header stamps are simulated time, starting at 0; log time is the header stamp plus the
scenario's ``log_delay_ms``. Nothing reads the wall clock, and every random draw comes from one
numpy Generator seeded by the scenario, so the same scenario and seed give identical payloads.

Topics (DESIGN 3 and 12): ``/scan_raw``, ``/usb_cam/image_raw/compressed`` (or raw ``image_raw``),
``/usb_cam/camera_info``, ``/mobile_base_controller/odom``, ``/tf`` (odom -> base_footprint),
``/tf_static`` (both sensors), ``/ground_truth/target`` and ``/ground_truth/others`` (at every
scan stamp; odom frame). Odometry is perfect: odom is the world frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from replay.rig import BODY_FROM_OPTICAL, Rig, Transform, load_profile
from replay.sim.mocap import WalkCycle
from replay.sim.motion import RobotTrack, Walk, follow
from replay.sim.person import SimPerson
from replay.sim.scenario import ImageEncoding, Scenario
from replay.sim.sensors import CameraSensor, LaserModel, base_in_odom
from replay.sim.world import SimWorld

NS = 1_000_000_000
ODOM_FRAME, BASE_FRAME = "odom", "base_footprint"
TRUTH_TARGET, TRUTH_OTHERS, TF, TF_STATIC = (
    "/ground_truth/target", "/ground_truth/others", "/tf", "/tf_static")

Progress = Callable[[float, float], None]  # (simulated seconds done, total)


def quat_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix as a quaternion (x, y, z, w)."""
    m = np.asarray(r, dtype=np.float64)
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return (x, y, z, w)


def camera_link_frame(optical_frame: str) -> str:
    """``usb_cam_optical_frame`` -> ``usb_cam_link``."""
    stem = optical_frame.removesuffix("_optical_frame").removesuffix("_frame")
    return f"{stem}_link"


def static_transforms(rig: Rig) -> list[tuple[str, str, Transform]]:
    """(parent, child, transform): base -> laser, base -> camera link -> optical frame."""
    optical = rig.camera_in_base
    link = Transform(optical.rotation @ BODY_FROM_OPTICAL.T, optical.translation)
    link_name = camera_link_frame(rig.camera_frame)
    return [
        (BASE_FRAME, rig.laser_frame, rig.laser_in_base),
        (BASE_FRAME, link_name, link),
        (link_name, rig.camera_frame, Transform(BODY_FROM_OPTICAL, np.zeros(3))),
    ]


def stamps_ns(rate_hz: float, duration_s: float) -> list[int]:
    n = math.floor(duration_s * rate_hz + 1e-9) + 1
    return [round(k * NS / rate_hz) for k in range(n)]


@dataclass(frozen=True)
class SimResult:
    path: Path
    name: str
    duration_s: float
    scans: int
    images: int


@dataclass(frozen=True, eq=False)
class Plan:
    """Everyone's motion over the scenario, computed before any sensor runs."""

    target: Walk
    people: tuple[Walk, ...]
    robot: RobotTrack


def plan(sc: Scenario, duration_s: float) -> Plan:
    target = Walk.of(sc.target)
    return Plan(target, tuple(Walk.of(p) for p in sc.people), follow(target, sc.robot, duration_s))


class Simulation:
    """The scene for one scenario; samples sensors at any time (used by ``simulate`` and tests)."""

    def __init__(self, sc: Scenario, *, duration_s: float | None = None) -> None:
        self.sc = sc
        self.duration_s = min(sc.duration_s, duration_s) if duration_s else sc.duration_s
        self.rig = load_profile(sc.rig)
        self.plan = plan(sc, self.duration_s)
        self.world = SimWorld(sc.world)
        cycle = WalkCycle.load()
        self.target = SimPerson(self.world, sc.target, cycle)
        self.others = [SimPerson(self.world, p, cycle) for p in sc.people]
        self.laser = LaserModel.of(sc.laser, self.rig)
        self.camera = CameraSensor(self.world, self.rig) if sc.camera.enabled else None
        self._posed_at: float | None = None
        self._truth: tuple[tuple[float, float, float], list[tuple[float, float, float]]] = (
            (0.0, 0.0, 0.0), [])

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def pose_people(self, t_s: float) -> tuple[tuple[float, float, float],
                                               list[tuple[float, float, float]]]:
        """Place everyone at ``t_s``; returns truth (x, y, heading) of the target and the others
        still in the scene."""
        if self._posed_at == t_s:
            return self._truth
        x, y, h = self.plan.target.pose(t_s)
        gx, gy = self.target.place(x, y, h, float(self.plan.target.s_at(t_s)))
        others = []
        for walk, body in zip(self.plan.people, self.others, strict=True):
            if not walk.visible(t_s):
                body.hide()
                continue
            ox, oy, oh = walk.pose(t_s)
            others.append((*body.place(ox, oy, oh, float(walk.s_at(t_s))), oh))
        self._posed_at, self._truth = t_s, ((gx, gy, h), others)
        return self._truth

    def base_pose(self, t_s: float) -> Transform:
        return base_in_odom(*self.plan.robot.pose(t_s))

    def scan(self, t_s: float, rng: np.random.Generator) -> np.ndarray:
        self.pose_people(t_s)
        return self.laser.measure(self.world, self.base_pose(t_s), rng)

    def image(self, t_s: float) -> np.ndarray:
        if self.camera is None:
            raise RuntimeError("camera disabled")
        self.pose_people(t_s)
        return self.camera.render(self.base_pose(t_s))


def events(sc: Scenario, duration_s: float) -> Iterator[tuple[int, int]]:
    """(stamp_ns, kind) in time order; kinds 0 odom, 1 scan, 2 image (that order per stamp)."""
    out = [(t, 0) for t in stamps_ns(sc.odom.rate_hz, duration_s)]
    out += [(t, 1) for t in stamps_ns(sc.laser.rate_hz, duration_s)]
    if sc.camera.enabled:
        out += [(t, 2) for t in stamps_ns(sc.camera.rate_hz, duration_s)]
    return iter(sorted(out))


def output_path(sc: Scenario, out_dir: Path) -> Path:
    return Path(out_dir) / (f"{sc.name}.bag" if sc.format.value == "ros1" else sc.name)


def simulate(sc: Scenario, out_dir: Path, *, duration_s: float | None = None,
             progress: Progress | None = None) -> SimResult:
    """Simulate ``sc`` and write ``out_dir/<name>`` (a ROS 2 bag folder, or ``<name>.bag``)."""
    import cv2

    from replay.writers import BagFormat, RecordingWriter

    path = output_path(sc, out_dir)
    rng = np.random.default_rng(sc.seed)
    delay_ns = round(sc.log_delay_ms * 1e6)
    scans = images = 0
    with Simulation(sc, duration_s=duration_s) as sim, RecordingWriter(
            path, BagFormat(sc.format.value)) as w:
        m, rig, cam = w.msgs, sim.rig, sc.camera
        jpeg = cam.encoding is ImageEncoding.JPEG
        w.add_topic(sc.laser.topic, "sensor_msgs/msg/LaserScan")
        w.add_topic(sc.odom.topic, "nav_msgs/msg/Odometry")
        w.add_topic(TF, "tf2_msgs/msg/TFMessage")
        w.add_topic(TF_STATIC, "tf2_msgs/msg/TFMessage")
        w.add_topic(TRUTH_TARGET, "geometry_msgs/msg/PoseStamped")
        w.add_topic(TRUTH_OTHERS, "geometry_msgs/msg/PoseArray")
        if cam.enabled:
            w.add_topic(cam.image_topic, "sensor_msgs/msg/CompressedImage" if jpeg
                        else "sensor_msgs/msg/Image")
            w.add_topic(cam.info_topic, "sensor_msgs/msg/CameraInfo")
        w.write(TF_STATIC, delay_ns, m.tf([
            (0, parent, child, tf.translation.tolist(), quat_from_matrix(tf.rotation))
            for parent, child, tf in static_transforms(rig)]))
        lz = sim.laser
        for stamp, kind in events(sc, sim.duration_s):
            t = stamp / NS
            log = stamp + delay_ns
            if kind == 0:
                x, y, yaw = sim.plan.robot.pose(t)
                v, wz = sim.plan.robot.twist(t)
                w.write(sc.odom.topic, log, m.odometry(stamp, ODOM_FRAME, BASE_FRAME, x=x, y=y,
                                                       yaw=yaw, vx=v, wz=wz))
                w.write(TF, log, m.tf([(stamp, ODOM_FRAME, BASE_FRAME, (x, y, 0.0),
                                        (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))]))
            elif kind == 1:
                ranges = sim.scan(t, rng)
                (gx, gy, gh), others = sim.pose_people(t)
                w.write(sc.laser.topic, log, m.laser_scan(
                    stamp, rig.laser_frame, angle_min=lz.angle_min,
                    angle_increment=lz.angle_increment, range_min=sc.laser.range_min_m,
                    range_max=sc.laser.range_max_m, ranges=ranges,
                    scan_time=1.0 / sc.laser.rate_hz))
                w.write(TRUTH_TARGET, log, m.pose_stamped(stamp, ODOM_FRAME, x=gx, y=gy, yaw=gh))
                w.write(TRUTH_OTHERS, log, m.pose_array(
                    stamp, ODOM_FRAME, [(ox, oy, 0.0, oh) for ox, oy, oh in others]))
                scans += 1
            else:
                bgr = sim.image(t)
                if jpeg:
                    _, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY,
                                                        cam.jpeg_quality])
                    w.write(cam.image_topic, log, m.compressed_image(stamp, rig.camera_frame,
                                                               buf.tobytes(), "jpeg"))
                else:
                    w.write(cam.image_topic, log, m.image(stamp, rig.camera_frame, bgr, "bgr8"))
                w.write(cam.info_topic, log, m.camera_info(
                    stamp, rig.camera_frame, width=rig.camera.width, height=rig.camera.height,
                    K=rig.camera.K.reshape(9).tolist(), D=rig.camera.D.tolist()))
                images += 1
            if progress is not None and kind == 1:
                progress(t, sim.duration_s)
    return SimResult(path, sc.name, sim.duration_s, scans, images)
