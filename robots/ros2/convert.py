"""Conversions between ROS 2 messages and the project's types (numpy arrays, dataclasses).

Pure functions: they build or read message objects and never touch the middleware, so the driver
and the simulator bridge share them and the tests check them without DDS.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Quaternion
from nav_msgs.msg import Odometry as OdometryMsg
from sensor_msgs.msg import CameraInfo, Image

from core.camera import CameraIntrinsics
from robots.port import Odometry, Pose2D

DEPTH_MM_PER_M = 1000.0
"""RealSense ``16UC1`` depth is in millimetres."""


class ImageEncodingError(ValueError):
    """An image message whose encoding or size this driver cannot read."""


def stamp_to_s(stamp: TimeMsg) -> float:
    """``builtin_interfaces/Time`` to seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def s_to_stamp(t_s: float) -> TimeMsg:
    """Seconds to ``builtin_interfaces/Time`` (rounded to the nanosecond, never negative)."""
    ns = max(0, int(round(t_s * 1e9)))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def yaw_to_quat(yaw_rad: float) -> Quaternion:
    """Rotation about +z as a quaternion message."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw_rad), w=math.cos(0.5 * yaw_rad))


def quat_to_yaw(q: Quaternion) -> float:
    """Yaw (rotation about +z) of a quaternion message, in radians."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _rows(msg: Image, channels: int, itemsize: int, dtype: str) -> np.ndarray:
    """The image buffer as (H, W, C) honouring the row stride ``step`` and endianness."""
    row_bytes = msg.width * channels * itemsize
    if msg.step < row_bytes:
        raise ImageEncodingError(f"image step {msg.step} < {row_bytes} bytes for {msg.encoding}")
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size < msg.step * msg.height:
        raise ImageEncodingError(
            f"image data has {buf.size} bytes, expected {msg.step * msg.height} "
            f"({msg.width}x{msg.height} {msg.encoding})"
        )
    rows = buf[: msg.step * msg.height].reshape(msg.height, msg.step)[:, :row_bytes]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    arr = np.ascontiguousarray(rows).view(dt).reshape(msg.height, msg.width, channels)
    return arr.astype(np.dtype(dtype).newbyteorder("="), copy=False)


def image_to_rgb(msg: Image) -> np.ndarray:
    """Colour image (``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``) to (H, W, 3) uint8 RGB."""
    enc = msg.encoding.lower()
    if enc in ("rgb8", "bgr8"):
        arr = _rows(msg, 3, 1, "u1")
    elif enc in ("rgba8", "bgra8"):
        arr = _rows(msg, 4, 1, "u1")[:, :, :3]
    else:
        raise ImageEncodingError(f"colour encoding {msg.encoding!r} (expected rgb8 or bgr8)")
    if enc.startswith("bgr"):
        arr = arr[:, :, ::-1]
    return np.ascontiguousarray(arr)


def image_to_depth_m(msg: Image) -> np.ndarray:
    """Depth image (``16UC1``/``mono16`` millimetres or ``32FC1`` metres) to (H, W) float32 m."""
    enc = msg.encoding.upper()
    if enc in ("16UC1", "MONO16"):
        return _rows(msg, 1, 2, "u2")[:, :, 0].astype(np.float32) / np.float32(DEPTH_MM_PER_M)
    if enc == "32FC1":
        d = _rows(msg, 1, 4, "f4")[:, :, 0].astype(np.float32)
        d[~np.isfinite(d)] = 0.0
        return d
    raise ImageEncodingError(f"depth encoding {msg.encoding!r} (expected 16UC1 or 32FC1)")


def image_to_labels(msg: Image) -> np.ndarray:
    """A ``mono8`` label image (Tokaido ids) to (H, W) uint8."""
    if msg.encoding.lower() not in ("mono8", "8uc1"):
        raise ImageEncodingError(f"label encoding {msg.encoding!r} (expected mono8)")
    return np.ascontiguousarray(_rows(msg, 1, 1, "u1")[:, :, 0])


def labels_to_image(labels: np.ndarray, stamp: TimeMsg, frame_id: str) -> Image:
    """(H, W) uint8 label ids to a ``mono8`` image message."""
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(labels.shape[0]), int(labels.shape[1])
    msg.encoding = "mono8"
    msg.is_bigendian = 0
    msg.step = msg.width
    msg.data = np.ascontiguousarray(labels, dtype=np.uint8).tobytes()
    return msg


def rgb_to_image(rgb: np.ndarray, stamp: TimeMsg, frame_id: str, encoding: str = "rgb8") -> Image:
    """(H, W, 3) uint8 RGB to an ``rgb8`` (or ``bgr8``) image message."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ImageEncodingError(f"colour array of shape {rgb.shape} {rgb.dtype}")
    arr = rgb[:, :, ::-1] if encoding == "bgr8" else rgb
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = 3 * msg.width
    msg.data = np.ascontiguousarray(arr).tobytes()
    return msg


def depth_to_image(depth_m: np.ndarray, stamp: TimeMsg, frame_id: str) -> Image:
    """(H, W) metres to a ``16UC1`` millimetre image (0 = no data; clipped at 65.535 m)."""
    mm = np.rint(np.nan_to_num(depth_m, nan=0.0, posinf=0.0, neginf=0.0) * DEPTH_MM_PER_M)
    mm = np.clip(mm, 0, 65535).astype("<u2")
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(mm.shape[0]), int(mm.shape[1])
    msg.encoding = "16UC1"
    msg.is_bigendian = 0
    msg.step = 2 * msg.width
    msg.data = mm.tobytes()
    return msg


def camera_info_to_intrinsics(
    msg: CameraInfo, depth_scale: float = CameraIntrinsics.depth_scale
) -> CameraIntrinsics:
    """``sensor_msgs/CameraInfo`` (its ``k`` matrix and plumb-bob ``d``) to intrinsics."""
    k = list(msg.k)
    if msg.width <= 0 or msg.height <= 0 or k[0] <= 0.0 or k[4] <= 0.0:
        raise ImageEncodingError(
            f"camera_info without calibration (width {msg.width}, height {msg.height}, "
            f"fx {k[0]}, fy {k[4]})"
        )
    d = [float(x) for x in msg.d]
    model = str(msg.distortion_model or "plumb_bob")
    if not all(math.isfinite(x) for x in d):
        raise ImageEncodingError(f"camera_info distortion d {d}: not finite")
    if any(d) and (model != "plumb_bob" or len(d) not in (4, 5)):
        # other models (rational_polynomial, equidistant) are not approximated by plumb-bob
        raise ImageEncodingError(
            f"camera_info distortion_model {model!r} with d {d}: only plumb_bob (k1 k2 p1 p2 k3)"
        )
    return CameraIntrinsics(
        float(k[0]), float(k[4]), float(k[2]), float(k[5]), int(msg.width), int(msg.height),
        depth_scale, tuple(d) if any(d) else (0.0,) * 5,  # type: ignore[arg-type]
    )  # fmt: skip


def intrinsics_to_camera_info(K: CameraIntrinsics, stamp: TimeMsg, frame_id: str) -> CameraInfo:
    """Intrinsics to a ``plumb_bob`` camera_info: ``d`` carries the lens distortion (k1 k2 p1
    p2 k3; zeros for a rectified image, as the RealSense driver sends), so a subscriber
    undistorts exactly what the simulator's lens model rendered."""
    msg = CameraInfo()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(K.width), int(K.height)
    msg.distortion_model = "plumb_bob"
    msg.d = [float(x) for x in K.distortion]
    msg.k = [K.fx, 0.0, K.cx, 0.0, K.fy, K.cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [K.fx, 0.0, K.cx, 0.0, 0.0, K.fy, K.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def odometry_from_msg(msg: OdometryMsg) -> Odometry:
    """``nav_msgs/Odometry`` (odom → base_footprint) to the port's planar odometry."""
    p = msg.pose.pose
    return Odometry(
        t=stamp_to_s(msg.header.stamp),
        pose=Pose2D(float(p.position.x), float(p.position.y), quat_to_yaw(p.orientation)),
        v_mps=float(msg.twist.twist.linear.x),
        w_radps=float(msg.twist.twist.angular.z),
    )


def odometry_to_msg(
    odom: Odometry, stamp: TimeMsg, frame_id: str = "odom", child_frame_id: str = "base_footprint"
) -> OdometryMsg:
    """Planar odometry to ``nav_msgs/Odometry`` as the TurtleBot3 node publishes it."""
    msg = OdometryMsg()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(odom.pose.x)
    msg.pose.pose.position.y = float(odom.pose.y)
    msg.pose.pose.orientation = yaw_to_quat(odom.pose.yaw)
    msg.twist.twist.linear.x = float(odom.v_mps)
    msg.twist.twist.angular.z = float(odom.w_radps)
    return msg
