"""Test kit for the ROS 2 adapters: a scripted robot and a probe node that plays the robot's side.

``ScriptedRobot`` implements the ``Robot`` port with a unicycle and synthetic RGB-D frames (so the
bridge can be tested without the simulator). ``TopicProbe`` owns its own DDS context and spinning
thread: it publishes what a TurtleBot3 + RealSense publish and records every ``/cmd_vel`` with its
wall-clock arrival time, which is what the watchdog and latency checks measure.
"""

from __future__ import annotations

import math
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame
from robots.port import Odometry, Pose2D, Robot
from robots.ros2 import check_domain_id, keep_dds_local
from robots.spec import TurtleBot3Spec


class ScriptedRobot(Robot):
    """A unicycle that obeys ``drive`` exactly and renders a frame every camera period.

    Frame ``k`` has red channel ``k % 256``, green = column index, and depth ``depth_m`` except
    pixel (0, 0), which is invalid (0), and ground-truth labels ``k % 9`` everywhere — easy to check
    after a trip through the topics.
    """

    def __init__(
        self,
        rate_hz: float = 30.0,
        width: int = 64,
        height: int = 48,
        depth_m: float = 1.5,
        tilt_head: bool = False,
        lift: bool = False,
    ) -> None:
        self.spec = TurtleBot3Spec.burger()
        if tilt_head:  # a head that moves at its speed limit; captures at twice the frame size
            self.spec = self.spec.with_tilt_head()
        if lift:  # a camera lift (1.35 m at 0.2 m/s)
            self.spec = self.spec.with_lift()
        self.tilt = 0.0
        self.tilt_cmd = 0.0
        self.lift = 0.0
        self.lift_cmd = 0.0
        self.intrinsics = CameraIntrinsics.from_hfov(width, height, math.radians(60.0))
        self.period_s = 1.0 / rate_hz
        self.depth_value_m = depth_m
        self.t = 0.0
        self.pose = Pose2D(0.0, 0.0, 0.0)
        self.cmd = (0.0, 0.0)
        self.frames_made = 0
        self._next_frame_t = 0.0
        self._pending: RgbdFrame | None = None

    def now(self) -> float:
        return self.t

    def step(self, dt_s: float) -> None:
        v, w = self.cmd
        p = self.pose
        self.pose = Pose2D(
            p.x + v * dt_s * math.cos(p.yaw), p.y + v * dt_s * math.sin(p.yaw), p.yaw + w * dt_s
        )
        self.t += dt_s
        head = self.spec.tilt_head
        if head is not None:
            step = head.max_speed_radps * dt_s
            self.tilt += max(-step, min(step, self.tilt_cmd - self.tilt))
        lift = self.spec.lift
        if lift is not None:
            step = lift.max_speed_mps * dt_s
            self.lift += max(-step, min(step, self.lift_cmd - self.lift))
        if self.t + 1e-9 >= self._next_frame_t:
            self._pending = self.render(self.frames_made)
            self.frames_made += 1
            self._next_frame_t += self.period_s

    def render(self, k: int) -> RgbdFrame:
        K = self.intrinsics
        rgb = np.zeros((K.height, K.width, 3), np.uint8)
        rgb[..., 0] = k % 256
        rgb[..., 1] = (np.arange(K.width) % 256)[None, :]
        depth = np.full((K.height, K.width), self.depth_value_m, np.float32)
        depth[0, 0] = 0.0
        labels = np.full((K.height, K.width), k % 9, np.uint8)
        return RgbdFrame(round(self.t, 6), rgb, depth, K, labels)

    def get_frame(self) -> RgbdFrame | None:
        frame, self._pending = self._pending, None
        return frame

    def get_odometry(self) -> Odometry:
        return Odometry(self.t, self.pose, *self.cmd)

    def drive(self, v_mps: float, w_radps: float) -> None:
        self.cmd = (float(v_mps), float(w_radps))

    def ground_truth_pose(self) -> Pose2D | None:
        return self.pose

    def tilt_rad(self) -> float:
        return self.tilt

    def _command_tilt(self, tilt_rad: float) -> None:
        self.tilt_cmd = float(tilt_rad)

    def lift_m(self) -> float:
        return self.lift

    def _command_lift(self, lift_m: float) -> None:
        self.lift_cmd = float(lift_m)

    def capture_image(self) -> tuple[np.ndarray, CameraIntrinsics] | None:
        """With a head: a 2x frame whose every pixel's blue channel is the tilt in centi-rad."""
        if self.spec.tilt_head is None:
            return None
        K = self.intrinsics
        big = CameraIntrinsics.from_hfov(2 * K.width, 2 * K.height, math.radians(60.0))
        rgb = np.zeros((big.height, big.width, 3), np.uint8)
        rgb[..., 2] = int(round(100 * self.tilt)) % 256
        return rgb, big

    def capture_depth(self) -> tuple[np.ndarray, CameraIntrinsics] | None:
        """With a head: a half-size depth image whose every pixel is 1 m plus the tilt (rad)."""
        if self.spec.tilt_head is None:
            return None
        K = self.intrinsics
        half = CameraIntrinsics.from_hfov(K.width // 2, K.height // 2, math.radians(60.0))
        return np.full((half.height, half.width), 1.0 + self.tilt, np.float32), half


@dataclass
class CmdRecord:
    """One received ``/cmd_vel``: wall arrival time, forward and yaw speed, header frame id."""

    wall: float
    v: float
    w: float
    frame_id: str | None


class TopicProbe:
    """The robot's side of the topics, in its own context: publish sensors, record commands."""

    def __init__(
        self,
        domain_id: int,
        twist_stamped: bool = True,
        width: int = 64,
        height: int = 48,
        name: str = "probe",
        cmd_vel_topic: str = "/cmd_vel",
    ) -> None:
        keep_dds_local()
        import rclpy
        from geometry_msgs.msg import Twist, TwistStamped
        from nav_msgs.msg import Odometry as OdometryMsg
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import CameraInfo, Image

        self.K = CameraIntrinsics.from_hfov(width, height, math.radians(60.0))
        self.context = Context()
        rclpy.init(context=self.context, domain_id=check_domain_id(domain_id))
        self.node = rclpy.create_node(name, context=self.context)
        ns = "/camera/camera"
        self.pub_color = self.node.create_publisher(
            Image, f"{ns}/color/image_raw", qos_profile_sensor_data
        )
        self.pub_depth = self.node.create_publisher(
            Image, f"{ns}/aligned_depth_to_color/image_raw", qos_profile_sensor_data
        )
        self.pub_info = self.node.create_publisher(CameraInfo, f"{ns}/color/camera_info", 10)
        self.pub_odom = self.node.create_publisher(OdometryMsg, "/odom", 10)
        self.cmds: list[CmdRecord] = []
        self.received: dict[str, list[Any]] = {}
        self._lock = threading.Lock()
        self.node.create_subscription(
            TwistStamped if twist_stamped else Twist, cmd_vel_topic, self._on_cmd, 50
        )
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self._executor.spin_once(timeout_sec=0.02)
            except Exception:
                if self._stop.is_set():
                    return
                raise

    def _on_cmd(self, msg: Any) -> None:
        twist = getattr(msg, "twist", msg)
        header = getattr(msg, "header", None)
        rec = CmdRecord(
            time.time(), twist.linear.x, twist.angular.z, header.frame_id if header else None
        )
        with self._lock:
            self.cmds.append(rec)

    def listen(self, msg_type: Any, topic: str, qos: Any = 10) -> None:
        """Record every message on ``topic`` into ``received[topic]``."""
        self.received[topic] = []

        def cb(msg: Any) -> None:
            with self._lock:
                self.received[topic].append(msg)

        self.node.create_subscription(msg_type, topic, cb, qos)

    def commands(self) -> list[CmdRecord]:
        with self._lock:
            return list(self.cmds)

    def publish_sensors(
        self,
        t: float,
        rgb: np.ndarray | None = None,
        depth_mm: np.ndarray | None = None,
        camera: bool = True,
        odom: bool = True,
        depth_stamp_offset_s: float = 0.0,
    ) -> None:
        """camera_info + colour + depth (stamped ``t``) and odometry at the origin."""
        from robots.ros2.convert import (
            depth_to_image,
            intrinsics_to_camera_info,
            odometry_to_msg,
            rgb_to_image,
            s_to_stamp,
        )

        K = self.K
        stamp = s_to_stamp(t)
        if camera:
            if rgb is None:
                rgb = np.full((K.height, K.width, 3), 100, np.uint8)
            depth_m = (
                np.full((K.height, K.width), 1.5, np.float32)
                if depth_mm is None
                else depth_mm.astype(np.float32) / 1000.0
            )
            frame = "camera_color_optical_frame"
            self.pub_info.publish(intrinsics_to_camera_info(K, stamp, frame))
            self.pub_color.publish(rgb_to_image(rgb, stamp, frame))
            dstamp = s_to_stamp(t + depth_stamp_offset_s)
            self.pub_depth.publish(depth_to_image(depth_m, dstamp, frame))
        if odom:
            self.pub_odom.publish(
                odometry_to_msg(Odometry(t, Pose2D(0.0, 0.0, 0.0), 0.0, 0.0), stamp)
            )

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
        if self.context.ok():
            self.context.shutdown()


def wait_until(predicate: Any, timeout_s: float, period_s: float = 0.005) -> bool:
    """Poll ``predicate`` until it holds or ``timeout_s`` passes; returns whether it held."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period_s)
    return bool(predicate())


def stop_process(proc: subprocess.Popen, timeout_s: float = 20.0) -> int:
    """SIGINT ``proc`` if it still runs (a node then stops the robot and writes its outputs), wait
    up to ``timeout_s``, kill it after that; returns its exit status."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)
