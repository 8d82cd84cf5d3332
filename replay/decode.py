"""Message objects -> numbers: pure functions, no file I/O (DESIGN 3).

Messages come from rosbags' typestores (ROS 1 or ROS 2); field names differ only in case
(``K`` vs ``k``), which the accessors below hide. Images decode lazily through OpenCV.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from replay.errors import DecodeError
from replay.rig import CameraModel, Transform
from replay.types import CameraImage, FloatArray, ImageArray, Pose2D, Scan

NS = 1_000_000_000

SCAN_TYPES = frozenset({"sensor_msgs/msg/LaserScan"})
RAW_IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image"})
COMPRESSED_IMAGE_TYPES = frozenset({"sensor_msgs/msg/CompressedImage"})
IMAGE_TYPES = RAW_IMAGE_TYPES | COMPRESSED_IMAGE_TYPES
CAMERA_INFO_TYPES = frozenset({"sensor_msgs/msg/CameraInfo"})
ODOM_TYPES = frozenset({"nav_msgs/msg/Odometry"})
TF_TYPES = frozenset({"tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"})
POSE_TYPES = frozenset({"geometry_msgs/msg/PoseStamped"})
POSE_ARRAY_TYPES = frozenset({"geometry_msgs/msg/PoseArray"})


def frame_name(frame_id: str) -> str:
    """Frame ids are compared without a leading slash (ROS 1 writes ``/base_laser_link``)."""
    return str(frame_id).strip().lstrip("/")


def stamp_ns(msg: Any) -> int:
    """The header stamp of a message in integer nanoseconds."""
    t = msg.header.stamp
    return int(t.sec) * NS + int(t.nanosec)


def _field(msg: Any, name: str) -> Any:
    """ROS 1 CameraInfo spells ``K``/``D``, ROS 2 ``k``/``d``; a message with neither (a damaged
    or foreign message) is a DecodeError."""
    for n in (name, name.upper()):
        if hasattr(msg, n):
            return getattr(msg, n)
    raise DecodeError(f"{type(msg).__name__} has no field {name!r}")


# --------------------------------------------------------------------------- laser


def laser_scan(msg: Any) -> Scan:
    """A LaserScan with every invalid return as NaN: NaN, inf, 0, below range_min, above range_max.

    Invalid returns are kept as NaN, never clamped to a range limit, so a tracker cannot mistake
    a missing return for an obstacle at the limit.
    """
    ranges = np.array(msg.ranges, dtype=np.float64)
    rmin, rmax = float(msg.range_min), float(msg.range_max)
    lo = rmin if math.isfinite(rmin) and rmin > 0 else 0.0
    hi = rmax if math.isfinite(rmax) and rmax > 0 else math.inf
    # NaN compares False everywhere and stays NaN; everything else outside [lo, hi] or <= 0
    bad = ranges < lo if lo > 0 else ranges <= 0.0
    bad |= ranges > hi if hi < math.inf else np.isinf(ranges)
    if lo > 0:
        bad |= np.isneginf(ranges)
    ranges[bad] = np.nan
    return Scan(
        stamp_ns=stamp_ns(msg), frame_id=frame_name(msg.header.frame_id),
        angle_min=float(msg.angle_min), angle_increment=float(msg.angle_increment),
        range_min=rmin, range_max=rmax, ranges_m=ranges,
    )


# --------------------------------------------------------------------------- images

#: Raw encodings: bytes per pixel and the OpenCV conversion to BGR (None: already BGR).
RAW_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "bgr8": (3, None),
    "8uc3": (3, None),
    "rgb8": (3, cv2.COLOR_RGB2BGR),
    "rgba8": (4, cv2.COLOR_RGBA2BGR),
    "bgra8": (4, cv2.COLOR_BGRA2BGR),
    "8uc4": (4, cv2.COLOR_BGRA2BGR),
    "mono8": (1, cv2.COLOR_GRAY2BGR),
    "8uc1": (1, cv2.COLOR_GRAY2BGR),
    "mono16": (2, cv2.COLOR_GRAY2BGR),
    "16uc1": (2, cv2.COLOR_GRAY2BGR),
    "uyvy": (2, cv2.COLOR_YUV2BGR_UYVY),
    "yuv422": (2, cv2.COLOR_YUV2BGR_UYVY),  # ROS's yuv422 is UYVY byte order
    "yuyv": (2, cv2.COLOR_YUV2BGR_YUYV),
    "yuv422_yuy2": (2, cv2.COLOR_YUV2BGR_YUYV),
}


def check_raw(size: int, width: int, height: int, step: int, encoding: str) -> int:
    """Raise DecodeError unless a raw image of this geometry fits ``size`` bytes; the step."""
    enc = encoding.strip().lower()
    if enc not in RAW_ENCODINGS:
        raise DecodeError(f"image encoding {encoding!r} is not supported "
                          f"(known: {', '.join(sorted(RAW_ENCODINGS))})")
    row = width * RAW_ENCODINGS[enc][0]
    step = step or row
    if width <= 0 or height <= 0 or step < row or size < step * (height - 1) + row:
        raise DecodeError(f"empty or short {encoding} image ({width}x{height}, step {step}, "
                          f"{size} bytes)")
    return step


def decode_raw(data: bytes, width: int, height: int, step: int, encoding: str,
               *, bigendian: bool = False) -> ImageArray:
    """Raw sensor_msgs/Image bytes -> BGR uint8 (H, W, 3)."""
    step = check_raw(len(data), width, height, step, encoding)
    enc = encoding.strip().lower()
    bpp, code = RAW_ENCODINGS[enc]
    row = width * bpp
    buf = np.frombuffer(data, dtype=np.uint8, count=min(len(data), step * height))
    if buf.size < step * height:
        buf = np.concatenate([buf, np.zeros(step * height - buf.size, np.uint8)])
    rows = buf.reshape(height, step)[:, :row]
    if bpp == 2 and enc in {"mono16", "16uc1"}:
        px = rows.copy().view(">u2" if bigendian else "<u2").reshape(height, width)
        gray = (px >> 8).astype(np.uint8)
        return np.asarray(cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    img = np.ascontiguousarray(rows)
    if bpp > 1:
        img = img.reshape(height, width, bpp)
    if code is None:
        return np.asarray(img, dtype=np.uint8)
    return np.asarray(cv2.cvtColor(img, code), dtype=np.uint8)


#: Leading bytes of the compressed payloads; a cheap check at pairing time, before any decoding.
IMAGE_MAGIC = {"jpeg": b"\xff\xd8", "png": b"\x89PNG"}


def compressed_kind(fmt: str) -> str:
    """``"jpeg"`` or ``"png"`` from real-world format strings ("bgr8; jpeg compressed bgr8")."""
    low = fmt.lower()
    if "compresseddepth" in low:
        raise DecodeError(f"compressed depth images are not supported (format {fmt!r})")
    if "png" in low:
        return "png"
    if "jpeg" in low or "jpg" in low or not low.strip():
        return "jpeg"
    raise DecodeError(f"compressed image format {fmt!r} is neither jpeg nor png")


def decode_compressed(data: bytes) -> ImageArray:
    """JPEG/PNG bytes -> BGR uint8 through cv2.imdecode."""
    if not data:
        raise DecodeError("empty compressed image")
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None or img.size == 0:
        raise DecodeError(f"undecodable compressed image ({len(data)} bytes)")
    return np.asarray(img, dtype=np.uint8)


def image(msg: Any, msgtype: str, *, path: Path | None = None) -> CameraImage:
    """An Image or CompressedImage as a CameraImage whose pixels decode only when asked.

    Cheap checks (empty, wrong magic, short raw data) raise DecodeError now; a payload that
    only fails inside the codec raises DecodeError (naming ``path``) when ``.bgr`` is read.
    """
    data = np.ascontiguousarray(msg.data, dtype=np.uint8).tobytes()
    if not data:
        raise DecodeError("empty image")
    decoder: Callable[[], ImageArray]
    if msgtype in COMPRESSED_IMAGE_TYPES:
        encoding = str(msg.format)
        kind = compressed_kind(encoding) if encoding else "jpeg"
        encoding = encoding or kind
        if not data.startswith(IMAGE_MAGIC[kind]) and not data.startswith(
                tuple(IMAGE_MAGIC.values())):
            raise DecodeError(f"compressed image is neither JPEG nor PNG data ({len(data)} bytes)")

        def decoder() -> ImageArray:
            return _named(decode_compressed, path, data)
    else:
        encoding = str(msg.encoding)
        width, height, step = int(msg.width), int(msg.height), int(msg.step)
        bigendian = bool(msg.is_bigendian)
        check_raw(len(data), width, height, step, encoding)

        def decoder() -> ImageArray:
            return _named(decode_raw, path, data, width, height, step, encoding,
                          bigendian=bigendian)
    return CameraImage(stamp_ns=stamp_ns(msg), frame_id=frame_name(msg.header.frame_id),
                       encoding=encoding, data=data, decoder=decoder)


def _named(fn: Callable[..., ImageArray], path: Path | None, *args: Any, **kw: Any
           ) -> ImageArray:
    """Run a decoder; any failure is a one-line DecodeError naming the recording."""
    try:
        return fn(*args, **kw)
    except DecodeError as err:
        raise DecodeError(err.reason, path=path) from err
    except Exception as err:
        raise DecodeError(f"undecodable image ({err})", path=path) from err


# --------------------------------------------------------------------------- geometry


def yaw_of(q: Any) -> float:
    """Yaw (rotation about z) of a geometry_msgs/Quaternion."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def camera_info(msg: Any) -> CameraModel:
    """CameraInfo -> CameraModel; raises DecodeError when it holds no calibration."""
    K = np.asarray(_field(msg, "k"), dtype=np.float64).reshape(-1)
    width, height = int(getattr(msg, "width", 0)), int(getattr(msg, "height", 0))
    if K.size != 9 or not np.all(np.isfinite(K)) or K[0] <= 0 or K[4] <= 0:
        raise DecodeError("camera_info has no calibration (K is zero)")
    if width <= 0 or height <= 0:
        raise DecodeError("camera_info has no image size")
    D = np.asarray(_field(msg, "d"), dtype=np.float64).reshape(-1)
    D5 = np.zeros(5)
    D5[: min(5, D.size)] = D[:5]
    D5 = D5 if np.all(np.isfinite(D5)) else np.zeros(5)
    return CameraModel(width, height, K.reshape(3, 3), D5)


def odometry_xyyaw(msg: Any) -> tuple[float, float, float]:
    """Odometry -> (x, y, yaw) of the base in odom; the cheap form the frame buffers keep."""
    p = msg.pose.pose
    return float(p.position.x), float(p.position.y), yaw_of(p.orientation)


def odometry(msg: Any) -> tuple[int, Pose2D]:
    """Odometry -> (stamp_ns, base pose in odom)."""
    return stamp_ns(msg), Pose2D(*odometry_xyyaw(msg))


TfEdge = tuple[int, str, str, Transform]


def tf_message(msg: Any) -> list[TfEdge]:
    """TFMessage (tf2 or legacy tf) -> [(stamp_ns, parent, child, Transform child->parent)]."""
    out: list[TfEdge] = []
    for t in msg.transforms:
        tr, rot = t.transform.translation, t.transform.rotation
        tf = Transform.from_quaternion((tr.x, tr.y, tr.z), (rot.x, rot.y, rot.z, rot.w))
        out.append((stamp_ns(t), frame_name(t.header.frame_id), frame_name(t.child_frame_id), tf))
    return out


def pose_stamped(msg: Any) -> tuple[int, tuple[float, float]]:
    """PoseStamped truth -> (stamp_ns, (x, y))."""
    p = msg.pose.position
    return stamp_ns(msg), (float(p.x), float(p.y))


def pose_array(msg: Any) -> tuple[int, FloatArray]:
    """PoseArray truth -> (stamp_ns, (M, 2) positions)."""
    poses = msg.poses
    xy = np.empty((len(poses), 2), dtype=np.float64)
    for k, p in enumerate(poses):
        pos = p.position
        xy[k, 0] = pos.x
        xy[k, 1] = pos.y
    return stamp_ns(msg), xy
