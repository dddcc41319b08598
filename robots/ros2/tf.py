"""Transforms for ``/tf`` and ``/tf_static``: the map -> odom correction and the camera mount.

The pip wheels of Jazzy carry no ``tf2_msgs``; with a full ROS install (``source
/opt/ros/jazzy/setup.bash``) it imports and the driver publishes map -> odom on ``/tf`` and reads
the camera mount from ``/tf_static``. The geometry here is pure numpy (``StaticTree``,
``map_to_odom``) so it is tested without either; ``TfStaticListener`` is the thin DDS part.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

from robots.port import Pose2D

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"


def tf2_available() -> bool:
    """Whether ``tf2_msgs`` imports (a sourced ROS install; not among the pip wheels)."""
    try:
        import tf2_msgs.msg  # noqa: F401
    except ImportError:
        return False
    return True


def quat_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """3x3 rotation of a quaternion (normalised here; a zero one is a ``ValueError``)."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0:
        raise ValueError("zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """``x, y, z, w`` (w >= 0) of a 3x3 rotation: the eigenvector of the largest eigenvalue of
    the symmetric 4x4 matrix whose quadratic form is the trace of ``R_q^T R`` (Bar-Itzhack)."""
    R = np.asarray(R, dtype=float)
    (a, b, c), (d, e, f), (g, h, i) = R
    K = (
        np.array(
            [
                [a - e - i, d + b, g + c, h - f],
                [d + b, e - a - i, h + f, c - g],
                [g + c, h + f, i - a - e, d - b],
                [h - f, c - g, d - b, a + e + i],
            ]
        )
        / 3.0
    )
    q = np.linalg.eigh(K)[1][:, -1]
    if q[3] < 0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def transform_matrix(translation_m: Any, quat_xyzw: Any) -> np.ndarray:
    """4x4 pose from a translation (m) and an ``x, y, z, w`` quaternion."""
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(*[float(v) for v in quat_xyzw])
    T[:3, 3] = [float(v) for v in translation_m]
    return T


def rotation_angle_rad(R: np.ndarray) -> float:
    """Angle of a 3x3 rotation (0..pi)."""
    return math.acos(max(-1.0, min(1.0, (float(np.trace(R)) - 1.0) / 2.0)))


class StaticTree:
    """Static transforms by child frame (each frame has one parent, as tf2 requires)."""

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, np.ndarray]] = {}

    def add(self, parent: str, child: str, T_parent_child: np.ndarray) -> None:
        self._parent[child.lstrip("/")] = (parent.lstrip("/"), np.asarray(T_parent_child, float))

    def __len__(self) -> int:
        return len(self._parent)

    def lookup(self, parent: str, child: str) -> np.ndarray | None:
        """``T_parent_child`` composed along the chain child -> ... -> parent; None if ``parent``
        is not an ancestor of ``child``."""
        parent, frame = parent.lstrip("/"), child.lstrip("/")
        T = np.eye(4)
        seen = set()
        while frame != parent:
            if frame in seen or frame not in self._parent:
                return None
            seen.add(frame)
            up, T_up_frame = self._parent[frame]
            T = T_up_frame @ T
            frame = up
        return T


def map_to_odom(pose_map: Pose2D, pose_odom: Pose2D) -> Pose2D:
    """The map -> odom transform that places the odometry's base pose on the map's: the
    correction SLAM makes to the wheel odometry (``T_map_odom = T_map_base @ T_odom_base^-1``)."""
    T = pose_map.T() @ np.linalg.inv(pose_odom.T())
    return Pose2D(float(T[0, 3]), float(T[1, 3]), math.atan2(float(T[1, 0]), float(T[0, 0])))


def transform_stamped(parent: str, child: str, pose: Pose2D, stamp: Any) -> Any:
    """A planar pose as ``geometry_msgs/TransformStamped`` of ``child`` in ``parent``."""
    from geometry_msgs.msg import TransformStamped

    from robots.ros2.convert import yaw_to_quat

    tf = TransformStamped()
    tf.header.stamp, tf.header.frame_id = stamp, parent
    tf.child_frame_id = child
    tf.transform.translation.x = float(pose.x)
    tf.transform.translation.y = float(pose.y)
    tf.transform.rotation = yaw_to_quat(float(pose.yaw))
    return tf


def matrix_to_transform(parent: str, child: str, T: np.ndarray, stamp: Any) -> Any:
    """A 4x4 pose as ``geometry_msgs/TransformStamped`` (for ``/tf_static``)."""
    from geometry_msgs.msg import TransformStamped

    x, y, z, w = matrix_to_quat(np.asarray(T, float)[:3, :3])
    tf = TransformStamped()
    tf.header.stamp, tf.header.frame_id = stamp, parent
    tf.child_frame_id = child
    t = np.asarray(T, float)[:3, 3]
    tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z = (
        float(t[0]), float(t[1]), float(t[2]),
    )  # fmt: skip
    r = tf.transform.rotation
    r.x, r.y, r.z, r.w = float(x), float(y), float(z), float(w)
    return tf


def tree_add_message(tree: StaticTree, msg: Any) -> None:
    """Add every transform of a ``tf2_msgs/TFMessage`` to ``tree``."""
    for tf in msg.transforms:
        t, q = tf.transform.translation, tf.transform.rotation
        tree.add(
            tf.header.frame_id,
            tf.child_frame_id,
            transform_matrix((t.x, t.y, t.z), (q.x, q.y, q.z, q.w)),
        )


class TfStaticListener:
    """Collects ``/tf_static`` on a node where ``tf2_msgs`` imports (``available`` says)."""

    def __init__(self, node: Any) -> None:
        self.tree = StaticTree()
        self._lock = threading.Lock()
        self.available = tf2_available()
        if not self.available:
            return
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from tf2_msgs.msg import TFMessage

        qos = QoSProfile(
            depth=100,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )  # what tf2's static broadcaster offers
        node.create_subscription(TFMessage, TF_STATIC_TOPIC, self._on_msg, qos)

    def _on_msg(self, msg: Any) -> None:
        with self._lock:
            tree_add_message(self.tree, msg)

    def lookup(self, parent: str, child: str) -> np.ndarray | None:
        with self._lock:
            return self.tree.lookup(parent, child)


__all__ = [
    "TF_STATIC_TOPIC",
    "TF_TOPIC",
    "StaticTree",
    "TfStaticListener",
    "map_to_odom",
    "matrix_to_quat",
    "matrix_to_transform",
    "quat_to_matrix",
    "rotation_angle_rad",
    "tf2_available",
    "transform_matrix",
    "transform_stamped",
    "tree_add_message",
]
