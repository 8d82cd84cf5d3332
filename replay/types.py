"""The data that flows from a recording to the trackers: scans, images, poses, truth, frames.

All times are integer nanoseconds; units are in the names.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ImageArray = npt.NDArray[np.uint8]


@dataclass(frozen=True, eq=False)
class Scan:
    """One LaserScan with invalid returns as NaN (DESIGN 3)."""

    stamp_ns: int
    frame_id: str
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges_m: FloatArray

    @functools.cached_property
    def angles(self) -> FloatArray:
        """Bearing of every beam in radians (laser frame, +x forward, +y left)."""
        return self.angle_min + self.angle_increment * np.arange(
            self.ranges_m.size, dtype=np.float64
        )

    @functools.cached_property
    def points_xy(self) -> FloatArray:
        """Every beam as (x, y) in metres in the laser frame; NaN rows for invalid returns."""
        r = self.ranges_m
        return np.stack([r * np.cos(self.angles), r * np.sin(self.angles)], axis=1)

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        return np.isfinite(self.ranges_m)


@dataclass(frozen=True, eq=False)
class CameraImage:
    """A camera image whose pixels are decoded only when asked for (DESIGN 3: decode lazily).

    ``data`` keeps the payload as recorded (JPEG/PNG bytes for CompressedImage, raw bytes for
    Image) so that sinks can pass compressed images through without re-encoding.
    """

    stamp_ns: int
    frame_id: str
    encoding: str
    data: bytes
    decoder: Callable[[], ImageArray] = field(repr=False)

    @functools.cached_property
    def bgr(self) -> ImageArray:
        """The image as BGR uint8 (H, W, 3); raises DecodeError when it cannot be decoded."""
        return self.decoder()

    @property
    def is_jpeg(self) -> bool:
        return "jpeg" in self.encoding.lower() or "jpg" in self.encoding.lower()


@dataclass(frozen=True)
class Pose2D:
    """The robot base (base_footprint) in the odom frame."""

    x_m: float
    y_m: float
    yaw_rad: float

    def to_odom(self, xy_base: FloatArray) -> FloatArray:
        """Move (N, 2) base-frame points into odom."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        pts = np.asarray(xy_base, dtype=np.float64).reshape(-1, 2)
        return np.stack(
            [self.x_m + c * pts[:, 0] - s * pts[:, 1], self.y_m + s * pts[:, 0] + c * pts[:, 1]],
            axis=1,
        )

    def from_odom(self, xy_odom: FloatArray) -> FloatArray:
        """Move (N, 2) odom points into the base frame."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        pts = np.asarray(xy_odom, dtype=np.float64).reshape(-1, 2)
        dx, dy = pts[:, 0] - self.x_m, pts[:, 1] - self.y_m
        return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)


@dataclass(frozen=True, eq=False)
class Truth:
    """Ground truth at a frame stamp, in the odom frame (DESIGN 7)."""

    target_xy_m: tuple[float, float] | None
    others_xy_m: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    #: The others' ids, in the order of ``others_xy_m`` (empty when the truth has none).
    others_ids: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Frame:
    """One scan with the image nearest in stamp, the interpolated pose and truth (DESIGN 3)."""

    index: int
    stamp_ns: int
    log_ns: int
    scan: Scan
    image: CameraImage | None = None
    pose: Pose2D | None = None
    truth: Truth | None = None
