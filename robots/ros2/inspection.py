"""The executive's own ROS outputs under ``/inspection/…``: tree snapshot, map, path, captures
(the record as JSON and the image itself), and the map -> odom transform.

``build_*`` functions turn the mission's data into messages (pure, testable without DDS);
``InspectionPublisher`` owns the publishers on a node and offers both the ``publish_*`` calls and
the ``log_*`` calls of ``executive.viz.MissionViz`` (same names and arguments), so the runner can
hand it the same calls it makes on its live view.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from robots.port import Odometry, Pose2D
from robots.ros2.convert import rgb_to_image, s_to_stamp, yaw_to_quat
from robots.ros2.tf import TF_TOPIC, map_to_odom, tf2_available, transform_stamped

TREE_TOPIC = "/inspection/tree"
MAP_TOPIC = "/inspection/map"
PATH_TOPIC = "/inspection/path"
CAPTURES_TOPIC = "/inspection/captures"
CAPTURE_IMAGE_TOPIC = "/inspection/capture/image"
"""Each collected image as ``sensor_msgs/Image`` (``rgb8``); ``…/compressed`` carries it as PNG."""
MAP_TO_ODOM_TOPIC = "/inspection/map_to_odom"
"""map -> odom as ``geometry_msgs/TransformStamped`` (latched), also where ``/tf`` is missing."""

LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
"""Late subscribers (RViz, ``ros2 topic echo``) get the last map and path."""
TREE_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
"""Tree changes can come in bursts: keep ten so that none is overwritten before delivery."""


def _attr(obj: Any, name: str, default: Any = None) -> Any:
    if isinstance(obj, Mapping):
        return obj.get(name, default)
    return getattr(obj, name, default)


def build_map_markers(
    columns: Sequence[Any], goals: Sequence[Any], stamp: Any, frame_id: str = "map"
) -> MarkerArray:
    """Column boxes (``ColumnEntry``: ``id``, ``box``) as cubes with an id label, and face goals
    (``FaceGoal``: ``x``, ``y``, ``yaw``, ``valid``) as arrows; the first marker clears old ones."""
    out = MarkerArray()
    clear = Marker()
    clear.header.stamp, clear.header.frame_id = stamp, frame_id
    clear.action = Marker.DELETEALL
    out.markers.append(clear)
    for col in columns:
        box = _attr(col, "box")
        if box is None:
            continue
        cid = int(_attr(col, "id", 0))
        cx, cy = (float(c) for c in np.asarray(_attr(box, "center_xy"), dtype=float)[:2])
        sx, sy = (float(s) for s in np.asarray(_attr(box, "size"), dtype=float)[:2])
        z0, z1 = float(_attr(box, "z_min", 0.0)), float(_attr(box, "z_max", 1.0))
        m = Marker()
        m.header.stamp, m.header.frame_id = stamp, frame_id
        m.ns, m.id, m.type, m.action = "columns", cid, Marker.CUBE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = cx, cy, 0.5 * (z0 + z1)
        m.pose.orientation = yaw_to_quat(float(_attr(box, "yaw_rad", 0.0)))
        m.scale.x, m.scale.y, m.scale.z = max(sx, 1e-3), max(sy, 1e-3), max(z1 - z0, 1e-3)
        m.color.r, m.color.g, m.color.b, m.color.a = 0.85, 0.55, 0.1, 0.6
        out.markers.append(m)
        t = Marker()
        t.header.stamp, t.header.frame_id = stamp, frame_id
        t.ns, t.id, t.type, t.action = "column_ids", cid, Marker.TEXT_VIEW_FACING, Marker.ADD
        t.pose.position.x, t.pose.position.y, t.pose.position.z = cx, cy, z1 + 0.3
        t.pose.orientation.w = 1.0
        t.scale.z = 0.3
        t.color.r = t.color.g = t.color.b = t.color.a = 1.0
        t.text = f"C{cid:02d}"
        out.markers.append(t)
    for i, g in enumerate(goals):
        m = Marker()
        m.header.stamp, m.header.frame_id = stamp, frame_id
        m.ns, m.id, m.type, m.action = "face_goals", i, Marker.ARROW, Marker.ADD
        m.pose.position.x, m.pose.position.y = float(_attr(g, "x")), float(_attr(g, "y"))
        m.pose.position.z = 0.05
        m.pose.orientation = yaw_to_quat(float(_attr(g, "yaw")))
        m.scale.x, m.scale.y, m.scale.z = 0.35, 0.06, 0.06
        valid = bool(_attr(g, "valid", True))
        m.color.r, m.color.g, m.color.b, m.color.a = (
            (0.1, 0.8, 0.2, 1.0) if valid else (0.8, 0.1, 0.1, 1.0)
        )
        out.markers.append(m)
    return out


def build_path(xy: np.ndarray | None, stamp: Any, frame_id: str = "map") -> Path:
    """(M, 2) waypoints in the map frame as ``nav_msgs/Path`` (each pose faces the next one)."""
    msg = Path()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    if xy is None:
        return msg
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    for i, (x, y) in enumerate(pts):
        j = min(i + 1, len(pts) - 1)
        dx, dy = pts[j] - pts[i] if j != i else (pts[i] - pts[i - 1] if i > 0 else (1.0, 0.0))
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation = yaw_to_quat(math.atan2(float(dy), float(dx)))
        msg.poses.append(ps)
    return msg


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    return str(obj)


def png_image(rgb: np.ndarray, stamp: Any, frame_id: str) -> CompressedImage:
    """An RGB (H, W, 3) uint8 image as a lossless ``sensor_msgs/CompressedImage`` (``png``)."""
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("PNG encoding failed")
    msg = CompressedImage()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.format = "rgb8; png compressed bgr8"  # what image_transport's png plugin writes
    msg.data = buf.tobytes()
    return msg


class InspectionPublisher:
    """Publishers for ``/inspection/*`` on an existing node (created in ``setup`` of the driver).

    ``odometry`` returns the odometry the mission's pose was computed with (ROS time, odom
    frame); with it, each pose becomes a map -> odom transform on ``/inspection/map_to_odom`` and,
    where ``tf2_msgs`` imports, on ``/tf``.
    """

    def __init__(
        self,
        node: Node,
        frame_id: str = "map",
        odom_frame: str = "odom",
        camera_frame: str = "camera_color_optical_frame",
        odometry: Callable[[], Odometry | None] | None = None,
    ) -> None:
        self._node = node
        self.frame_id = frame_id
        """Frame of the map, path and goals (the SLAM map frame)."""
        self.odom_frame = odom_frame
        self.camera_frame = camera_frame
        self._odometry = odometry
        self._tree = node.create_publisher(String, TREE_TOPIC, TREE_QOS)
        self._map = node.create_publisher(MarkerArray, MAP_TOPIC, LATCHED)
        self._path = node.create_publisher(Path, PATH_TOPIC, LATCHED)
        self._captures = node.create_publisher(String, CAPTURES_TOPIC, 50)
        self._image = node.create_publisher(Image, CAPTURE_IMAGE_TOPIC, 10)
        self._png = node.create_publisher(CompressedImage, CAPTURE_IMAGE_TOPIC + "/compressed", 10)
        self._map_odom = node.create_publisher(TransformStamped, MAP_TO_ODOM_TOPIC, LATCHED)
        self._tf: Any = None
        if tf2_available():  # a sourced ROS install; not among the pip wheels
            from tf2_msgs.msg import TFMessage

            self._tf = node.create_publisher(TFMessage, TF_TOPIC, 100)
        self._last_tree: str | None = None
        self.published = {"tree": 0, "map": 0, "path": 0, "captures": 0, "images": 0, "tf": 0}

    def _stamp(self) -> Any:
        return self._node.get_clock().now().to_msg()

    # --- the calls the mission runner makes -------------------------------------------------
    def publish_tree(self, json_str: str) -> bool:
        """The tree snapshot as JSON; sent only when it differs from the last one (True if sent)."""
        if json_str == self._last_tree:
            return False
        self._last_tree = json_str
        self._tree.publish(String(data=json_str))
        self.published["tree"] += 1
        return True

    def publish_map(self, columns: Sequence[Any], goals: Sequence[Any]) -> None:
        """Column boxes and face goals as a ``MarkerArray``."""
        self._map.publish(build_map_markers(columns, goals, self._stamp(), self.frame_id))
        self.published["map"] += 1

    def publish_path(self, xy: np.ndarray | None) -> None:
        """The global path (M, 2) in the map frame."""
        self._path.publish(build_path(xy, self._stamp(), self.frame_id))
        self.published["path"] += 1

    def publish_capture(self, meta: Mapping[str, Any], rgb: np.ndarray | None = None) -> None:
        """One capture event: the image (``Image`` and PNG ``CompressedImage``, in the camera
        frame) and then its record as JSON, which names the image's stamp and topic."""
        meta = dict(meta)
        if rgb is not None:
            stamp = self._stamp()
            self._image.publish(rgb_to_image(np.asarray(rgb), stamp, self.camera_frame))
            self._png.publish(png_image(np.asarray(rgb), stamp, self.camera_frame))
            meta["image_stamp"] = [int(stamp.sec), int(stamp.nanosec)]
            meta["image_topic"] = self._image.topic_name
            self.published["images"] += 1
        self._captures.publish(String(data=json.dumps(meta, default=_jsonable)))
        self.published["captures"] += 1

    def publish_pose(self, pose_map: Pose2D) -> Pose2D | None:
        """map -> odom for the mission's base pose in the map; None without odometry yet."""
        odom = self._odometry() if self._odometry is not None else None
        if odom is None:
            return None
        T = map_to_odom(pose_map, odom.pose)
        tf = transform_stamped(self.frame_id, self.odom_frame, T, s_to_stamp(odom.t))
        self._map_odom.publish(tf)
        if self._tf is not None:
            from tf2_msgs.msg import TFMessage

            self._tf.publish(TFMessage(transforms=[tf]))
            self.published["tf"] += 1
        return T

    # --- the same calls under the live view's names (executive.viz.MissionViz) --------------
    def log_tree(self, t: float, unicode_text: str, statuses: Mapping[str, str]) -> None:
        self.publish_tree(json.dumps({"t": t, "tree": unicode_text, "statuses": dict(statuses)}))

    def log_map(
        self,
        t: float,
        points_xyz: np.ndarray | None,
        point_labels: np.ndarray | None,
        columns: Sequence[Any],
        goals: Sequence[Any],
    ) -> None:
        self.publish_map(columns, goals)

    def log_nav(self, t: float, path: np.ndarray | None, v: float, w: float) -> None:
        self.publish_path(path)

    def log_capture(self, t: float, rgb: np.ndarray, meta: Mapping[str, Any]) -> None:
        self.publish_capture(meta, rgb)

    def log_frame(self, t: float, frame: Any, labels: np.ndarray | None = None) -> None:
        """Not published: the camera topics already carry the frames."""

    def log_pose(self, t: float, pose_map: Any) -> None:
        """map -> odom (``publish_pose``)."""
        self.publish_pose(pose_map)

    def log_world_truth(self, world: Any, map_to_world: Any) -> None:
        """Not published: a robot has no ground truth."""

    def close(self) -> None:
        """The driver destroys the node; nothing to do here."""


class TeeViz:
    """Sends every live-view call (``executive.viz.MissionViz`` protocol) to several sinks, e.g.
    the rerun view and the ``/inspection/*`` publishers; a failing sink never stops the others."""

    def __init__(self, *sinks: Any) -> None:
        self.sinks = [s for s in sinks if s is not None]
        first = self.sinks[0] if self.sinks else None
        self.mode = getattr(first, "mode", "off")
        self.address = getattr(first, "address", None)

    def _call(self, name: str, *args: Any) -> None:
        for sink in self.sinks:
            fn = getattr(sink, name, None)
            if fn is None:
                continue
            try:
                fn(*args)
            except Exception:  # the live view must never stop a mission
                pass

    def log_frame(self, t: float, frame: Any, labels: np.ndarray | None = None) -> None:
        self._call("log_frame", t, frame, labels)

    def log_pose(self, t: float, pose_map: Any) -> None:
        self._call("log_pose", t, pose_map)

    def log_map(
        self,
        t: float,
        points_xyz: np.ndarray | None,
        point_labels: np.ndarray | None,
        columns: Sequence[Any],
        goals: Sequence[Any],
    ) -> None:
        self._call("log_map", t, points_xyz, point_labels, columns, goals)

    def log_nav(self, t: float, path: np.ndarray | None, v: float, w: float) -> None:
        self._call("log_nav", t, path, v, w)

    def log_tree(self, t: float, unicode_text: str, statuses: Mapping[str, str]) -> None:
        self._call("log_tree", t, unicode_text, statuses)

    def log_capture(self, t: float, rgb: np.ndarray, meta: Mapping[str, Any]) -> None:
        self._call("log_capture", t, rgb, meta)

    def log_world_truth(self, world: Any, map_to_world: Any) -> None:
        self._call("log_world_truth", world, map_to_world)

    def set_cameras(self, T_base_cam: np.ndarray, capture_intrinsics: Any = None) -> None:
        self._call("set_cameras", T_base_cam, capture_intrinsics)

    def close(self) -> None:
        self._call("close")

    def __enter__(self) -> TeeViz:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = [
    "CAPTURES_TOPIC",
    "CAPTURE_IMAGE_TOPIC",
    "MAP_TO_ODOM_TOPIC",
    "MAP_TOPIC",
    "PATH_TOPIC",
    "TREE_TOPIC",
    "InspectionPublisher",
    "TeeViz",
    "build_map_markers",
    "build_path",
    "png_image",
]
