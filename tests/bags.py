"""Synthesise recordings for the tests with replay.writers (rosbags' and mcap's writers).

``tiago_bag`` writes a TIAGo-like recording: scans of a person at a known spot, images,
camera_info, odometry, tf/tf_static and ground truth, in any format the writers support.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from replay.writers import BagFormat, RecordingWriter

NS = 1_000_000_000
T0_NS = 1_700_000_000 * NS
BEAMS = 683
ANGLE_MIN = -2.0944
ANGLE_INC = 2 * 2.0944 / (BEAMS - 1)
K = (525.0, 0.0, 320.0, 0.0, 525.0, 240.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class BagSpec:
    """What to put in a synthetic recording; every rate in Hz, durations in seconds."""

    duration_s: float = 1.0
    scan_hz: float = 10.0
    scan_topics: Sequence[str] = ("/scan_raw",)
    image: str | None = "jpeg"  # "jpeg", "png" or a raw encoding ("bgr8", "mono16", "yuyv", ...)
    image_format: str | None = None  # the CompressedImage format string (default: image)
    image_hz: float = 10.0
    image_size: tuple[int, int] = (64, 48)
    image_offset_ms: float = 10.0  # image stamp minus scan stamp
    camera_info: bool = True
    tf_static: bool = True
    odom: bool = True
    odom_hz: float = 50.0
    tf_odom: bool = False  # odom->base_footprint on /tf
    truth: bool = True
    others: int = 1
    special_ranges: bool = False  # NaN, inf and 0 returns in every scan
    nonmonotonic: bool = False  # swap the header stamps of scan pairs
    clock_offset_s: float = 0.0  # header stamps minus log times
    extra_topics: dict[str, str] = field(default_factory=dict)
    legacy_tf: bool = False
    broken_images: bool = False  # every other compressed image is empty or garbage
    noisy_images: bool = False  # incompressible pixels, so recordings span several chunks


def person_ranges(i: int) -> np.ndarray:
    """A wall at 4 m with a person (0.4 m wide) at 1.5 m straight ahead, drifting left."""
    angles = ANGLE_MIN + ANGLE_INC * np.arange(BEAMS)
    r = np.full(BEAMS, 4.0)
    centre = 0.01 * i
    r[np.abs(angles - centre) < 0.13] = 1.5
    return r


def image_array(i: int, size: tuple[int, int]) -> np.ndarray:
    w, h = size
    img = np.zeros((h, w, 3), np.uint8)
    img[:, :, 0] = (i * 7) % 255
    img[h // 4: 3 * h // 4, w // 3: 2 * w // 3] = (40, 200, 90)
    return img


def _raw_image(bgr: np.ndarray, encoding: str) -> np.ndarray:
    enc = encoding.lower()
    if enc == "rgb8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    if enc == "rgba8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA)
    if enc == "bgra8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA)
    if enc == "mono8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    if enc == "mono16":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.uint16) * 256
    if enc in {"yuyv", "yuv422_yuy2", "uyvy", "yuv422"}:
        yuv = cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV)
        y, u, v = yuv[:, :, 0], yuv[:, ::2, 1], yuv[:, ::2, 2]
        out = np.zeros((bgr.shape[0], bgr.shape[1] * 2), np.uint8)
        if enc in {"yuyv", "yuv422_yuy2"}:
            out[:, 0::2], out[:, 1::4], out[:, 3::4] = y, u, v
        else:
            out[:, 1::2], out[:, 0::4], out[:, 2::4] = y, u, v
        return out
    return bgr


def tiago_bag(path: Path, fmt: BagFormat = BagFormat.MCAP, spec: BagSpec | None = None, *,
              compression: str | None = None) -> Path:
    """Write a TIAGo-like recording to ``path``; returns ``path``."""
    s = spec or BagSpec()
    with RecordingWriter(path, fmt, compression=compression) as w:
        m = w.msgs
        for topic in s.scan_topics:
            w.add_topic(topic, "sensor_msgs/msg/LaserScan")
        compressed = s.image in {"jpeg", "png"}
        img_topic = "/usb_cam/image_raw/compressed" if compressed else "/usb_cam/image_raw"
        if s.image:
            w.add_topic(img_topic, "sensor_msgs/msg/CompressedImage" if compressed
                        else "sensor_msgs/msg/Image")
        if s.camera_info:
            w.add_topic("/usb_cam/camera_info", "sensor_msgs/msg/CameraInfo")
        tf_type = "tf/msg/tfMessage" if s.legacy_tf else "tf2_msgs/msg/TFMessage"
        if s.tf_static:
            w.add_topic("/tf_static", tf_type)
        if s.tf_odom:
            w.add_topic("/tf", tf_type)
        if s.odom:
            w.add_topic("/mobile_base_controller/odom", "nav_msgs/msg/Odometry")
        if s.truth:
            w.add_topic("/ground_truth/target", "geometry_msgs/msg/PoseStamped")
            w.add_topic("/ground_truth/others", "geometry_msgs/msg/PoseArray")
        for topic, msgtype in s.extra_topics.items():
            w.add_topic(topic, msgtype)
        off = int(s.clock_offset_s * NS)
        events: list[tuple[int, str, object]] = []
        if s.tf_static:
            events.append((T0_NS, "/tf_static", m.tf([
                (T0_NS + off, "base_footprint", "base_laser_link", (0.202, 0, 0.10), (0, 0, 0, 1)),
                (T0_NS + off, "base_footprint", "usb_cam_link", (0.20, 0, 0.40), (0, 0, 0, 1)),
                (T0_NS + off, "usb_cam_link", "usb_cam_optical_frame", (0, 0, 0),
                 (-0.5, 0.5, -0.5, 0.5)),
            ], msgtype=tf_type)))
        n_scans = round(s.duration_s * s.scan_hz)
        for i in range(n_scans):
            t = T0_NS + int(i * NS / s.scan_hz) + 1000
            stamp = t
            if s.nonmonotonic and i % 2 == 0 and i + 1 < n_scans:
                stamp = T0_NS + int((i + 1) * NS / s.scan_hz) + 1000  # swapped with the next
            elif s.nonmonotonic and i % 2 == 1:
                stamp = T0_NS + int((i - 1) * NS / s.scan_hz) + 1000
            r = person_ranges(i)
            if s.special_ranges:
                r[0], r[1], r[2], r[3], r[4] = np.nan, np.inf, 0.0, 0.01, 9.0
            for topic in s.scan_topics:
                events.append((t, topic, m.laser_scan(
                    stamp + off, "base_laser_link", angle_min=ANGLE_MIN, angle_increment=ANGLE_INC,
                    range_min=0.02, range_max=5.6, ranges=r)))
        if s.image:
            for i in range(round(s.duration_s * s.image_hz)):
                t = T0_NS + int(i * NS / s.image_hz) + int(s.image_offset_ms * 1e6) + 1000
                bgr = image_array(i, s.image_size)
                if s.noisy_images:
                    bgr = np.random.default_rng(i).integers(0, 255, bgr.shape, dtype=np.uint8)
                if compressed:
                    ok, buf = cv2.imencode(".jpg" if s.image == "jpeg" else ".png", bgr)
                    assert ok
                    payload = buf.tobytes()
                    if s.broken_images and i % 2:
                        payload = b"" if i % 4 == 1 else b"\xff\xd8 not really a jpeg"
                    msg = m.compressed_image(t + off, "usb_cam_optical_frame", payload,
                                             s.image_format or s.image)
                else:
                    msg = m.image(t + off, "usb_cam_optical_frame", _raw_image(bgr, s.image),
                                  s.image)
                events.append((t, img_topic, msg))
                if s.camera_info:
                    w_, h_ = s.image_size
                    events.append((t, "/usb_cam/camera_info", m.camera_info(
                        t + off, "usb_cam_optical_frame", width=w_, height=h_, K=K)))
        if s.odom or s.tf_odom:
            for i in range(round(s.duration_s * s.odom_hz)):
                t = T0_NS + int(i * NS / s.odom_hz)
                x, yaw = 0.5 * i / s.odom_hz, 0.1 * i / s.odom_hz
                if s.odom:
                    events.append((t, "/mobile_base_controller/odom", m.odometry(
                        t + off, "odom", "base_footprint", x=x, y=0.0, yaw=yaw, vx=0.5)))
                if s.tf_odom:
                    q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
                    events.append((t, "/tf", m.tf([(t + off, "odom", "base_footprint",
                                                    (x, 0.0, 0.0), q)], msgtype=tf_type)))
        if s.truth:
            for i in range(round(s.duration_s * 20)):
                t = T0_NS + int(i * NS / 20)
                events.append((t, "/ground_truth/target", m.pose_stamped(
                    t + off, "odom", x=2.0 + 0.5 * i / 20, y=0.0)))
                events.append((t, "/ground_truth/others", m.pose_array(
                    t + off, "odom", [(5.0 + k, 1.0 * i / 20, 0.0, 0.0) for k in range(s.others)])))
        events.sort(key=lambda e: e[0])
        for t, topic, msg in events:
            w.write(topic, t, msg)
    return path


def truncated_copy(whole: Path, dest: Path, keep: float) -> Path:
    """Copy a recording (file or bag folder) to ``dest`` with its data file cut to ``keep``."""
    import shutil

    if whole.is_dir():
        shutil.copytree(whole, dest)
        inner = next(dest.glob("*.mcap"))
    else:
        inner = dest
        shutil.copy(whole, dest)
    data = inner.read_bytes()
    inner.write_bytes(data[: int(len(data) * keep)])
    return dest
