"""Decoders: invalid ranges as NaN, every image encoding to BGR, camera_info, odom, tf, truth."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from bags import _raw_image, image_array

from replay import decode
from replay.errors import DecodeError
from replay.writers import BagFormat, MessageFactory, typestore_for

ROS2 = MessageFactory(typestore_for(BagFormat.MCAP), ros1=False)
ROS1 = MessageFactory(typestore_for(BagFormat.ROS1), ros1=True)
BGR = image_array(3, (16, 8))


def test_invalid_ranges_become_nan_never_clamped() -> None:
    ranges = [np.nan, np.inf, -np.inf, 0.0, 0.01, 1.0, 5.6, 5.7]
    msg = ROS2.laser_scan(123, "/base_laser_link", angle_min=-1.0, angle_increment=0.25,
                          range_min=0.02, range_max=5.6, ranges=ranges)
    scan = decode.laser_scan(msg)
    assert scan.stamp_ns == 123
    assert scan.frame_id == "base_laser_link"
    assert np.isnan(scan.ranges_m[:5]).all()
    assert scan.ranges_m[5] == 1.0
    assert scan.ranges_m[6] == pytest.approx(5.6)
    assert np.isnan(scan.ranges_m[7])
    assert scan.angles[4] == pytest.approx(-1.0 + 4 * 0.25)


@pytest.mark.parametrize("factory", [ROS1, ROS2], ids=["ros1", "ros2"])
@pytest.mark.parametrize("encoding", ["bgr8", "rgb8", "rgba8", "bgra8"])
def test_colour_encodings_decode_exactly(factory: MessageFactory, encoding: str) -> None:
    msg = factory.image(5, "cam", _raw_image(BGR, encoding), encoding)
    img = decode.image(msg, "sensor_msgs/msg/Image")
    assert img.encoding == encoding
    np.testing.assert_array_equal(img.bgr, BGR)


@pytest.mark.parametrize("encoding", ["mono8", "mono16"])
def test_mono_encodings_decode_to_grey_bgr(encoding: str) -> None:
    msg = ROS2.image(5, "cam", _raw_image(BGR, encoding), encoding)
    out = decode.image(msg, "sensor_msgs/msg/Image").bgr
    grey = cv2.cvtColor(BGR, cv2.COLOR_BGR2GRAY)
    assert out.shape == (*BGR.shape[:2], 3)
    np.testing.assert_array_equal(out[:, :, 0], grey)


@pytest.mark.parametrize("encoding", ["yuyv", "yuv422_yuy2", "uyvy", "yuv422"])
def test_yuv422_decodes_close_to_the_original(encoding: str) -> None:
    msg = ROS2.image(5, "cam", _raw_image(BGR, encoding), encoding)
    out = decode.image(msg, "sensor_msgs/msg/Image").bgr
    assert out.shape == BGR.shape
    assert np.abs(out.astype(int) - BGR.astype(int)).mean() < 12  # chroma is subsampled


@pytest.mark.parametrize("fmt", ["jpeg", "bgr8; jpeg compressed bgr8", "rgb8; compressed png",
                                 "png", ""])
def test_compressed_formats(fmt: str) -> None:
    ext = ".png" if "png" in fmt else ".jpg"
    ok, buf = cv2.imencode(ext, BGR)
    assert ok
    img = decode.image(ROS2.compressed_image(7, "cam", buf.tobytes(), fmt),
                       "sensor_msgs/msg/CompressedImage")
    out = img.bgr
    assert out.shape == BGR.shape
    if ext == ".png":
        np.testing.assert_array_equal(out, BGR)
    assert img.data == buf.tobytes()


def test_images_decode_lazily_and_bad_ones_raise_decode_error() -> None:
    img = decode.image(ROS2.compressed_image(7, "cam", b"\xff\xd8 cut short", "jpeg"),
                       "sensor_msgs/msg/CompressedImage")
    with pytest.raises(DecodeError, match="undecodable"):
        _ = img.bgr
    with pytest.raises(DecodeError, match="neither JPEG nor PNG"):
        decode.image(ROS2.compressed_image(7, "cam", b"plain text", "jpeg"),
                     "sensor_msgs/msg/CompressedImage")
    with pytest.raises(DecodeError, match="empty"):
        decode.image(ROS2.compressed_image(7, "cam", b"", "jpeg"),
                     "sensor_msgs/msg/CompressedImage")
    short = ROS2.image(5, "cam", BGR, "bgr8")
    short.data = short.data[:10]
    with pytest.raises(DecodeError, match="short"):
        decode.image(short, "sensor_msgs/msg/Image")
    with pytest.raises(DecodeError, match="not supported"):
        decode.image(ROS2.image(5, "cam", BGR, "bayer_rggb8"), "sensor_msgs/msg/Image")
    with pytest.raises(DecodeError, match="neither jpeg nor png"):
        decode.compressed_kind("tiff")


@pytest.mark.parametrize("factory", [ROS1, ROS2], ids=["ros1", "ros2"])
def test_camera_info_to_camera_model(factory: MessageFactory) -> None:
    K = (500.0, 0.0, 320.0, 0.0, 510.0, 240.0, 0.0, 0.0, 1.0)
    model = decode.camera_info(factory.camera_info(1, "cam", width=640, height=480, K=K,
                                                   D=(0.1, 0, 0, 0, 0)))
    assert (model.width, model.height) == (640, 480)
    assert model.K[1, 1] == 510.0
    assert model.D[0] == pytest.approx(0.1)
    with pytest.raises(DecodeError, match="no calibration"):
        decode.camera_info(factory.camera_info(1, "cam", width=640, height=480, K=[0.0] * 9))


def test_odometry_tf_and_truth() -> None:
    stamp, pose = decode.odometry(ROS2.odometry(2_500_000_000, "odom", "base_footprint",
                                                x=1.0, y=-2.0, yaw=0.75))
    assert stamp == 2_500_000_000
    assert (pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((1.0, -2.0, 0.75))
    q = (0.0, 0.0, math.sin(0.25), math.cos(0.25))
    for msgtype in ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"):
        edges = decode.tf_message(ROS1.tf([(9, "/odom", "base_footprint", (1, 2, 3), q)],
                                          msgtype=msgtype))
        (t, parent, child, tf), = edges
        assert (t, parent, child) == (9, "odom", "base_footprint")
        assert tf.yaw_rad == pytest.approx(0.5)
        np.testing.assert_allclose(tf.translation, (1, 2, 3))
    assert decode.pose_stamped(ROS2.pose_stamped(3, "odom", x=1.5, y=0.5)) == (3, (1.5, 0.5))
    t, xy = decode.pose_array(ROS2.pose_array(4, "odom", [(1, 2, 0, 0), (3, 4, 0, 0)]))
    np.testing.assert_array_equal(xy, [[1, 2], [3, 4]])
    t, xy = decode.pose_array(ROS2.pose_array(4, "odom", []))
    assert xy.shape == (0, 2)


def test_a_camera_info_missing_its_fields_is_a_decode_error() -> None:
    # a damaged or foreign message (found by the reader fuzz test): no height, then no K
    class NoHeight:
        k = (500.0, 0, 320, 0, 500.0, 240, 0, 0, 1)
        d = ()
        width = 640

    with pytest.raises(DecodeError, match="image size"):
        decode.camera_info(NoHeight())
    with pytest.raises(DecodeError, match="no field 'k'"):
        decode.camera_info(object())
