"""robots.ros2.tf: static chains, map -> odom, quaternions, and the camera mount read back from a
transform (pure: no DDS, no tf2_msgs needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.port import Pose2D
from robots.ros2.convert import quat_to_yaw, s_to_stamp
from robots.ros2.tf import (
    StaticTree,
    map_to_odom,
    matrix_to_quat,
    matrix_to_transform,
    quat_to_matrix,
    transform_matrix,
)
from robots.spec import CameraMount


def test_static_chain_composes_parent_to_child() -> None:
    # base_footprint -> base_link 1 cm up; base_link -> camera_link 0.1 m ahead, 0.2 m up,
    # turned 90 deg left; camera_link -> optical frame rotated as REP 103 optical axes
    tree = StaticTree()
    tree.add("base_footprint", "base_link", transform_matrix((0, 0, 0.01), (0, 0, 0, 1)))
    s = math.sqrt(0.5)
    tree.add("base_link", "camera_link", transform_matrix((0.1, 0, 0.2), (0, 0, s, s)))
    tree.add("camera_link", "camera_optical", transform_matrix((0, 0, 0), (-0.5, 0.5, -0.5, 0.5)))
    T = tree.lookup("/base_footprint", "camera_optical")
    assert T is not None
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.0, 0.21], atol=1e-12)
    # the optical z axis (forward) points along camera_link's x, i.e. base +y after the turn
    np.testing.assert_allclose(T[:3, 2], [0.0, 1.0, 0.0], atol=1e-12)
    assert tree.lookup("camera_link", "base_link") is None, "a child is not a parent's ancestor"
    assert tree.lookup("odom", "camera_optical") is None
    tree.add("camera_optical", "base_footprint", np.eye(4))  # a loop is not a chain
    assert tree.lookup("map", "camera_optical") is None


def test_map_to_odom_places_the_odometry_on_the_map() -> None:
    # odometry: base at (1, 0) facing +y; SLAM map: base at (2, 3) facing +x
    T = map_to_odom(Pose2D(2.0, 3.0, 0.0), Pose2D(1.0, 0.0, math.pi / 2))
    assert (T.x, T.y, T.yaw) == pytest.approx((2.0, 4.0, -math.pi / 2))
    # map -> odom composed with odom -> base gives the map pose back
    back = T.T() @ Pose2D(1.0, 0.0, math.pi / 2).T()
    np.testing.assert_allclose(back[:2, 3], [2.0, 3.0], atol=1e-12)
    identity = map_to_odom(Pose2D(0.5, -0.2, 0.3), Pose2D(0.5, -0.2, 0.3))
    assert (identity.x, identity.y, identity.yaw) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_quaternions_round_trip() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q = q / np.linalg.norm(q) * np.sign(q[3])
        R = quat_to_matrix(*q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(matrix_to_quat(R), q, atol=1e-9)
    assert matrix_to_quat(np.diag([-1.0, -1.0, 1.0])) == pytest.approx((0, 0, 1, 0), abs=1e-12)
    with pytest.raises(ValueError, match="zero quaternion"):
        quat_to_matrix(0, 0, 0, 0)


def test_camera_mount_read_back_from_its_transform() -> None:
    mount = CameraMount(x_m=0.07, y_m=-0.02, z_m=0.31, pitch_rad=math.radians(-12.0))
    T = mount.T_base_cam()
    back = CameraMount.from_T_base_cam(T)
    assert (back.x_m, back.y_m, back.z_m) == pytest.approx((0.07, -0.02, 0.31))
    assert back.pitch_rad == pytest.approx(math.radians(-12.0))
    tf = matrix_to_transform("base_footprint", "camera_color_optical_frame", T, s_to_stamp(0.0))
    r, t = tf.transform.rotation, tf.transform.translation
    np.testing.assert_allclose(
        transform_matrix((t.x, t.y, t.z), (r.x, r.y, r.z, r.w)), T, atol=1e-9
    )
    assert tf.child_frame_id == "camera_color_optical_frame"
    # a planar transform's yaw survives the message
    flat = matrix_to_transform("map", "odom", Pose2D(1.0, 2.0, 0.7).T(), s_to_stamp(1.0))
    assert quat_to_yaw(flat.transform.rotation) == pytest.approx(0.7)
