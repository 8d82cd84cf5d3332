"""Sensor geometry: the laser and camera poses on the base, and the projection (DESIGN 3, 5.3).

Conventions: base_footprint and sensor body frames are x forward, y left, z up. The camera
*optical* frame is z forward, x right, y down, as in ROS (REP 103).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from replay.errors import ConfigError
from replay.types import FloatArray

#: Rotation from the optical frame (z fwd, x right, y down) to a body frame (x fwd, y left, z up).
BODY_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

BUILTIN_PROFILES = ("tiago-webcam",)


@dataclass(frozen=True, eq=False)
class Transform:
    """A rigid transform: ``p_parent = rotation @ p_child + translation``."""

    rotation: FloatArray = field(default_factory=lambda: np.eye(3))
    translation: FloatArray = field(default_factory=lambda: np.zeros(3))

    def apply(self, pts: FloatArray) -> FloatArray:
        """Map (N, 3) child-frame points into the parent frame."""
        return np.asarray(pts, dtype=np.float64) @ self.rotation.T + self.translation

    def inverse_apply(self, pts: FloatArray) -> FloatArray:
        """Map (N, 3) parent-frame points into the child frame."""
        return (np.asarray(pts, dtype=np.float64) - self.translation) @ self.rotation

    def compose(self, child: Transform) -> Transform:
        """``self * child``: the child's transform expressed in self's parent frame."""
        return Transform(
            self.rotation @ child.rotation, self.rotation @ child.translation + self.translation
        )

    @property
    def yaw_rad(self) -> float:
        return math.atan2(float(self.rotation[1, 0]), float(self.rotation[0, 0]))

    @staticmethod
    def from_quaternion(xyz: Any, xyzw: Any) -> Transform:
        x, y, z, w = (float(v) for v in xyzw)
        n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
        x, y, z, w = x / n, y / n, z / n, w / n
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        return Transform(rot, np.asarray(xyz, dtype=np.float64).reshape(3))

    @staticmethod
    def from_rpy(xyz: Any, rpy: Any) -> Transform:
        r, p, y = (float(v) for v in rpy)
        cr, sr, cp, sp, cy, sy = (
            math.cos(r),
            math.sin(r),
            math.cos(p),
            math.sin(p),
            math.cos(y),
            math.sin(y),
        )
        rot = np.array(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ]
        )
        return Transform(rot, np.asarray(xyz, dtype=np.float64).reshape(3))


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A pinhole camera with optional plumb-bob distortion (the CameraInfo model)."""

    width: int
    height: int
    K: FloatArray
    D: FloatArray = field(default_factory=lambda: np.zeros(5))

    @staticmethod
    def from_hfov(width: int, height: int, hfov_deg: float) -> CameraModel:
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        K = np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])
        return CameraModel(width, height, K)

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan2(self.width / 2.0, float(self.K[0, 0])))

    def project(self, pts_optical: FloatArray) -> FloatArray:
        """Project (N, 3) optical-frame points to (N, 2) pixels (u, v). Points must have z > 0."""
        pts = np.asarray(pts_optical, dtype=np.float64).reshape(-1, 3)
        if np.any(self.D != 0):
            import cv2

            uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.D)
            return np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        z = pts[:, 2]
        u = self.K[0, 0] * pts[:, 0] / z + self.K[0, 2]
        v = self.K[1, 1] * pts[:, 1] / z + self.K[1, 2]
        return np.stack([u, v], axis=1)


@dataclass(frozen=True, eq=False)
class Rig:
    """Laser and camera poses in base_footprint plus the camera model.

    ``source`` says where it came from, e.g. ``"tf_static+camera_info"`` or
    ``"profile:tiago-webcam"``; ``replay info`` reports it.
    """

    laser_in_base: Transform
    camera_in_base: Transform  # of the camera *optical* frame
    camera: CameraModel
    source: str
    laser_frame: str = "base_laser_link"
    camera_frame: str = "usb_cam_optical_frame"

    def laser_to_base(self, xy_laser: FloatArray) -> FloatArray:
        """Move (N, 2) laser-plane points into base_footprint (N, 3)."""
        xy = np.asarray(xy_laser, dtype=np.float64).reshape(-1, 2)
        return self.laser_in_base.apply(np.column_stack([xy, np.zeros(len(xy))]))

    def base_to_laser(self, xyz_base: FloatArray) -> FloatArray:
        """Move (N, 3) base points into the laser frame and drop z: (N, 2)."""
        return self.laser_in_base.inverse_apply(xyz_base)[:, :2]

    def base_to_optical(self, xyz_base: FloatArray) -> FloatArray:
        return self.camera_in_base.inverse_apply(xyz_base)

    def summary(self) -> dict[str, Any]:
        """A short JSON-able description, for ``replay info`` and manifests."""
        return {
            "source": self.source,
            "laser_xyz_m": [round(float(v), 4) for v in self.laser_in_base.translation],
            "camera_xyz_m": [round(float(v), 4) for v in self.camera_in_base.translation],
            "camera_size": [self.camera.width, self.camera.height],
            "camera_hfov_deg": round(self.camera.hfov_deg, 2),
        }


def load_profile(name_or_path: str | Path) -> Rig:
    """Load a built-in rig profile by name, or a rig TOML file by path."""
    text: str
    if str(name_or_path) in BUILTIN_PROFILES:
        text = resources.files("replay").joinpath(f"data/{name_or_path}.toml").read_text()
        where = f"profile:{name_or_path}"
        origin: str | Path = str(name_or_path)
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ConfigError(
                f"no such rig profile (built-in: {', '.join(BUILTIN_PROFILES)})", path=path
            )
        text = path.read_text()
        where = f"file:{path}"
        origin = path
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"malformed rig TOML: {err}", path=origin) from err
    return rig_from_mapping(doc, source=where, origin=origin)


def _builtin_camera() -> dict[str, Any]:
    text = resources.files("replay").joinpath(f"data/{BUILTIN_PROFILES[0]}.toml").read_text()
    camera: dict[str, Any] = tomllib.loads(text)["camera"]
    return camera


def rig_from_mapping(doc: dict[str, Any], *, source: str, origin: str | Path = "rig") -> Rig:
    """Build a Rig from the rig TOML schema (see replay/data/tiago-webcam.toml).

    ``[camera]`` may be left out (a laser-only robot): the built-in profile's camera then stands
    in, so that the camera-less trackers run and camera-using ones see no image anyway.
    """
    try:
        laser = doc["laser"]
        cam = doc["camera"] if "camera" in doc else _builtin_camera()
        laser_tf = Transform.from_rpy(laser.get("xyz", [0, 0, 0]), laser.get("rpy", [0, 0, 0]))
        body = Transform.from_rpy(cam.get("xyz", [0, 0, 0]), cam.get("rpy", [0, 0, 0]))
        cam_tf = Transform(body.rotation @ BODY_FROM_OPTICAL, body.translation)
        width, height = int(cam["width"]), int(cam["height"])
        if "fx" in cam:
            K = np.array(
                [
                    [float(cam["fx"]), 0.0, float(cam.get("cx", width / 2))],
                    [0.0, float(cam.get("fy", cam["fx"])), float(cam.get("cy", height / 2))],
                    [0.0, 0.0, 1.0],
                ]
            )
            model = CameraModel(width, height, K)
        else:
            model = CameraModel.from_hfov(width, height, float(cam["hfov_deg"]))
        dist = np.asarray(cam.get("distortion", [0.0] * 5), dtype=np.float64)
        model = CameraModel(model.width, model.height, model.K, dist)
    except (KeyError, TypeError, ValueError) as err:
        raise ConfigError(f"bad rig definition: missing or invalid {err}", path=origin) from err
    if width <= 0 or height <= 0:
        raise ConfigError("camera width and height must be positive", path=origin)
    return Rig(
        laser_tf,
        cam_tf,
        model,
        source,
        laser_frame=str(laser.get("frame_id", "base_laser_link")),
        camera_frame=str(cam.get("frame_id", "usb_cam_optical_frame")),
    )
