"""Ingest benchmark (DESIGN 13): frame assembly vs a bare rosbags AnyReader loop, and memory.

Writes a synthetic TIAGo-like recording (683-beam scans at 10 Hz, 640x480 JPEG images at 10 Hz,
odometry at 50 Hz, tf at 50 Hz, truth at 20 Hz), then measures in one run:

- time: ``open_frames`` over it (images not decoded: lazy) vs an AnyReader loop that
  deserialises the same topics' messages; target ratio <= 1.5;
- memory: peak RSS and tracemalloc peak of a frame pass over 1x and 10x the length, each in a
  fresh subprocess; target ratio <= 1.2.

Usage: python benchmarks/ingest.py [--seconds 30] [--format mcap|sqlite3|ros1]
"""

from __future__ import annotations

import argparse
import math
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import cv2
import numpy as np

from replay.config import FramesConfig
from replay.frames import open_frames
from replay.writers import BagFormat, RecordingWriter

NS = 1_000_000_000
T0 = 1_700_000_000 * NS
BEAMS = 683


def _scene(k: int) -> np.ndarray:
    """A webcam-like 640x480 frame (gradients, shapes, sensor noise): JPEGs of ~40-60 kB."""
    rng = np.random.default_rng(k)
    yy, xx = np.mgrid[0:480, 0:640]
    img = np.stack([(xx // 3 + k * 20) % 256, (yy // 2) % 256, (xx + yy) // 5 % 256], axis=2)
    img = img.astype(np.uint8)
    cv2.rectangle(img, (250 + 10 * k, 120), (390 + 10 * k, 470), (40, 60, 160), -1)
    cv2.circle(img, (320 + 10 * k, 90), 45, (120, 150, 200), -1)
    noise = rng.normal(0, 2, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def write_recording(path: Path, seconds: float, fmt: BagFormat) -> Path:
    """A TIAGo-like recording of ``seconds`` length; JPEGs are encoded once and reused."""
    frames = [cv2.imencode(".jpg", _scene(k))[1].tobytes() for k in range(4)]
    angles = -2.0944 + np.arange(BEAMS) * (2 * 2.0944 / (BEAMS - 1))
    with RecordingWriter(path, fmt) as w:
        m = w.msgs
        topics = {"/scan_raw": "sensor_msgs/msg/LaserScan",
                  "/usb_cam/image_raw/compressed": "sensor_msgs/msg/CompressedImage",
                  "/usb_cam/camera_info": "sensor_msgs/msg/CameraInfo",
                  "/mobile_base_controller/odom": "nav_msgs/msg/Odometry",
                  "/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage",
                  "/ground_truth/target": "geometry_msgs/msg/PoseStamped",
                  "/ground_truth/others": "geometry_msgs/msg/PoseArray"}
        for topic, msgtype in topics.items():
            w.add_topic(topic, msgtype)
        w.write("/tf_static", T0, m.tf([(T0, "base_footprint", "base_laser_link",
                                         (0.202, 0, 0.1), (0, 0, 0, 1))]))
        K = (525.0, 0, 320.0, 0, 525.0, 240.0, 0, 0, 1)
        for i in range(int(seconds * 50)):  # 50 Hz base clock: odom + tf every tick
            t = T0 + i * NS // 50
            x, yaw = 0.3 * i / 50, 0.05 * i / 50
            w.write("/mobile_base_controller/odom", t, m.odometry(t, "odom", "base_footprint",
                                                                 x=x, y=0.0, yaw=yaw))
            q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
            w.write("/tf", t, m.tf([(t, "odom", "base_footprint", (x, 0, 0), q)]))
            if i % 5 == 0:
                r = 4.0 + 0.01 * np.sin(angles * 7 + i)
                w.write("/scan_raw", t + 1000, m.laser_scan(
                    t + 1000, "base_laser_link", angle_min=angles[0],
                    angle_increment=angles[1] - angles[0], range_min=0.02, range_max=5.6,
                    ranges=r))
                ti = t + 8_000_000
                w.write("/usb_cam/image_raw/compressed", ti, m.compressed_image(
                    ti, "usb_cam_optical_frame", frames[(i // 5) % 4], "jpeg"))
                w.write("/usb_cam/camera_info", ti, m.camera_info(
                    ti, "usb_cam_optical_frame", width=640, height=480, K=K))
            if i % 5 == 2 or i % 5 == 4:  # ~20 Hz truth
                w.write("/ground_truth/target", t, m.pose_stamped(t, "odom", x=x + 1.5, y=0.0))
                w.write("/ground_truth/others", t, m.pose_array(t, "odom", [(x + 3, 1, 0, 0)]))
    return path


def frame_pass(path: Path) -> int:
    with open_frames(path, FramesConfig()) as stream:
        return sum(1 for _ in stream)


def bare_pass(path: Path) -> int:
    """What the frames read, through rosbags' AnyReader with deserialisation and nothing else."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    wanted = {"/scan_raw", "/usb_cam/image_raw/compressed", "/mobile_base_controller/odom",
              "/ground_truth/target", "/ground_truth/others"}
    n = 0
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _, raw in reader.messages(connections=conns):
            reader.deserialize(raw, conn.msgtype)
            n += 1
    return n


def _memory_child(path: str, mode: str) -> None:
    if mode == "tracemalloc":
        tracemalloc.start()
        frame_pass(Path(path))
        print(tracemalloc.get_traced_memory()[1])
    else:
        frame_pass(Path(path))
        print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)


def _measure(path: Path, mode: str) -> int:
    out = subprocess.run([sys.executable, __file__, "--child", str(path), mode],
                         check=True, capture_output=True, text=True)
    return int(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--format", default="mcap", choices=[f.value for f in BagFormat])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--child", nargs=2)
    args = ap.parse_args()
    if args.child:
        _memory_child(*args.child)
        return
    fmt = BagFormat(args.format)
    suffix = ".bag" if fmt is BagFormat.ROS1 else ""
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        short = write_recording(Path(tmp) / f"short{suffix}", args.seconds, fmt)
        long = write_recording(Path(tmp) / f"long{suffix}", 10 * args.seconds, fmt)
        print(f"wrote {args.seconds:g} s and {10 * args.seconds:g} s {fmt.value} recordings "
              f"in {time.perf_counter() - t:.1f} s")
        frame_pass(short)  # warm caches (typestore code generation, page cache)
        bare_pass(short)
        # interleaved repeats, best of each: the machine may be shared; CPU time is less noisy
        cpu: dict[str, list[float]] = {"frames": [], "bare": []}
        wall: dict[str, list[float]] = {"frames": [], "bare": []}
        for _ in range(args.repeats):
            for name, fn in (("frames", frame_pass), ("bare", bare_pass)):
                c, w = time.process_time(), time.perf_counter()
                fn(long)
                cpu[name].append(time.process_time() - c)
                wall[name].append(time.perf_counter() - w)
        n = frame_pass(long)
        for label, data in (("cpu", cpu), ("wall", wall)):
            tf, tb = min(data["frames"]), min(data["bare"])
            print(f"{label} time: frame assembly {tf:.3f} s for {n} frames ({n / tf:.0f} frames/s);"
                  f" bare AnyReader loop {tb:.3f} s; ratio {tf / tb:.2f} (target <= 1.5)")
        for mode in ("rss", "tracemalloc"):
            a, b = _measure(short, mode), _measure(long, mode)
            print(f"peak memory ({mode}): 1x {a / 2**20:.1f} MiB, 10x {b / 2**20:.1f} MiB; "
                  f"ratio {b / a:.2f} (target <= 1.2)")


if __name__ == "__main__":
    main()
