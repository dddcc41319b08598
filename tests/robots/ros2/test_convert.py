"""Message ↔ array conversions of the ROS 2 adapters (no DDS needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_msgs.msg import Image

from core.camera import CameraIntrinsics
from robots.port import Odometry, Pose2D
from robots.ros2.convert import (
    ImageEncodingError,
    camera_info_to_intrinsics,
    depth_to_image,
    image_to_depth_m,
    image_to_rgb,
    intrinsics_to_camera_info,
    odometry_from_msg,
    odometry_to_msg,
    quat_to_yaw,
    rgb_to_image,
    s_to_stamp,
    stamp_to_s,
    yaw_to_quat,
)


def test_stamp_round_trip_to_the_nanosecond() -> None:
    st = s_to_stamp(12.345678901)
    assert (st.sec, st.nanosec) == (12, 345678901)
    assert stamp_to_s(st) == pytest.approx(12.345678901, abs=1e-9)
    assert (s_to_stamp(-1.0).sec, s_to_stamp(-1.0).nanosec) == (0, 0)


def test_yaw_quaternion_round_trip() -> None:
    q = yaw_to_quat(math.pi / 2)
    assert (q.z, q.w) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    for yaw in (-3.0, -0.5, 0.0, 1.0, 3.1):
        assert quat_to_yaw(yaw_to_quat(yaw)) == pytest.approx(yaw)


def test_rgb8_and_bgr8_give_the_same_rgb() -> None:
    rgb = np.zeros((2, 3, 3), np.uint8)
    rgb[0, 0] = (255, 10, 0)  # red-ish pixel
    rgb[1, 2] = (1, 2, 3)
    for enc in ("rgb8", "bgr8"):
        msg = rgb_to_image(rgb, s_to_stamp(1.0), "cam", enc)
        assert msg.encoding == enc and msg.step == 9
        np.testing.assert_array_equal(image_to_rgb(msg), rgb)
    assert bytes(rgb_to_image(rgb, s_to_stamp(0), "c", "bgr8").data)[:3] == bytes([0, 10, 255])


def test_row_padding_is_skipped() -> None:
    msg = Image(height=2, width=2, encoding="rgb8", step=8)  # 6 bytes of pixels + 2 of padding
    msg.data = bytes([1, 2, 3, 4, 5, 6, 99, 99, 7, 8, 9, 10, 11, 12, 99, 99])
    np.testing.assert_array_equal(
        image_to_rgb(msg), [[[1, 2, 3], [4, 5, 6]], [[7, 8, 9], [10, 11, 12]]]
    )


def test_depth_16uc1_is_millimetres() -> None:
    depth = np.array([[0.0, 1.5], [0.0004, 70.0]], np.float32)  # 0.4 mm rounds to 0; 70 m clips
    msg = depth_to_image(depth, s_to_stamp(0.0), "cam")
    assert msg.encoding == "16UC1" and msg.step == 4
    assert np.frombuffer(bytes(msg.data), "<u2").tolist() == [0, 1500, 0, 65535]
    np.testing.assert_allclose(image_to_depth_m(msg), [[0.0, 1.5], [0.0, 65.535]], atol=1e-6)


def test_depth_big_endian_and_32fc1() -> None:
    be = Image(height=1, width=2, encoding="16UC1", is_bigendian=1, step=4)
    be.data = np.array([1000, 250], ">u2").tobytes()
    np.testing.assert_allclose(image_to_depth_m(be), [[1.0, 0.25]])
    f = Image(height=1, width=3, encoding="32FC1", step=12)
    f.data = np.array([2.0, np.nan, np.inf], "<f4").tobytes()
    np.testing.assert_array_equal(image_to_depth_m(f), [[2.0, 0.0, 0.0]])


def test_bad_images_name_the_problem() -> None:
    with pytest.raises(ImageEncodingError, match="mono8"):
        image_to_rgb(Image(height=1, width=1, encoding="mono8", step=1, data=b"\x00"))
    with pytest.raises(ImageEncodingError, match="expected 12"):
        image_to_rgb(Image(height=2, width=2, encoding="rgb8", step=6, data=b"\x00" * 6))


def test_camera_info_round_trip() -> None:
    K = CameraIntrinsics(554.25, 554.25, 319.5, 239.5, 640, 480)
    info = intrinsics_to_camera_info(K, s_to_stamp(3.0), "camera_color_optical_frame")
    assert list(info.k) == [554.25, 0.0, 319.5, 0.0, 554.25, 239.5, 0.0, 0.0, 1.0]
    assert info.distortion_model == "plumb_bob" and info.header.frame_id.endswith("optical_frame")
    assert camera_info_to_intrinsics(info) == K
    info.k = [0.0] * 9
    with pytest.raises(ImageEncodingError, match="without calibration"):
        camera_info_to_intrinsics(info)


def test_odometry_round_trip_with_turtlebot3_frames() -> None:
    odom = Odometry(4.5, Pose2D(1.0, -2.0, 0.75), 0.2, -0.3)
    msg = odometry_to_msg(odom, s_to_stamp(odom.t))
    assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_footprint")
    back = odometry_from_msg(msg)
    assert back.t == pytest.approx(4.5)
    assert back.pose.as_list() == pytest.approx([1.0, -2.0, 0.75])
    assert (back.v_mps, back.w_radps) == pytest.approx((0.2, -0.3))
