"""In-memory Frames with a known person: two leg circles walking ahead of a following robot
towards a wall, plus a camera image with the person drawn through the rig (tracker tests).

Pure functions of their arguments (``seed`` drives the laser noise), so two calls give equal data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from synth import _cast as synth_cast

from replay.rig import Rig, load_profile
from replay.types import CameraImage, Frame, Pose2D, Scan, Truth

NS = 1_000_000_000
T0_NS = 1_700_000_000 * NS
BEAMS = 683
FOV_RAD = math.radians(240.0)
RANGE_MAX_M = 5.6


@dataclass(frozen=True)
class Scene:
    """A person walking along odom +x towards a wall at ``wall_x_m``; the robot follows."""

    n_frames: int = 30
    dt_s: float = 0.1
    start_x_m: float = 1.3
    speed_mps: float = 0.5
    follow_m: float = 1.2
    wall_x_m: float = 5.0
    images: bool = True
    noise_m: float = 0.005
    stride_m: float = 0.12
    sway_m: float = 0.05
    #: None: the robot follows ``follow_m`` behind; else it drives along +x at this speed.
    robot_speed_mps: float | None = None
    seed: int = 0

    def person_xy(self, t_s: float) -> tuple[float, float]:
        sway = self.sway_m * math.sin(2.0 * math.pi * 0.3 * t_s)
        return (self.start_x_m + self.speed_mps * t_s, sway)

    def robot_pose(self, t_s: float) -> Pose2D:
        if self.robot_speed_mps is not None:
            return Pose2D(self.robot_speed_mps * t_s, 0.0, 0.0)
        return Pose2D(max(0.0, self.person_xy(t_s)[0] - self.follow_m - 0.202), 0.0, 0.0)

    def legs_xy(self, t_s: float) -> np.ndarray:
        """(2, 2) odom centres of the legs: 0.22 m apart, scissoring +-stride_m along x."""
        x, y = self.person_xy(t_s)
        stride = self.stride_m * math.sin(2.0 * math.pi * 0.9 * t_s)
        return np.array([[x + stride, y + 0.11], [x - stride, y - 0.11]])


def ranges_m(origin: np.ndarray, angles: np.ndarray, legs: np.ndarray,
             wall_x_m: float) -> np.ndarray:
    """Ray lengths from ``origin`` along odom ``angles`` onto the leg circles and the wall."""
    # The leg circles as tests/synth.py casts them, with its corridor walls pushed out of range.
    best = synth_cast(origin, angles, legs, 1e6, RANGE_MAX_M)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wall_x_m - origin[0]) / np.cos(angles)
    best = np.where(np.isfinite(t) & (t > 0) & (t < best), t, best)
    best[best > RANGE_MAX_M] = np.nan
    return best


def draw_person(rig: Rig, base_xy: tuple[float, float]) -> np.ndarray:
    """A textured background with the person (blue striped trousers, red shirt) drawn on it."""
    h, w = rig.camera.height, rig.camera.width
    img = np.full((h, w, 3), (150, 160, 170), np.uint8)
    img[h // 2 :] = (80, 95, 105)
    for col in range(0, w, 37):
        cv2.line(img, (col, 0), (col + 20, h // 2), (110, 120, 125), 2)
    bx, by = base_xy
    for z0, z1, colour in ((0.0, 0.9, (150, 50, 20)), (0.9, 1.5, (30, 30, 200))):
        corners = np.array([[bx, by + 0.18, z1], [bx, by - 0.18, z0]])
        opt = rig.base_to_optical(corners)
        if np.any(opt[:, 2] < 0.2):
            continue
        (u0, v0), (u1, v1) = rig.camera.project(opt).round().astype(int)
        cv2.rectangle(img, (u0, v0), (u1, v1), colour, thickness=-1)
        for v in range(v0 + 6, v1, 18):
            cv2.line(img, (u0, v), (u1, v), tuple(c // 2 for c in colour), 4)
    return img


BEAM_INC_RAD = FOV_RAD / (BEAMS - 1)


def scan_angles() -> np.ndarray:
    """The BEAMS beam angles over FOV_RAD, first beam at -FOV_RAD / 2 (the Hokuyo's layout)."""
    return -FOV_RAD / 2 + BEAM_INC_RAD * np.arange(BEAMS)


def make_frames(scene: Scene | None = None, rig: Rig | None = None) -> list[Frame]:
    """The scene's frames: scan (683 beams over 240 deg), bgr8 image, odom pose and truth."""
    scene = scene or Scene()
    rig = rig or load_profile("tiago-webcam")
    rng = np.random.default_rng(scene.seed)
    beam_angles = scan_angles()
    laser_x = float(rig.laser_in_base.translation[0])
    frames = []
    for i in range(scene.n_frames):
        t = i * scene.dt_s
        stamp = T0_NS + round(t * NS)
        pose = scene.robot_pose(t)
        origin = np.array([pose.x_m + laser_x, pose.y_m])
        r = ranges_m(origin, beam_angles, scene.legs_xy(t), scene.wall_x_m)
        r = r + rng.normal(0.0, scene.noise_m, BEAMS)
        scan = Scan(stamp, rig.laser_frame, -FOV_RAD / 2, BEAM_INC_RAD, 0.02, RANGE_MAX_M, r)
        image = None
        if scene.images:
            base = pose.from_odom(np.array([scene.person_xy(t)]))[0]
            img = draw_person(rig, (float(base[0]), float(base[1])))
            image = CameraImage(stamp, rig.camera_frame, "bgr8", b"", decoder=lambda im=img: im)
        truth = Truth(scene.person_xy(t))
        frames.append(Frame(i, stamp, stamp, scan, image, pose, truth))
    return frames


def truth_in_laser(frame: Frame, rig: Rig) -> np.ndarray:
    """The frame's truth target in laser-frame metres."""
    assert frame.truth is not None
    assert frame.truth.target_xy_m is not None
    assert frame.pose is not None
    base = frame.pose.from_odom(np.array([frame.truth.target_xy_m]))
    return rig.base_to_laser(np.column_stack([base, np.zeros(1)]))[0]
