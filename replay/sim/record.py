"""Run one scenario and write it as a recording (through replay.writers, never by hand).

Time: header stamps are simulated time from the scenario's ``start_utc`` (a fixed date by
default, so recordings do not read 1970); log time is the header stamp plus the scenario's
``log_delay_ms``. Nothing reads the wall clock, and every random draw comes from one
numpy Generator seeded by the scenario, so the same scenario and seed give identical payloads.

Topics (DESIGN 3 and 12): ``/scan_raw``, ``/usb_cam/image_raw/compressed`` (or raw ``image_raw``),
``/usb_cam/camera_info``, ``/mobile_base_controller/odom``, ``/tf`` (odom -> base_footprint),
``/tf_static`` (both sensors), ``/ground_truth/target`` and ``/ground_truth/others`` (at every
scan stamp; odom frame). Odometry is perfect: odom is the world frame.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from replay.decode import laser_scan
from replay.errors import ScenarioError
from replay.rig import BODY_FROM_OPTICAL, Rig, Transform, load_profile
from replay.scenario_meta import SCENARIO_TOPIC, encode_scenario_meta
from replay.sim.mocap import WalkCycle
from replay.sim.motion import LiveTrack, RobotTrack, Walk, distractor_walks, follow, robot_start
from replay.sim.person import SimPerson
from replay.sim.scenario import ImageEncoding, Scenario, scenario_meta, vary_scenario
from replay.sim.sensors import CameraSensor, LaserModel, base_in_odom
from replay.sim.world import SimWorld
from replay.trackers.base import TrackStep
from replay.types import CameraImage, Frame, Pose2D, Scan, Truth

NS = 1_000_000_000
ODOM_FRAME, BASE_FRAME = "odom", "base_footprint"
TRUTH_TARGET, TRUTH_OTHERS, TF, TF_STATIC = (
    "/ground_truth/target", "/ground_truth/others", "/tf", "/tf_static")

Progress = Callable[[float, float], None]  # (simulated seconds done, total)
ODOM, IMAGE, SCAN = 0, 1, 2
ORACLE = "oracle"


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
    renderer: str = "tiny"
    #: The closed-loop tracker's inspected steps, when asked for (``keep_steps``).
    steps: tuple[TrackStep, ...] = ()


@dataclass(frozen=True, eq=False)
class Plan:
    """Everyone's motion over the scenario. People are computed before any sensor runs; so is
    the robot under the oracle, while a closed-loop robot is driven as the scans come in."""

    target: Walk
    people: tuple[Walk, ...]
    robot: RobotTrack | LiveTrack


def plan(sc: Scenario, duration_s: float) -> Plan:
    target = Walk.of(sc.target)
    robot: RobotTrack | LiveTrack
    if sc.robot.follow == ORACLE:
        robot = follow(target, sc.robot, duration_s)
    else:
        robot = LiveTrack(sc.robot, robot_start(target.route, sc.robot))
    return Plan(target, distractor_walks(sc.people, target), robot)


class ClosedLoop:
    """Drives the robot from a tracker (``robot.follow = "alg1"``): each scan, with the latest
    image and the odometry, goes through the tracker; the robot heads for its estimate and stops
    while the tracker has none (as in the paper's experiments).

    The tracker sees the JPEG as written, decoded the way ``replay`` decodes it, so replaying the
    recording with the same tracker gives the same estimates. OpenCV's TrackerMIL draws from a
    process-wide random state (DESIGN 6), so a closed-loop recording is reproducible when it is
    made in a fresh process.

    Its frames carry the stamps the recording gives them (log time after ``delay_ns``): a
    tracker that turns stamps into seconds then rounds them as a replay does.
    With ``keep_steps`` every step is kept, inspected against the truth the way the runner
    inspects it (replay.inspection): the steps a replay of the recording computes, so a
    closed-loop protocol scores them instead of running the tracker a second time.
    """

    def __init__(self, name: str, rig: Rig, live: LiveTrack, config: Any = None, *,
                 keep_steps: bool = False, delay_ns: int = 0) -> None:
        from replay.config import ReplayConfig
        from replay.trackers import create, names

        if name not in names():
            raise ScenarioError(f"robot.follow: {name!r} is not oracle or a tracker "
                                f"({', '.join(names())})")
        self.tracker = create(name)
        self.config = ReplayConfig().tracker(name) if config is None else config
        self.tracker.reset(rig, self.config)
        self.rig, self.live = rig, live
        self.image: CameraImage | None = None
        self.index = 0
        self.keep_steps, self.delay_ns = keep_steps, delay_ns
        self.steps: list[TrackStep] = []

    def see_image(self, stamp_ns: int, frame_id: str, data: bytes, encoding: str,
                  bgr: np.ndarray) -> None:
        import cv2

        if encoding == "jpeg":
            def decode() -> np.ndarray:
                return np.asarray(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR))
        else:
            def decode() -> np.ndarray:
                return bgr
        self.image = CameraImage(stamp_ns, frame_id, encoding, data, decode)

    def see_scan(self, scan: Scan, t_s: float, pose: Pose2D,
                 truth_xy: tuple[float, float] | None = None) -> None:
        """``scan`` as decoded from its message, at ``t_s`` from the start of the simulation."""
        at = scan.stamp_ns
        image = self.image
        if image is not None and abs(image.stamp_ns - at) > 50_000_000:
            image = None
        frame = Frame(self.index, at, at + self.delay_ns, scan, image, pose, None)
        step = self.tracker.step(frame)
        if self.keep_steps:
            from replay.inspection import inspect_step

            seen = dataclasses.replace(frame, truth=Truth(truth_xy))
            step = inspect_step(self.tracker, seen, step, self.rig, self.config)
            self.steps.append(step)
        self.index += 1
        xy = None
        if step.state == "tracking" and step.target_xy_m is not None:
            base = self.rig.laser_to_base(np.array([step.target_xy_m]))[:, :2]
            xy = tuple(float(v) for v in pose.to_odom(base)[0])
        self.live.see(t_s, xy)  # type: ignore[arg-type]


class Simulation:
    """The scene for one scenario; samples sensors at any time (used by ``simulate`` and tests)."""

    def __init__(self, sc: Scenario, *, duration_s: float | None = None, renderer: str = "tiny",
                 follow_config: Any = None) -> None:
        sc = vary_scenario(sc)
        self.sc, self.follow_config = sc, follow_config
        self.duration_s = min(sc.duration_s, duration_s) if duration_s else sc.duration_s
        self.rig = load_profile(sc.rig)
        self.plan = plan(sc, self.duration_s)
        self.world = SimWorld(sc.world, routes=[xy for p in (sc.target, *sc.people)
                                                for xy in p.route], renderer=renderer)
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
        """Place everyone at ``t_s``; returns truth (x, y, heading) of the target and of every
        other person in the scenario's order, NaN for one not in the scene: a PoseArray's index
        is the person's id (``replay.truth``), so it must not shift as people come and go."""
        if self._posed_at == t_s:
            return self._truth
        target = self.target.pose_at(self.plan.target, t_s)
        others = []
        for walk, body in zip(self.plan.people, self.others, strict=True):
            if not walk.visible(t_s):
                body.hide()
                others.append((math.nan, math.nan, math.nan))
                continue
            others.append(body.pose_at(walk, t_s))
        self._posed_at, self._truth = t_s, (target, others)
        return self._truth

    def base_pose(self, t_s: float) -> Transform:
        return base_in_odom(*self.plan.robot.pose(t_s))

    def closed_loop(self, keep_steps: bool = False, rig: Rig | None = None) -> ClosedLoop | None:
        """The tracker driving the robot, if one does; ``rig``: the rig it is given (default
        the scenario's profile)."""
        if isinstance(self.plan.robot, LiveTrack):
            return ClosedLoop(self.sc.robot.follow, rig or self.rig, self.plan.robot,
                              self.follow_config, keep_steps=keep_steps,
                              delay_ns=round(self.sc.log_delay_ms * 1e6))
        return None

    def scan(self, t_s: float, rng: np.random.Generator) -> np.ndarray:
        self.pose_people(t_s)
        return self.laser.measure(self.world, self.base_pose(t_s), rng)

    def image(self, t_s: float) -> np.ndarray:
        if self.camera is None:
            raise RuntimeError("camera disabled")
        self.pose_people(t_s)
        return self.camera.render(self.base_pose(t_s))


def events(sc: Scenario, duration_s: float) -> Iterator[tuple[int, int]]:
    """(stamp_ns, kind) in time order; kinds ODOM, IMAGE, SCAN (that order per stamp, so that a
    closed-loop tracker sees the image of its scan)."""
    out = [(t, ODOM) for t in stamps_ns(sc.odom.rate_hz, duration_s)]
    out += [(t, SCAN) for t in stamps_ns(sc.laser.rate_hz, duration_s)]
    if sc.camera.enabled:
        out += [(t, IMAGE) for t in stamps_ns(sc.camera.rate_hz, duration_s)]
    return iter(sorted(out))


def _rig_as_read(static: Any, info: Any, rig: Rig) -> Rig:
    """The rig a replay of the recording reads from its tf_static and camera_info messages
    (rounded as the messages round it), so a closed-loop tracker computes what a replay does."""
    from replay.config import FramesConfig
    from replay.decode import camera_info, tf_message
    from replay.frames import build_rig

    return build_rig(FramesConfig(), static_edges=tf_message(static),
                     camera=None if info is None else camera_info(info),
                     laser_frame=rig.laser_frame,
                     camera_frame=rig.camera_frame if info is not None else None)


def output_path(sc: Scenario, out_dir: Path) -> Path:
    return Path(out_dir) / (f"{sc.name}.bag" if sc.format.value == "ros1" else sc.name)


def simulate(sc: Scenario, out_dir: Path, *, duration_s: float | None = None,
             progress: Progress | None = None, renderer: str = "auto",
             follow_config: Any = None, keep_steps: bool = False) -> SimResult:
    """Simulate ``sc`` and write ``out_dir/<name>`` (a ROS 2 bag folder, or ``<name>.bag``).

    ``renderer``: auto, gl, egl or tiny (replay.sim.render); the one used is named in a ROS 2 bag's
    ``custom_data`` (``replay.renderer``). ``follow_config``: the closed-loop tracker's config.
    ``keep_steps``: return the closed-loop tracker's inspected steps (:class:`ClosedLoop`).
    """
    import cv2

    from replay.sim.render import resolve
    from replay.writers import BagFormat, RecordingWriter

    path = output_path(sc, out_dir)
    rng = np.random.default_rng(sc.seed)
    delay_ns = round(sc.log_delay_ms * 1e6)
    start_ns = sc.start_ns
    scans = images = 0
    drawn = resolve(renderer) if sc.camera.enabled else resolve("tiny")
    with Simulation(sc, duration_s=duration_s, renderer=drawn, follow_config=follow_config
                    ) as sim, RecordingWriter(path, BagFormat(sc.format.value)) as w:
        w.set_metadata("replay.renderer", drawn.value)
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
        static = m.tf([
            (start_ns, parent, child, tf.translation.tolist(), quat_from_matrix(tf.rotation))
            for parent, child, tf in static_transforms(rig)])
        w.write(TF_STATIC, start_ns + delay_ns, static)
        if sc.group:  # what the recording is, for scoring by group (replay.scenario_meta)
            w.add_topic(SCENARIO_TOPIC, "std_msgs/msg/String")
            w.write(SCENARIO_TOPIC, start_ns + delay_ns, m.store.types["std_msgs/msg/String"](
                data=encode_scenario_meta(scenario_meta(sc, sim.sc))))
        lz = sim.laser

        def camera_info(stamp_ns: int) -> Any:
            return m.camera_info(stamp_ns, rig.camera_frame, width=rig.camera.width,
                                 height=rig.camera.height, K=rig.camera.K.reshape(9).tolist(),
                                 D=rig.camera.D.tolist())

        loop = None if sc.robot.follow == ORACLE else sim.closed_loop(keep_steps, rig=_rig_as_read(
            static, camera_info(start_ns) if cam.enabled else None, rig))
        for rel, kind in events(sc, sim.duration_s):
            t = rel / NS
            stamp = start_ns + rel
            log = stamp + delay_ns
            if kind == ODOM:
                x, y, yaw = sim.plan.robot.pose(t)
                v, wz = sim.plan.robot.twist(t)
                w.write(sc.odom.topic, log, m.odometry(stamp, ODOM_FRAME, BASE_FRAME, x=x, y=y,
                                                       yaw=yaw, vx=v, wz=wz))
                w.write(TF, log, m.tf([(stamp, ODOM_FRAME, BASE_FRAME, (x, y, 0.0),
                                        (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))]))
            elif kind == SCAN:
                ranges = sim.scan(t, rng)
                (gx, gy, gh), others = sim.pose_people(t)
                scan_msg = m.laser_scan(
                    stamp, rig.laser_frame, angle_min=lz.angle_min,
                    angle_increment=lz.angle_increment, range_min=sc.laser.range_min_m,
                    range_max=sc.laser.range_max_m, ranges=ranges,
                    scan_time=1.0 / sc.laser.rate_hz)
                w.write(sc.laser.topic, log, scan_msg)
                w.write(TRUTH_TARGET, log, m.pose_stamped(stamp, ODOM_FRAME, x=gx, y=gy, yaw=gh))
                w.write(TRUTH_OTHERS, log, m.pose_array(
                    stamp, ODOM_FRAME, [(ox, oy, 0.0, oh) for ox, oy, oh in others]))
                scans += 1
                if loop is not None:  # the scan as a replay decodes it (float32 ranges)
                    loop.see_scan(laser_scan(scan_msg), t, Pose2D(*sim.plan.robot.pose(t)),
                                  (gx, gy))
                if progress is not None:
                    progress(t, sim.duration_s)
            else:
                bgr = sim.image(t)
                if jpeg:
                    _, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY,
                                                        cam.jpeg_quality])
                    data, encoding = buf.tobytes(), "jpeg"
                    w.write(cam.image_topic, log, m.compressed_image(stamp, rig.camera_frame,
                                                                     data, encoding))
                else:
                    data, encoding = b"", "bgr8"
                    w.write(cam.image_topic, log, m.image(stamp, rig.camera_frame, bgr, "bgr8"))
                w.write(cam.info_topic, log, camera_info(stamp))
                if loop is not None:
                    loop.see_image(stamp, rig.camera_frame, data, encoding, bgr)
                images += 1
    return SimResult(path, sc.name, sim.duration_s, scans, images, drawn.value,
                     tuple(loop.steps) if loop is not None else ())
