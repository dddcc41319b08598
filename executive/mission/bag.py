"""Recording a run to a rosbag2 MCAP file and reading one back (docs/record-replay.md).

``RecordingRobot`` wraps any ``Robot`` (simulator or ROS 2) and writes what the mission reads
and does, on the real robot's topics: colour (``rgb8``), aligned depth (``16UC1`` mm),
camera_info, ``/odom``, ``/cmd_vel`` (``TwistStamped``), the camera mount on ``/tf_static``,
the mission's timeline on ``/inspection/events`` and its configuration on
``/inspection/config``. The mission is handed the frames and odometry as they were recorded
(depth in whole millimetres, as a RealSense delivers it), so running the perception on the bag
sees exactly what the live mission saw.

``BagReader`` reads such a file, or any rosbag2 recording of the robot (a bag folder or a
single ``.mcap`` / ``.db3``), as ``RgbdFrame`` + ``Odometry`` pairs. ``rosbags`` (pure Python)
does the file format; it is imported only here, when a bag is used.
"""

from __future__ import annotations

import json
import os
import shutil
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame
from robots.port import Odometry, Pose2D, Robot

COLOR_TOPIC = "/camera/camera/color/image_raw"
DEPTH_TOPIC = "/camera/camera/aligned_depth_to_color/image_raw"
CAMERA_INFO_TOPIC = "/camera/camera/color/camera_info"
LABELS_TOPIC = "/camera/camera/semantic/image_raw"
"""Ground-truth labels (``mono8`` Tokaido ids), simulator only (as ``robots.ros2.sim_bridge``)."""
ODOM_TOPIC = "/odom"
CMD_VEL_TOPIC = "/cmd_vel"
TF_STATIC_TOPIC = "/tf_static"
EVENTS_TOPIC = "/inspection/events"
"""One ``std_msgs/String`` per timeline line: ``{"t": s, "kind": ..., "text": ...}``."""
CONFIG_TOPIC = "/inspection/config"
"""One ``std_msgs/String``: the run's ``config.yaml`` (what replay re-runs the perception with)."""
BASE_FRAME = "base_footprint"
ODOM_FRAME = "odom"
CAMERA_FRAME = "camera_color_optical_frame"
DEPTH_MM_PER_M = 1000.0
PAIR_TOLERANCE_S = 0.015
"""Colour and depth stamps this close form one frame (``Ros2Config.pair_tolerance_s``)."""

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"


class BagError(ValueError):
    """A bag that cannot be written or read; the message is one line naming the file."""


@cache
def _typestore() -> Any:
    """The ROS 2 Jazzy message types (rosbags), imported on first use."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise BagError("bags need the rosbags package: pip install rosbags") from None
    return get_typestore(Stores.ROS2_JAZZY)


def _msg(name: str, **fields: Any) -> Any:
    return _typestore().types[name](**fields)


def _header(t_s: float, frame_id: str) -> Any:
    ns = max(0, int(round(t_s * 1e9)))
    stamp = _msg("builtin_interfaces/msg/Time", sec=ns // 10**9, nanosec=ns % 10**9)
    return _msg("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)


def stamp_s(header: Any) -> float:
    """A message header's stamp in seconds."""
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _vec(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return _msg("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))


def _quat(q_xyzw: Any) -> Any:
    x, y, z, w = (float(v) for v in q_xyzw)
    return _msg("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w)


# --- project types -> messages ---------------------------------------------------------------
def image_msg(t_s: float, array: np.ndarray, encoding: str, frame_id: str = CAMERA_FRAME) -> Any:
    """An (H, W[, C]) array as ``sensor_msgs/Image`` (little-endian, rows unpadded)."""
    a = np.ascontiguousarray(array)
    h, w = a.shape[:2]
    data = a.view(np.uint8).reshape(-1)
    return _msg(
        IMAGE,
        header=_header(t_s, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=len(data) // max(h, 1),
        data=data,
    )


def depth_mm(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) metres to ``16UC1`` millimetres (0 = no data; clipped at 65.535 m)."""
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.rint(d * DEPTH_MM_PER_M), 0, 65535).astype("<u2")


def camera_info_msg(t_s: float, K: CameraIntrinsics, frame_id: str = CAMERA_FRAME) -> Any:
    """The intrinsics as a ``plumb_bob`` camera_info (as the RealSense driver sends it)."""
    k = [K.fx, 0.0, K.cx, 0.0, K.fy, K.cy, 0.0, 0.0, 1.0]
    p = [K.fx, 0.0, K.cx, 0.0, 0.0, K.fy, K.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    roi = _msg(
        "sensor_msgs/msg/RegionOfInterest",
        x_offset=0,
        y_offset=0,
        height=0,
        width=0,
        do_rectify=False,
    )
    return _msg(
        CAMERA_INFO,
        header=_header(t_s, frame_id),
        height=int(K.height),
        width=int(K.width),
        distortion_model="plumb_bob",
        d=np.array(K.distortion, dtype=np.float64),
        k=np.array(k, dtype=np.float64),
        r=np.eye(3).ravel(),
        p=np.array(p, dtype=np.float64),
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


def odometry_msg(odom: Odometry) -> Any:
    """Planar odometry as ``nav_msgs/Odometry`` (odom -> base_footprint), as TurtleBot3 sends it."""
    yaw = float(odom.pose.yaw)
    point = _msg("geometry_msgs/msg/Point", x=float(odom.pose.x), y=float(odom.pose.y), z=0.0)
    pose = _msg("geometry_msgs/msg/Pose", position=point, orientation=_quat(_yaw_q(yaw)))
    twist = _msg("geometry_msgs/msg/Twist", linear=_vec(odom.v_mps), angular=_vec(z=odom.w_radps))
    return _msg(
        ODOMETRY,
        header=_header(odom.t, ODOM_FRAME),
        child_frame_id=BASE_FRAME,
        pose=_msg("geometry_msgs/msg/PoseWithCovariance", pose=pose, covariance=np.zeros(36)),
        twist=_msg("geometry_msgs/msg/TwistWithCovariance", twist=twist, covariance=np.zeros(36)),
    )


def _yaw_q(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(0.5 * yaw)), float(np.cos(0.5 * yaw)))


def twist_msg(t_s: float, v_mps: float, w_radps: float) -> Any:
    """A drive command as ``geometry_msgs/TwistStamped`` in base_footprint."""
    twist = _msg("geometry_msgs/msg/Twist", linear=_vec(v_mps), angular=_vec(z=w_radps))
    return _msg(TWIST_STAMPED, header=_header(t_s, BASE_FRAME), twist=twist)


def tf_static_msg(t_s: float, T_base_cam: np.ndarray, child: str = CAMERA_FRAME) -> Any:
    """The camera mount (4x4, camera optical frame in base_footprint) as ``/tf_static``."""
    from executive.io.tum import rot_to_quat

    T = np.asarray(T_base_cam, dtype=float)
    tf = _msg(
        "geometry_msgs/msg/Transform",
        translation=_vec(*T[:3, 3]),
        rotation=_quat(rot_to_quat(T[:3, :3])),
    )
    stamped = _msg(
        "geometry_msgs/msg/TransformStamped",
        header=_header(t_s, BASE_FRAME),
        child_frame_id=child,
        transform=tf,
    )
    return _msg(TF_MESSAGE, transforms=[stamped])


def string_msg(text: str) -> Any:
    return _msg(STRING, data=text)


# --- messages -> project types ---------------------------------------------------------------
def _rows(msg: Any, channels: int, dtype: str) -> np.ndarray:
    """The image buffer as (H, W, C), honouring the row stride and the byte order."""
    item = np.dtype(dtype).itemsize
    row = int(msg.width) * channels * item
    buf = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if int(msg.step) < row or buf.size < int(msg.step) * int(msg.height):
        raise BagError(f"image {msg.width}x{msg.height} {msg.encoding}: data too short")
    rows = buf[: msg.step * msg.height].reshape(msg.height, msg.step)[:, :row]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    arr = np.ascontiguousarray(rows).view(dt).reshape(msg.height, msg.width, channels)
    return arr.astype(np.dtype(dtype).newbyteorder("="), copy=False)


def image_rgb(msg: Any) -> np.ndarray:
    """``rgb8`` / ``bgr8`` / ``rgba8`` / ``bgra8`` to (H, W, 3) uint8 RGB."""
    enc = str(msg.encoding).lower()
    if enc not in ("rgb8", "bgr8", "rgba8", "bgra8"):
        raise BagError(f"colour encoding {msg.encoding!r} (expected rgb8 or bgr8)")
    arr = _rows(msg, 4 if enc.endswith("a8") else 3, "u1")[:, :, :3]
    return np.ascontiguousarray(arr[:, :, ::-1] if enc.startswith("bgr") else arr)


def image_depth_m(msg: Any) -> np.ndarray:
    """``16UC1`` / ``mono16`` (mm) or ``32FC1`` (m) depth to (H, W) float32 metres, 0 invalid."""
    enc = str(msg.encoding).upper()
    if enc in ("16UC1", "MONO16"):
        return _rows(msg, 1, "u2")[:, :, 0].astype(np.float32) / np.float32(DEPTH_MM_PER_M)
    if enc == "32FC1":
        d = _rows(msg, 1, "f4")[:, :, 0].astype(np.float32)
        d[~np.isfinite(d)] = 0.0
        return d
    raise BagError(f"depth encoding {msg.encoding!r} (expected 16UC1 or 32FC1)")


def image_labels(msg: Any) -> np.ndarray:
    if str(msg.encoding).lower() not in ("mono8", "8uc1"):
        raise BagError(f"label encoding {msg.encoding!r} (expected mono8)")
    return np.ascontiguousarray(_rows(msg, 1, "u1")[:, :, 0])


def intrinsics_of(msg: Any) -> CameraIntrinsics:
    """``sensor_msgs/CameraInfo`` to intrinsics (plumb-bob distortion kept)."""
    k = [float(v) for v in msg.k]
    if msg.width <= 0 or msg.height <= 0 or k[0] <= 0.0 or k[4] <= 0.0:
        raise BagError(f"camera_info without calibration ({msg.width}x{msg.height}, fx {k[0]})")
    d = [float(v) for v in msg.d][:5] if str(msg.distortion_model) == "plumb_bob" else []
    k1, k2, p1, p2, k3 = d + [0.0] * (5 - len(d))
    return CameraIntrinsics(
        k[0], k[4], k[2], k[5], int(msg.width), int(msg.height), distortion=(k1, k2, p1, p2, k3)
    )  # fmt: skip


def odometry_of(msg: Any) -> Odometry:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    yaw = float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))
    return Odometry(
        stamp_s(msg.header),
        Pose2D(float(p.x), float(p.y), yaw),
        float(msg.twist.twist.linear.x),
        float(msg.twist.twist.angular.z),
    )


def transform_of(msg: Any) -> np.ndarray:
    """A ``geometry_msgs/TransformStamped`` as a 4x4 matrix (child frame in the header's)."""
    from executive.io.tum import quat_to_rot

    tr, r = msg.transform.translation, msg.transform.rotation
    T = np.eye(4)
    T[:3, :3] = quat_to_rot(float(r.x), float(r.y), float(r.z), float(r.w))
    T[:3, 3] = [float(tr.x), float(tr.y), float(tr.z)]
    return T


def frame_of(color: Any, depth: Any, info: Any, labels: Any = None) -> RgbdFrame:
    """One RgbdFrame from its colour, depth, camera_info (and label) messages."""
    rgb, d = image_rgb(color), image_depth_m(depth)
    if d.shape != rgb.shape[:2]:
        raise BagError(f"depth {d.shape[1]}x{d.shape[0]} is not registered to colour")
    K = intrinsics_of(info)
    if (K.width, K.height) != (rgb.shape[1], rgb.shape[0]):
        raise BagError(f"camera_info {K.width}x{K.height} for {rgb.shape[1]}x{rgb.shape[0]}")
    t, t_depth = stamp_s(color.header), stamp_s(depth.header)
    gt = image_labels(labels) if labels is not None else None
    return RgbdFrame(t, rgb, d, K, gt, None if t_depth == t else t_depth)


# --- writing ---------------------------------------------------------------------------------
class BagWriter:
    """A rosbag2 MCAP file (zstd chunks) written through a temporary folder beside ``path``
    and renamed into place by ``close()``: an interrupted recording never leaves a truncated
    file under the user's name (a killed process leaves the folder, with every chunk of 1 MiB
    completed so far, for ``mcap recover``)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = check_bag_path(path)
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        self._tmp = self.path.with_name(f".{self.path.name}.tmp{os.getpid()}")
        if self._tmp.exists():
            shutil.rmtree(self._tmp)
        self._writer = Writer(self._tmp, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except OSError as exc:
            raise BagError(f"--bag {self.path}: cannot write: {exc.strerror or exc}") from None
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    def write(self, topic: str, msg: Any, log_t_s: float, latched: bool = False) -> None:
        """Serialise ``msg`` onto ``topic`` at ``log_t_s`` (robot clock, seconds)."""
        ts = _typestore()
        conn = self._conns.get(topic)
        if conn is None:
            qos = [_latched_qos()] if latched else []
            conn = self._writer.add_connection(
                topic, msg.__msgtype__, typestore=ts, offered_qos_profiles=qos
            )
            self._conns[topic] = conn
        ns = max(0, int(round(log_t_s * 1e9)))
        self._writer.write(conn, ns, ts.serialize_cdr(msg, msg.__msgtype__))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> Path:
        """Finish the file (index, summary) and move it to ``path``."""
        if self.closed:
            return self.path
        self.closed = True
        from executive.io.atomic import fsync_dir

        self._writer.close()
        os.replace(self._tmp / f"{self._tmp.name}.mcap", self.path)
        fsync_dir(self.path.parent)
        shutil.rmtree(self._tmp, ignore_errors=True)
        return self.path


def _latched_qos() -> Any:
    """Transient-local QoS (``/tf_static``, the configuration): late subscribers of a
    ``ros2 bag play`` still get the message."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
        zero, zero, QosLiveliness.AUTOMATIC, zero, False,
    )  # fmt: skip


def check_bag_path(path: str | os.PathLike) -> Path:
    """``path`` if a new bag can be written there, else BagError naming why (checked before a
    mission starts, so a bad ``--bag`` costs nothing)."""
    p = Path(path)
    if p.suffix != ".mcap":
        raise BagError(f"--bag {p}: expected a file name ending in .mcap")
    if p.exists():
        raise BagError(f"--bag {p}: exists already; recordings are never overwritten")
    if not p.parent.is_dir():
        raise BagError(f"--bag {p}: no such folder {p.parent}")
    if not os.access(p.parent, os.W_OK):
        raise BagError(f"--bag {p}: folder {p.parent} is not writable")
    _typestore()  # rosbags is there
    return p


class RecordingRobot(Robot):
    """A ``Robot`` that records what passes through it into a ``BagWriter`` (module docstring).
    ``events()`` returns the mission's timeline so far (``TimelineEvent``s); new lines are
    written at each ``step``. Everything else is the wrapped robot's."""

    def __init__(
        self,
        robot: Robot,
        writer: BagWriter,
        events: Callable[[], Sequence[Any]] | None = None,
        config_yaml: str | None = None,
    ) -> None:
        self.robot = robot
        self.writer = writer
        self._events = events
        self._n_events = 0
        self._config_yaml = config_yaml
        self._setup_done = False
        self._T_base_cam: np.ndarray | None = None
        self._last_odom: tuple[Odometry, Odometry] | None = None
        self._closed = False

    @classmethod
    def open(
        cls, robot: Robot, cfg: Any, events: Callable[[], Sequence[Any]] | None = None
    ) -> RecordingRobot:
        """Wrap ``robot`` recording into ``cfg.bag``, the bag starting with ``cfg``'s
        ``config.yaml``; closes ``robot`` when the bag cannot be opened."""
        from executive.config import dump_yaml, git_commit

        try:
            writer = BagWriter(cfg.bag)
        except BaseException:
            robot.close()
            raise
        return cls(robot, writer, events, dump_yaml(cfg, git_commit()))

    def __getattr__(self, name: str) -> Any:
        # spec, intrinsics (a ROS robot learns them in setup) and the implementation's extras
        if name == "robot":
            raise AttributeError(name)
        return getattr(self.robot, name)

    # the tilt head and the inspection stream pass straight through (not recorded: the bag
    # holds the perception stream; the port's defaults would hide them from __getattr__)
    def tilt_rad(self) -> float:
        return self.robot.tilt_rad()

    def set_tilt(self, tilt_rad: float) -> None:
        self.robot.set_tilt(tilt_rad)

    def lift_m(self) -> float:
        return self.robot.lift_m()

    def set_lift(self, lift_m: float) -> None:
        self.robot.set_lift(lift_m)

    def capture_image(self) -> Any:
        return self.robot.capture_image()

    def capture_intrinsics(self) -> Any:
        return self.robot.capture_intrinsics()

    def capture_depth(self) -> Any:
        return self.robot.capture_depth()

    @property
    def camera_readout_s(self) -> float:
        return self.robot.camera_readout_s

    @property
    def T_base_cam(self) -> np.ndarray:
        """The mount as ``/tf_static`` holds it (what a replay reads back)."""
        if self._T_base_cam is not None:
            return self._T_base_cam
        T = _round_trip_mount(self.robot.T_base_cam)
        if self._setup_done:
            self._T_base_cam = T
        return T

    def setup(self) -> None:
        self.robot.setup()
        self._setup_done = True
        t = float(self.robot.now())
        if self._config_yaml is not None:
            self.writer.write(CONFIG_TOPIC, string_msg(self._config_yaml), t, latched=True)
        self.writer.write(TF_STATIC_TOPIC, tf_static_msg(t, self.T_base_cam), t, latched=True)

    def now(self) -> float:
        return self.robot.now()

    def step(self, dt_s: float) -> None:
        self.robot.step(dt_s)
        self._write_events()

    def get_frame(self) -> RgbdFrame | None:
        frame = self.robot.get_frame()
        if frame is None:
            return None
        t_log = float(self.robot.now())
        t_depth = frame.t if frame.depth_t is None else frame.depth_t
        msgs = {
            CAMERA_INFO_TOPIC: camera_info_msg(frame.t, frame.intrinsics),
            COLOR_TOPIC: image_msg(frame.t, np.asarray(frame.rgb, dtype=np.uint8), "rgb8"),
            DEPTH_TOPIC: image_msg(t_depth, depth_mm(frame.depth_m), "16UC1"),
        }
        if frame.gt_labels is not None:
            labels = np.asarray(frame.gt_labels, dtype=np.uint8)
            msgs[LABELS_TOPIC] = image_msg(frame.t, labels, "mono8")
        for topic, msg in msgs.items():
            self.writer.write(topic, msg, t_log)
        return frame_of(
            msgs[COLOR_TOPIC], msgs[DEPTH_TOPIC], msgs[CAMERA_INFO_TOPIC], msgs.get(LABELS_TOPIC)
        )

    def get_odometry(self) -> Odometry:
        odom = self.robot.get_odometry()
        if self._last_odom is not None and self._last_odom[0] == odom:
            return self._last_odom[1]  # read again within the tick: recorded once
        msg = odometry_msg(odom)
        self.writer.write(ODOM_TOPIC, msg, float(self.robot.now()))
        seen = odometry_of(msg)
        self._last_odom = (odom, seen)
        return seen

    def drive(self, v_mps: float, w_radps: float) -> None:
        self.robot.drive(v_mps, w_radps)
        self._write_cmd(v_mps, w_radps)

    def stop(self) -> None:
        self.robot.stop()
        self._write_cmd(0.0, 0.0)

    def _write_cmd(self, v_mps: float, w_radps: float) -> None:
        if not self._closed:
            t = float(self.robot.now())
            self.writer.write(CMD_VEL_TOPIC, twist_msg(t, v_mps, w_radps), t)

    def _write_events(self) -> None:
        if self._events is None:
            return
        try:
            events = list(self._events())
        except Exception:  # the timeline is not there yet (mission still starting)
            return
        for ev in events[self._n_events :]:
            text = json.dumps({"t": round(float(ev.t), 3), "kind": ev.kind, "text": ev.text})
            self.writer.write(EVENTS_TOPIC, string_msg(text), float(ev.t))
        self._n_events = len(events)

    def close(self) -> None:
        """Close the robot, then finish the bag (whatever the robot's close raised)."""
        if self._closed:
            return
        try:
            self._write_events()
            self.robot.close()
        finally:
            self._closed = True
            self.writer.close()

    def collisions(self) -> int:
        return self.robot.collisions()

    def ground_truth_pose(self) -> Pose2D | None:
        return self.robot.ground_truth_pose()


def _round_trip_mount(T: np.ndarray) -> np.ndarray:
    """The mount as it reads back from its ``/tf_static`` message."""
    return transform_of(tf_static_msg(0.0, T).transforms[0])


# --- reading ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class BagFrame:
    """One frame of a bag with the odometry received last before it (None: none yet)."""

    frame: RgbdFrame
    odom: Odometry | None


def is_bag(path: str | os.PathLike) -> bool:
    """A rosbag2 recording: an ``.mcap`` / ``.db3`` file or a folder with ``metadata.yaml``."""
    p = Path(path)
    return (p.is_file() and p.suffix in (".mcap", ".db3")) or (p / "metadata.yaml").is_file()


class BagReader:
    """Frames, odometry and the recorded configuration of a rosbag2 file (the robot's topics,
    module constants). Use as a context manager."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such bag")
        if not is_bag(self.path):
            raise BagError(f"{self.path}: not a rosbag2 recording (.mcap, .db3 or a bag folder)")
        _typestore()
        from rosbags.rosbag2 import Reader

        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except Exception as exc:
            raise BagError(f"{self.path}: cannot read the bag: {exc}") from None

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()

    def topics(self) -> dict[str, tuple[str, int]]:
        """Topic -> (message type, message count)."""
        out: dict[str, tuple[str, int]] = {}
        for c in self._reader.connections:
            typ, n = out.get(c.topic, (c.msgtype, 0))
            out[c.topic] = (typ, n + c.msgcount)
        return out

    def messages(self, topics: Sequence[str]) -> Iterator[tuple[str, float, Any]]:
        """(topic, log time s, message) of ``topics`` in log-time order."""
        ts = _typestore()
        conns = [c for c in self._reader.connections if c.topic in topics]
        if not conns:  # rosbags reads every topic for an empty list
            return
        for conn, ns, raw in self._reader.messages(connections=conns):
            yield conn.topic, ns * 1e-9, ts.deserialize_cdr(raw, conn.msgtype)

    def config_yaml(self) -> str | None:
        """The run's ``config.yaml`` when a ``RecordingRobot`` wrote the bag."""
        for _, _, msg in self.messages([CONFIG_TOPIC]):
            return str(msg.data)
        return None

    def events(self) -> list[dict[str, Any]]:
        """The mission timeline recorded on ``/inspection/events``."""
        return [json.loads(m.data) for _, _, m in self.messages([EVENTS_TOPIC])]

    def T_base_cam(self, camera_frame: str = CAMERA_FRAME) -> np.ndarray | None:
        """The camera mount from ``/tf_static`` (chains composed), None when not recorded."""
        edges: dict[str, tuple[str, np.ndarray]] = {}
        for _, _, msg in self.messages([TF_STATIC_TOPIC]):
            for tf in msg.transforms:
                edges[str(tf.child_frame_id)] = (str(tf.header.frame_id), transform_of(tf))
        T, frame = np.eye(4), camera_frame
        while frame != BASE_FRAME:
            if frame not in edges or len(edges) > 64:
                return None
            parent, T_parent_child = edges.pop(frame)
            T, frame = T_parent_child @ T, parent
        return T

    def frames(self) -> Iterator[BagFrame]:
        """Every colour frame with its registered depth (stamps within ``PAIR_TOLERANCE_S``),
        the camera_info and, when recorded, the labels of its stamp; each with the odometry
        received last before it (at equal log times, odometry first: the mission reads it
        before the frame)."""
        topics = [ODOM_TOPIC, CAMERA_INFO_TOPIC, LABELS_TOPIC, COLOR_TOPIC, DEPTH_TOPIC]
        missing = [
            t for t in (COLOR_TOPIC, DEPTH_TOPIC, CAMERA_INFO_TOPIC) if t not in self.topics()
        ]
        if missing:
            raise BagError(f"{self.path}: no {', '.join(missing)} in the bag")
        rank = {t: i for i, t in enumerate(topics)}
        odom: Odometry | None = None
        info: Any = None
        colors: deque[Any] = deque(maxlen=30)
        depths: deque[Any] = deque(maxlen=30)
        labels: dict[float, Any] = {}
        group: list[tuple[str, Any]] = []
        group_t: float | None = None

        def flush() -> Iterator[BagFrame]:
            nonlocal odom, info
            group.sort(key=lambda e: rank[e[0]])
            for topic, msg in group:
                if topic == ODOM_TOPIC:
                    odom = odometry_of(msg)
                elif topic == CAMERA_INFO_TOPIC:
                    info = msg
                elif topic == LABELS_TOPIC:
                    labels[stamp_s(msg.header)] = msg
                    while len(labels) > 30:
                        labels.pop(next(iter(labels)))
                else:
                    (colors if topic == COLOR_TOPIC else depths).append(msg)
                    pair = _pair(colors, depths)
                    if pair is not None and info is not None:
                        c, d = pair
                        lab = labels.pop(stamp_s(c.header), None)
                        yield BagFrame(frame_of(c, d, info, lab), odom)
            group.clear()

        for topic, t, msg in self.messages(topics):
            if group_t is not None and t != group_t:
                yield from flush()
            group_t = t
            group.append((topic, msg))
        yield from flush()


def _pair(colors: deque[Any], depths: deque[Any]) -> tuple[Any, Any] | None:
    """The newest colour and depth within ``PAIR_TOLERANCE_S`` of each other, taken out of the
    queues with everything older than them."""
    for ci in range(len(colors) - 1, -1, -1):
        tc = stamp_s(colors[ci].header)
        for di in range(len(depths) - 1, -1, -1):
            if abs(stamp_s(depths[di].header) - tc) <= PAIR_TOLERANCE_S:
                c, d = colors[ci], depths[di]
                for _ in range(ci + 1):
                    colors.popleft()
                for _ in range(di + 1):
                    depths.popleft()
                return c, d
    return None


# --- offline SLAM ----------------------------------------------------------------------------
def recorded_config(reader: BagReader) -> Any:
    """The ``MissionConfig`` the bag was recorded with (``/inspection/config``), or None."""
    import yaml

    from executive import config as C

    text = reader.config_yaml()
    if text is None:
        return None
    source = f"{reader.path} {CONFIG_TOPIC}"
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f"{source}: not YAML ({exc})") from None
    return C.apply(C.MissionConfig(), C.flatten(data or {}, source), source)


def run_slam(
    reader: BagReader,
    params: Any = None,
    T_base_cam: np.ndarray | None = None,
    max_frames: int | None = None,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The SLAM over a bag's frames, each with its odometry as the motion prior (as a mission
    runs it): stamps (N,), T_map_cam (N, 4, 4) and counts. ``T_base_cam``: the mount
    (default: ``/tf_static``'s, else the Burger's)."""
    from perception.slam import Slam, TrackingState
    from robots.spec import TurtleBot3Spec

    if T_base_cam is None:
        T_base_cam = reader.T_base_cam()
    if T_base_cam is None:
        T_base_cam = TurtleBot3Spec.burger().camera.T_base_cam()
    slam = None
    states = dict.fromkeys(TrackingState, 0)
    try:
        for i, item in enumerate(reader.frames()):
            if max_frames is not None and i >= max_frames:
                break
            if slam is None:
                slam = Slam(item.frame.intrinsics, params, T_base_cam=T_base_cam)
            res = slam.track(item.frame, item.odom.pose if item.odom is not None else None)
            states[res.state] += 1
        if slam is None:
            raise BagError(f"{reader.path}: no frame in the bag")
        slam.finish()
        stamps, poses = slam.trajectory()
        stats = {
            "frames": sum(states.values()),
            "tracked": states[TrackingState.OK],
            "lost": states[TrackingState.LOST],
            "keyframes": len(slam.keyframes),
            "map_points": int(len(slam.map_points()[0])),
        }
        return stamps, poses, stats
    finally:
        if slam is not None:
            slam.close()


def slam_command(
    path: Path,
    out: Path,
    stats_path: Path | None = None,
    max_frames: int | None = None,
    sets: Sequence[str] = (),
    async_ba: bool = False,
) -> int:
    """``bridge-inspect slam FILE.mcap --out traj.txt``: the SLAM settings the bag recorded
    (defaults for a foreign bag), local BA inline unless ``async_ba``, ``--set slam.KEY=VALUE``
    over them; writes the TUM trajectory (and ``stats_path``), prints one line."""
    import dataclasses

    from executive import config as C
    from executive.io.tum import write_text_atomic, write_trajectory
    from perception.slam import SlamParams

    with BagReader(path) as bag:
        recorded = recorded_config(bag)
        params = recorded.slam if recorded is not None else SlamParams()
        changes = {}
        for key, value in C.parse_set(sets).items():
            if not key.startswith("slam."):
                raise C.ConfigError(f"--set {key}: the slam command takes slam.* keys only")
            changes[key.removeprefix("slam.")] = value
        params = dataclasses.replace(params, ba_async=async_ba, **changes)
        stamps, poses, stats = run_slam(bag, params, max_frames=max_frames)
    write_trajectory(out, stamps, poses)
    if stats_path is not None:
        write_text_atomic(stats_path, json.dumps(stats, indent=2) + "\n")
    print(
        f"tracked {stats['tracked']}/{stats['frames']} frames of {path}, "
        f"{stats['keyframes']} keyframes, {stats['map_points']} map points -> {out}"
    )
    return 0
