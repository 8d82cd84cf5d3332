"""A small synthetic TIAGo-like recording for end-to-end tests, written through replay.writers.

The world is a straight corridor along odom +x (walls at y = +-``half_width_m``). A target person
walks ahead of the robot with a lateral sway; other people walk at constant velocity. Each person
is two leg circles in the laser plane (scissoring with the gait) and a coloured figure in the
camera image. The robot follows ``follow_m`` behind the target along the corridor axis, facing it.

Everything is a pure function of the arguments (and ``seed`` for the laser noise), so two calls
give the same message payloads. Times are integer nanoseconds from ``T0_NS``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from replay.rig import Rig, load_profile
from replay.writers import BagFormat, RecordingWriter

NS = 1_000_000_000
T0_NS = 1_700_000_000 * NS
LEG_RADIUS_M = 0.06

SCAN_TOPIC = "/scan_raw"
IMAGE_TOPIC = "/usb_cam/image_raw/compressed"
INFO_TOPIC = "/usb_cam/camera_info"
ODOM_TOPIC = "/mobile_base_controller/odom"
TARGET_TOPIC = "/ground_truth/target"
OTHERS_TOPIC = "/ground_truth/others"


@dataclass(frozen=True)
class Walker:
    """A person walking at constant velocity in odom, with an optional lateral sway."""

    start_xy_m: tuple[float, float]
    velocity_mps: tuple[float, float] = (0.5, 0.0)
    sway_m: float = 0.0
    sway_hz: float = 0.15
    shirt_bgr: tuple[int, int, int] = (40, 40, 200)
    trousers_bgr: tuple[int, int, int] = (140, 60, 20)

    def xy(self, t_s: float) -> tuple[float, float]:
        """The pelvis ground point at time ``t_s``."""
        x = self.start_xy_m[0] + self.velocity_mps[0] * t_s
        y = self.start_xy_m[1] + self.velocity_mps[1] * t_s
        return (x, y + self.sway_m * math.sin(2.0 * math.pi * self.sway_hz * t_s))

    def legs_xy(self, t_s: float) -> np.ndarray:
        """Centres (2, 2) of the two leg circles: 0.2 m apart, scissoring along the heading."""
        x, y = self.xy(t_s)
        vx, vy = self.velocity_mps
        speed = math.hypot(vx, vy)
        hx, hy = (vx / speed, vy / speed) if speed > 0 else (1.0, 0.0)
        stride = 0.2 * math.sin(2.0 * math.pi * 1.8 * speed * t_s) if speed > 0 else 0.0
        side = np.array([-hy, hx]) * 0.1
        head = np.array([hx, hy]) * stride
        c = np.array([x, y])
        return np.stack([c + side + head, c - side - head])


@dataclass(frozen=True)
class SynthSpec:
    """What to write. The defaults give a 6 s recording with one target and no other people."""

    duration_s: float = 6.0
    scan_hz: float = 10.0
    odom_hz: float = 50.0
    truth_hz: float = 20.0
    target: Walker = field(default_factory=lambda: Walker((1.0, 0.0), sway_m=0.25))
    others: Sequence[Walker] = ()
    follow_m: float = 1.0
    half_width_m: float = 1.5
    truth: bool = True
    odom: bool = True
    images: bool = True
    noise_m: float = 0.005
    dropout: float = 0.01
    seed: int = 0


@dataclass(frozen=True)
class Synth:
    """A written recording and what the tests need to know about it."""

    path: Path
    spec: SynthSpec
    scan_stamps_ns: tuple[int, ...]

    def t_s(self, stamp_ns: int) -> float:
        return (stamp_ns - T0_NS) / NS


# ----------------------------------------------------------------------------- geometry


def robot_pose(spec: SynthSpec, t_s: float) -> tuple[float, float, float]:
    """(x, y, yaw) of base_footprint in odom: on the corridor axis, ``follow_m`` behind, facing."""
    tx, ty = spec.target.xy(t_s)
    rx = min(max(tx - spec.follow_m, 0.0), tx - 0.3)
    return (rx, 0.0, math.atan2(ty, tx - rx))


def _cast(origin: np.ndarray, angles: np.ndarray, circles: np.ndarray, half_width_m: float,
          range_max: float) -> np.ndarray:
    """Ranges of rays from ``origin`` at world ``angles`` onto leg circles and corridor walls."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    best = np.full(angles.size, np.inf)
    for c in circles:
        oc = origin - c
        b = d @ oc
        disc = b * b - (oc @ oc - LEG_RADIUS_M**2)
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        hit = (disc >= 0) & (t > 0)
        best = np.where(hit & (t < best), t, best)
    for wall_y in (half_width_m, -half_width_m):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wall_y - origin[1]) / d[:, 1]
        hit = np.isfinite(t) & (t > 0)
        best = np.where(hit & (t < best), t, best)
    best[best > range_max] = np.inf
    return best


def _background(width: int, height: int) -> np.ndarray:
    """A fixed textured corridor image (floor, walls, stripes) so image trackers see features."""
    img = np.zeros((height, width, 3), np.uint8)
    img[: height // 2] = (170, 175, 180)
    img[height // 2 :] = (90, 100, 110)
    for col in range(0, width, 40):
        cv2.line(img, (col, 0), (col, height // 2), (120, 125, 130), 2)
    rng = np.random.default_rng(1234)
    noise = rng.integers(-12, 13, size=img.shape, dtype=np.int16)
    return np.clip(img.astype(np.int16) + noise, 0, 255).astype(np.uint8)


def _draw_person(img: np.ndarray, rig: Rig, pose: tuple[float, float, float],
                 walker: Walker, t_s: float) -> None:
    """Draw a walker as trousers, shirt and head boxes projected through the rig's camera."""
    rx, ry, yaw = pose
    px, py = walker.xy(t_s)
    c, s = math.cos(yaw), math.sin(yaw)
    bx, by = c * (px - rx) + s * (py - ry), -s * (px - rx) + c * (py - ry)
    parts = ((0.0, 0.9, walker.trousers_bgr, 0.18), (0.9, 1.5, walker.shirt_bgr, 0.22),
             (1.5, 1.72, (150, 180, 220), 0.10))
    for z0, z1, colour, half_w in parts:
        corners = np.array([[bx, by + half_w, z1], [bx, by - half_w, z0]])
        opt = rig.base_to_optical(corners)
        if np.any(opt[:, 2] < 0.2):
            return
        uv = rig.camera.project(opt)
        (u0, v0), (u1, v1) = uv.round().astype(int)
        cv2.rectangle(img, (u0, v0), (u1, v1), colour, thickness=-1)
        dark = tuple(v // 2 for v in colour)
        for z in np.arange(z0 + 0.1, z1, 0.2):  # stripes: texture for the image trackers
            uv_z = rig.camera.project(rig.base_to_optical(np.array([[bx, by, z]])))
            v = round(float(uv_z[0, 1]))
            cv2.line(img, (u0, v), (u1, v), dark, 3)


# ----------------------------------------------------------------------------- writing


def write_recording(path: Path, spec: SynthSpec | None = None, *,
                    fmt: BagFormat = BagFormat.MCAP) -> Synth:
    """Write ``spec`` as a recording at ``path`` (a bag folder, or a bare file by its suffix)."""
    spec = spec or SynthSpec()
    rig = load_profile("tiago-webcam")
    rng = np.random.default_rng(spec.seed)
    beams, fov = 683, math.radians(240.0)
    angle_min, inc = -fov / 2, fov / (beams - 1)
    beam_angles = angle_min + inc * np.arange(beams)
    range_min, range_max = 0.02, 5.6
    cam = rig.camera
    background = _background(cam.width, cam.height)
    walkers = (spec.target, *spec.others)

    tick_ns = round(NS / spec.odom_hz)
    scan_every = max(1, round(spec.odom_hz / spec.scan_hz))
    truth_every = max(1, round(spec.odom_hz / spec.truth_hz))
    n_ticks = int(spec.duration_s * spec.odom_hz)
    laser_xyz = rig.laser_in_base.translation
    scans: list[int] = []

    with RecordingWriter(path, fmt) as w:
        m = w.msgs
        w.add_topic(SCAN_TOPIC, "sensor_msgs/msg/LaserScan")
        w.add_topic("/tf_static", "tf2_msgs/msg/TFMessage")
        if spec.images:
            w.add_topic(IMAGE_TOPIC, "sensor_msgs/msg/CompressedImage")
            w.add_topic(INFO_TOPIC, "sensor_msgs/msg/CameraInfo")
        if spec.odom:
            w.add_topic(ODOM_TOPIC, "nav_msgs/msg/Odometry")
            w.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        if spec.truth:
            w.add_topic(TARGET_TOPIC, "geometry_msgs/msg/PoseStamped")
            if spec.others:
                w.add_topic(OTHERS_TOPIC, "geometry_msgs/msg/PoseArray")

        w.write("/tf_static", T0_NS, m.tf([
            (T0_NS, "base_footprint", rig.laser_frame, laser_xyz, (0.0, 0.0, 0.0, 1.0)),
            (T0_NS, "base_footprint", rig.camera_frame, rig.camera_in_base.translation,
             (-0.5, 0.5, -0.5, 0.5)),
        ]))
        for tick in range(n_ticks):
            stamp = T0_NS + tick * tick_ns
            t = tick * tick_ns / NS
            pose = robot_pose(spec, t)
            if spec.odom:
                w.write(ODOM_TOPIC, stamp, m.odometry(stamp, "odom", "base_footprint",
                                                      x=pose[0], y=pose[1], yaw=pose[2]))
                w.write("/tf", stamp, m.tf([(stamp, "odom", "base_footprint",
                                             (pose[0], pose[1], 0.0),
                                             (0.0, 0.0, math.sin(pose[2] / 2),
                                              math.cos(pose[2] / 2)))]))
            if spec.truth and tick % truth_every == 0:
                tx, ty = spec.target.xy(t)
                w.write(TARGET_TOPIC, stamp, m.pose_stamped(stamp, "odom", x=tx, y=ty))
                if spec.others:
                    poses = [(*o.xy(t), 0.0, 0.0) for o in spec.others]
                    w.write(OTHERS_TOPIC, stamp, m.pose_array(stamp, "odom", poses))
            if tick % scan_every:
                continue
            c, s = math.cos(pose[2]), math.sin(pose[2])
            origin = np.array([pose[0] + c * laser_xyz[0] - s * laser_xyz[1],
                               pose[1] + s * laser_xyz[0] + c * laser_xyz[1]])
            circles = np.concatenate([wk.legs_xy(t) for wk in walkers])
            ranges = _cast(origin, beam_angles + pose[2], circles, spec.half_width_m, range_max)
            ranges = ranges + rng.normal(0.0, spec.noise_m, beams)
            ranges[rng.random(beams) < spec.dropout] = np.inf
            w.write(SCAN_TOPIC, stamp, m.laser_scan(
                stamp, rig.laser_frame, angle_min=angle_min, angle_increment=inc,
                range_min=range_min, range_max=range_max, ranges=ranges))
            scans.append(stamp)
            if spec.images:
                img_stamp = stamp + 10_000_000
                img = background.copy()
                order = sorted(walkers, key=lambda wk: -math.dist(wk.xy(t), pose[:2]))
                for wk in order:
                    _draw_person(img, rig, pose, wk, t)
                ok, jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
                if not ok:
                    raise RuntimeError("JPEG encoding failed")
                w.write(IMAGE_TOPIC, img_stamp,
                        m.compressed_image(img_stamp, rig.camera_frame, jpeg.tobytes(), "jpeg"))
                w.write(INFO_TOPIC, img_stamp, m.camera_info(
                    img_stamp, rig.camera_frame, width=cam.width, height=cam.height,
                    K=cam.K.reshape(9)))
    return Synth(Path(path), spec, tuple(scans))
