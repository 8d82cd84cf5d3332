"""Writing recordings through the rosbags writers (and mcap's ROS 1 writer), never by hand.

The simulator and the tests use this to produce every format `replay` reads (DESIGN 3):

- ``BagFormat.ROS1``: a ROS 1 ``.bag`` (chunks uncompressed, bz2 or lz4), Noetic typestore;
  a path ending in ``.mcap`` gives a bare MCAP with ``ros1msg`` schemas (mcap-ros1-support).
- ``BagFormat.MCAP`` / ``BagFormat.SQLITE3``: a ROS 2 bag folder (Jazzy typestore, zstd ``file``
  or ``message`` compression); a path ending in ``.mcap`` / ``.db3`` gives the bare storage file.

The recording is written beside ``path`` under a temporary name and renamed onto it only when the
``with`` block exits cleanly, so a crash never leaves a half-written recording behind.
"""

from __future__ import annotations

import contextlib
import enum
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from replay.errors import OutputError

NS = 1_000_000_000

#: ROS 1 Noetic's typestore lacks the tf messages; their definitions as rosbag records them.
ROS1_EXTRA_TYPES = {
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "tf/msg/tfMessage": "geometry_msgs/TransformStamped[] transforms",
}


class BagFormat(enum.StrEnum):
    """Container formats the writer produces."""

    MCAP = "mcap"
    SQLITE3 = "sqlite3"
    ROS1 = "ros1"


def typestore_for(fmt: BagFormat) -> Typestore:
    """The typestore messages of ``fmt`` are built and serialised with."""
    if fmt is BagFormat.ROS1:
        store = get_typestore(Stores.ROS1_NOETIC)
        for name, text in ROS1_EXTRA_TYPES.items():
            store.register(get_types_from_msg(text, name))
        return store
    return get_typestore(Stores.ROS2_JAZZY)


def _time(store: Typestore, stamp_ns: int) -> Any:
    sec, nsec = divmod(int(stamp_ns), NS)
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def _quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


class MessageFactory:
    """Builds messages of one typestore; stamps are int nanoseconds, angles radians."""

    def __init__(self, store: Typestore, *, ros1: bool) -> None:
        self.store = store
        self.ros1 = ros1
        self._t = store.types

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        kw: dict[str, Any] = {"stamp": _time(self.store, stamp_ns), "frame_id": frame_id}
        if self.ros1:
            kw["seq"] = 0
        return self._t["std_msgs/msg/Header"](**kw)

    def laser_scan(
        self, stamp_ns: int, frame_id: str, *, angle_min: float, angle_increment: float,
        range_min: float, range_max: float, ranges: Any, intensities: Any = None,
        scan_time: float = 0.1, time_increment: float = 0.0,
    ) -> Any:
        r = np.asarray(ranges, dtype=np.float32)
        inten = np.asarray([] if intensities is None else intensities, dtype=np.float32)

        def f32(v: float) -> float:  # the message's float32 fields, as a reader gets them back
            return float(np.float32(v))

        return self._t["sensor_msgs/msg/LaserScan"](
            header=self.header(stamp_ns, frame_id), angle_min=f32(angle_min),
            angle_max=f32(angle_min + angle_increment * max(r.size - 1, 0)),
            angle_increment=f32(angle_increment), time_increment=f32(time_increment),
            scan_time=f32(scan_time), range_min=f32(range_min), range_max=f32(range_max),
            ranges=r, intensities=inten,
        )

    def image(self, stamp_ns: int, frame_id: str, array: np.ndarray, encoding: str) -> Any:
        arr = np.ascontiguousarray(array)
        height, width = int(arr.shape[0]), int(arr.shape[1]) if arr.ndim > 1 else 0
        step = int(arr.strides[0]) if arr.ndim > 1 else 0
        if encoding.lower() in {"uyvy", "yuyv", "yuv422", "yuv422_yuy2"} and arr.ndim == 2:
            width //= 2  # a packed (H, 2W) byte array holds W pixels of 2 bytes each
        return self._t["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame_id), height=height, width=width,
            encoding=encoding, is_bigendian=0, step=step,
            data=np.frombuffer(arr.tobytes(), dtype=np.uint8),
        )

    def compressed_image(self, stamp_ns: int, frame_id: str, data: bytes, format: str) -> Any:
        return self._t["sensor_msgs/msg/CompressedImage"](
            header=self.header(stamp_ns, frame_id), format=format,
            data=np.frombuffer(bytes(data), dtype=np.uint8),
        )

    def camera_info(
        self, stamp_ns: int, frame_id: str, *, width: int, height: int, K: Sequence[float],
        D: Sequence[float] = (0, 0, 0, 0, 0), distortion_model: str = "plumb_bob",
    ) -> Any:
        k = np.asarray(K, dtype=np.float64).reshape(9)
        p = np.array([k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0])
        names = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        arrays = (np.asarray(D, dtype=np.float64), k, np.eye(3).reshape(9), p)
        roi = self._t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return self._t["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp_ns, frame_id), height=int(height), width=int(width),
            distortion_model=distortion_model, binning_x=0, binning_y=0, roi=roi,
            **dict(zip(names, arrays, strict=True)),
        )

    def _pose(self, x: float, y: float, z: float, quat: Sequence[float]) -> Any:
        t = self._t
        return t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
            orientation=t["geometry_msgs/msg/Quaternion"](*(float(v) for v in quat)),
        )

    def odometry(
        self, stamp_ns: int, frame_id: str, child_frame_id: str, *, x: float, y: float,
        yaw: float, vx: float = 0.0, wz: float = 0.0,
    ) -> Any:
        t = self._t
        vec = t["geometry_msgs/msg/Vector3"]
        cov = np.zeros(36, dtype=np.float64)
        return t["nav_msgs/msg/Odometry"](
            header=self.header(stamp_ns, frame_id), child_frame_id=child_frame_id,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](
                pose=self._pose(x, y, 0.0, _quat_from_yaw(yaw)), covariance=cov),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](
                    linear=vec(x=float(vx), y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=float(wz))),
                covariance=cov.copy()),
        )

    def tf(
        self, transforms: Sequence[tuple[int, str, str, Sequence[float], Sequence[float]]],
        *, msgtype: str = "tf2_msgs/msg/TFMessage",
    ) -> Any:
        """(stamp_ns, parent, child, xyz, quat_xyzw) tuples as a TFMessage."""
        t = self._t
        out = []
        for stamp_ns, parent, child, xyz, quat in transforms:
            out.append(t["geometry_msgs/msg/TransformStamped"](
                header=self.header(stamp_ns, parent), child_frame_id=child,
                transform=t["geometry_msgs/msg/Transform"](
                    translation=t["geometry_msgs/msg/Vector3"](*(float(v) for v in xyz)),
                    rotation=t["geometry_msgs/msg/Quaternion"](*(float(v) for v in quat)),
                ),
            ))
        return t[msgtype](transforms=out)

    def pose_stamped(
        self, stamp_ns: int, frame_id: str, *, x: float, y: float, z: float = 0.0, yaw: float = 0.0
    ) -> Any:
        return self._t["geometry_msgs/msg/PoseStamped"](
            header=self.header(stamp_ns, frame_id), pose=self._pose(x, y, z, _quat_from_yaw(yaw))
        )

    def pose_array(
        self, stamp_ns: int, frame_id: str, poses: Sequence[tuple[float, float, float, float]]
    ) -> Any:
        """Poses as (x, y, z, yaw) tuples."""
        return self._t["geometry_msgs/msg/PoseArray"](
            header=self.header(stamp_ns, frame_id),
            poses=[self._pose(x, y, z, _quat_from_yaw(yaw)) for x, y, z, yaw in poses],
        )


def _ros1_mcap_message(msgtype: str, full_text: str, payload: bytes) -> Any:
    """Adapt rosbags-serialised bytes to the genpy-like object mcap-ros1's writer expects."""
    ros1_name = msgtype.replace("/msg/", "/")
    cls = type("RosbagsMessage", (), {"_type": ros1_name, "_full_text": full_text,
                                      "serialize": lambda self, buf: buf.write(payload)})
    return cls()


class RecordingWriter:
    """Context manager writing one recording; renames onto ``path`` only on a clean exit.

    Compression: ros1 ``None | "bz2" | "lz4"`` (chunks); ros2 ``None | "file" | "message"`` (zstd).
    """

    def __init__(self, path: Path, fmt: BagFormat, *, compression: str | None = None) -> None:
        self.path = Path(path)
        self.fmt = BagFormat(fmt)
        self.compression = compression
        self.store = typestore_for(self.fmt)
        self.msgs = MessageFactory(self.store, ros1=self.fmt is BagFormat.ROS1)
        suffix = self.path.suffix.lower()
        self.bare = (self.fmt is BagFormat.MCAP and suffix == ".mcap") or (
            self.fmt is BagFormat.SQLITE3 and suffix == ".db3")
        self.ros1_mcap = self.fmt is BagFormat.ROS1 and suffix == ".mcap"
        allowed = {BagFormat.ROS1: {None, "bz2", "lz4"}}.get(self.fmt, {None, "file", "message"})
        if self.ros1_mcap:
            allowed = {None}
        if compression not in allowed:
            choices = sorted(map(str, allowed))
            raise OutputError(f"compression {compression!r} is not one of {choices} for "
                              f"{self.fmt.value}", path=self.path)
        self._tmpdir: Path | None = None
        self._writer: Any = None
        self._mcap_file: Any = None
        self._conns: dict[str, tuple[str, Connection | None]] = {}
        self._ros1_defs: dict[str, str] = {}

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> RecordingWriter:
        if self.path.exists():
            raise OutputError("exists already, not overwriting", path=self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmpdir = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        inner = self._tmpdir / (self.path.stem if self.bare else self.path.name)
        if self.fmt is BagFormat.ROS1 and self.ros1_mcap:
            from mcap_ros1.writer import Writer as McapRos1Writer

            self._mcap_file = inner.open("wb")
            self._writer = McapRos1Writer(self._mcap_file)
        elif self.fmt is BagFormat.ROS1:
            self._writer = Writer1(inner)
            if self.compression:
                self._writer.set_compression(Writer1.CompressionFormat[self.compression.upper()])
            self._writer.open()
        else:
            plugin = StoragePlugin.MCAP if self.fmt is BagFormat.MCAP else StoragePlugin.SQLITE3
            self._writer = Writer2(inner, version=Writer2.VERSION_LATEST, storage_plugin=plugin)
            if self.compression:
                self._writer.set_compression(CompressionMode[self.compression.upper()],
                                             CompressionFormat.ZSTD)
            self._writer.open()
        self._inner = inner
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        assert self._tmpdir is not None
        try:
            if exc_type is None:
                self._close_writer()
                self._publish()
            else:
                with contextlib.suppress(Exception):  # the original error is the one to report
                    self._close_writer()
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)

    def _close_writer(self) -> None:
        if self._mcap_file is not None:
            self._writer.finish()
            self._mcap_file.close()
        else:
            self._writer.close()

    def _publish(self) -> None:
        src = self._inner
        if self.bare:
            ext = ".mcap" if self.fmt is BagFormat.MCAP else ".db3"
            files = sorted(src.glob(f"*{ext}"))
            if len(files) != 1:
                raise OutputError(f"expected one {ext} file in the written bag", path=self.path)
            src = files[0]
        os.replace(src, self.path)

    # ------------------------------------------------------------------ writing
    def set_metadata(self, key: str, value: str) -> bool:
        """Keep ``key: value`` where the format has a place for it: a ROS 2 bag's
        ``custom_data`` (metadata.yaml). Returns whether it was kept."""
        if isinstance(self._writer, Writer2):
            self._writer.set_custom_data(key, value)
            return True
        return False

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare ``topic`` with a message type such as ``sensor_msgs/msg/LaserScan``."""
        if topic in self._conns:
            raise OutputError(f"topic {topic} added twice", path=self.path)
        if msgtype not in self.store.types:
            raise OutputError(f"unknown message type {msgtype}", path=self.path)
        if self.ros1_mcap:
            self._ros1_defs[msgtype] = self.store.generate_msgdef(msgtype)[0]
            self._conns[topic] = (msgtype, None)
            return
        conn = self._writer.add_connection(topic, msgtype, typestore=self.store)
        self._conns[topic] = (msgtype, conn)

    def write(self, topic: str, timestamp_ns: int, msg: object) -> None:
        """Serialise ``msg`` with this format's typestore; ``timestamp_ns`` is the log time."""
        try:
            msgtype, conn = self._conns[topic]
        except KeyError:
            raise OutputError(f"topic {topic} was not added", path=self.path) from None
        if self.fmt is BagFormat.ROS1:
            data = self.store.serialize_ros1(msg, msgtype)
        else:
            data = self.store.serialize_cdr(msg, msgtype)
        if conn is None:
            self._writer.write_message(
                topic, _ros1_mcap_message(msgtype, self._ros1_defs[msgtype], bytes(data)),
                log_time=int(timestamp_ns), publish_time=int(timestamp_ns))
        else:
            self._writer.write(conn, int(timestamp_ns), data)


__all__ = ["BagFormat", "MessageFactory", "RecordingWriter", "typestore_for"]
