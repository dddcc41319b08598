"""/inspection/* messages: markers, path, tree-on-change, captures with their image, map -> odom
(builders + one DDS trip)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import cv2
import numpy as np
import pytest
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Path
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from robots.port import Odometry, Pose2D
from robots.ros2.convert import image_to_rgb, quat_to_yaw, s_to_stamp, stamp_to_s
from robots.ros2.inspection import (
    CAPTURE_IMAGE_TOPIC,
    CAPTURES_TOPIC,
    MAP_TO_ODOM_TOPIC,
    MAP_TOPIC,
    PATH_TOPIC,
    TREE_TOPIC,
    InspectionPublisher,
    build_map_markers,
    build_path,
)
from robots.ros2.testing import TopicProbe, wait_until
from robots.ros2.tf import tf2_available


@dataclass(frozen=True)
class _Box:
    center_xy: np.ndarray
    size: np.ndarray
    yaw_rad: float
    z_min: float
    z_max: float


@dataclass(frozen=True)
class _Column:
    id: int
    box: _Box


@dataclass(frozen=True)
class _Goal:
    column_id: int
    face: int
    x: float
    y: float
    yaw: float
    valid: bool


LATCHED_SUB = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
COLUMNS = [_Column(3, _Box(np.array([2.0, -1.0]), np.array([1.0, 0.6]), math.pi / 2, 0.0, 4.0))]
GOALS = [_Goal(3, 0, 2.0, 0.0, -math.pi / 2, True), _Goal(3, 1, 1.0, -1.0, 0.0, False)]


def test_map_markers_are_boxes_labels_and_goal_arrows() -> None:
    arr = build_map_markers(COLUMNS, GOALS, s_to_stamp(1.0), "map")
    kinds = [(m.ns, m.type, m.action) for m in arr.markers]
    assert kinds[0][2] == Marker.DELETEALL
    assert kinds[1:] == [
        ("columns", Marker.CUBE, Marker.ADD),
        ("column_ids", Marker.TEXT_VIEW_FACING, Marker.ADD),
        ("face_goals", Marker.ARROW, Marker.ADD),
        ("face_goals", Marker.ARROW, Marker.ADD),
    ]
    cube = arr.markers[1]
    assert (cube.id, cube.header.frame_id) == (3, "map")
    p = cube.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((2.0, -1.0, 2.0))  # centre at half height
    assert (cube.scale.x, cube.scale.y, cube.scale.z) == pytest.approx((1.0, 0.6, 4.0))
    assert quat_to_yaw(cube.pose.orientation) == pytest.approx(math.pi / 2)
    assert arr.markers[2].text == "C03"
    ok, bad = arr.markers[3], arr.markers[4]
    assert quat_to_yaw(ok.pose.orientation) == pytest.approx(-math.pi / 2)
    assert ok.color.g > ok.color.r and bad.color.r > bad.color.g  # invalid goals are red


def test_path_poses_face_the_next_waypoint() -> None:
    msg = build_path(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), s_to_stamp(0.0))
    yaws = [quat_to_yaw(p.pose.orientation) for p in msg.poses]
    assert yaws == pytest.approx([0.0, math.pi / 2, math.pi / 2])
    assert [p.pose.position.y for p in msg.poses] == [0.0, 0.0, 1.0]
    assert build_path(None, s_to_stamp(0.0)).poses == []


@pytest.mark.ros
def test_publisher_over_dds_sends_tree_only_on_change(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sender, probe = TopicProbe(domain_id=65, name="sender"), TopicProbe(domain_id=65)
    # the odometry the mission's pose came from: base at (1, 0) facing +y in the odom frame
    odom = Odometry(12.5, Pose2D(1.0, 0.0, math.pi / 2), 0.0, 0.0)
    try:
        pub = InspectionPublisher(sender.node, camera_frame="cam_optical", odometry=lambda: odom)
        probe.listen(String, TREE_TOPIC, LATCHED_SUB)
        probe.listen(MarkerArray, MAP_TOPIC, LATCHED_SUB)
        probe.listen(Path, PATH_TOPIC, LATCHED_SUB)
        probe.listen(String, CAPTURES_TOPIC)
        probe.listen(Image, CAPTURE_IMAGE_TOPIC)
        probe.listen(CompressedImage, CAPTURE_IMAGE_TOPIC + "/compressed")
        probe.listen(TransformStamped, MAP_TO_ODOM_TOPIC, LATCHED_SUB)
        pubs = (pub._tree, pub._map, pub._path, pub._captures, pub._image, pub._png)
        assert wait_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), 5.0)
        assert pub.publish_tree('{"a": 1}') and not pub.publish_tree('{"a": 1}')
        pub.log_tree(2.0, "root [o]", {"root": "RUNNING"})
        pub.log_map(2.0, None, None, COLUMNS, GOALS)
        pub.log_nav(2.0, np.array([[0.0, 0.0], [0.5, 0.5]]), 0.1, 0.0)
        rgb = np.zeros((4, 6, 3), np.uint8)
        rgb[1, 2] = (200, 100, 50)
        pub.log_capture(2.0, rgb, {"column": 3, "face": 1, "pose": (1, 2)})
        # the map has the base at (2, 3) facing +x, the odometry at (1, 0) facing +y
        pub.log_pose(2.0, Pose2D(2.0, 3.0, 0.0))
        rx = probe.received
        ok = wait_until(
            lambda: (
                len(rx[CAPTURES_TOPIC]) == 1
                and len(rx[TREE_TOPIC]) == 2
                and len(rx[CAPTURE_IMAGE_TOPIC + "/compressed"]) == 1
                and len(rx[MAP_TO_ODOM_TOPIC]) == 1
            ),
            5.0,
        )
        assert ok, {k: len(v) for k, v in rx.items()}
        assert wait_until(lambda: rx[MAP_TOPIC] and rx[PATH_TOPIC], 5.0)
        assert [json.loads(m.data).get("statuses") for m in rx[TREE_TOPIC]] == [
            None,
            {"root": "RUNNING"},
        ]
        record = json.loads(rx[CAPTURES_TOPIC][0].data)
        image = rx[CAPTURE_IMAGE_TOPIC][0]
        stamp = [image.header.stamp.sec, image.header.stamp.nanosec]
        assert record == {
            "column": 3,
            "face": 1,
            "pose": [1, 2],
            "image_stamp": stamp,
            "image_topic": CAPTURE_IMAGE_TOPIC,
        }
        assert (image.encoding, image.header.frame_id) == ("rgb8", "cam_optical")
        assert np.array_equal(image_to_rgb(image), rgb)
        png = rx[CAPTURE_IMAGE_TOPIC + "/compressed"][0]
        assert png.header.stamp == image.header.stamp and "png" in png.format
        decoded = cv2.imdecode(np.frombuffer(bytes(png.data), np.uint8), cv2.IMREAD_COLOR)
        assert np.array_equal(decoded[:, :, ::-1], rgb), "lossless"
        # T_map_odom = T_map_base T_odom_base^-1: the odom origin at (2, 3) + R(-90 deg)(-1, 0)
        # = (2, 4) in the map, its axes turned by -90 deg
        tf = rx[MAP_TO_ODOM_TOPIC][0]
        assert (tf.header.frame_id, tf.child_frame_id) == ("map", "odom")
        assert stamp_to_s(tf.header.stamp) == pytest.approx(12.5)
        t = tf.transform.translation
        assert (t.x, t.y, t.z) == pytest.approx((2.0, 4.0, 0.0))
        assert quat_to_yaw(tf.transform.rotation) == pytest.approx(-math.pi / 2)
        assert len(rx[MAP_TOPIC][0].markers) == 5 and len(rx[PATH_TOPIC][0].poses) == 2
        assert pub.published == {
            "tree": 2, "map": 1, "path": 1, "captures": 1, "images": 1, "tf": int(tf2_available()),
        }  # fmt: skip
    finally:
        probe.close()
        sender.close()
