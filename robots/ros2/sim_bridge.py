"""The simulator as a stand-in TurtleBot3 + RealSense over DDS (``bridge-inspect ros sim``).

``SimBridge`` steps any ``Robot`` (normally ``sim.robot.SimRobot``) on its own clock and publishes
what the TurtleBot3 bringup and ``realsense2_camera`` publish, with the same names, types,
encodings and frame ids, plus ``/clock`` so that ``use_sim_time`` nodes follow the simulator:

| topic | type | frame |
|---|---|---|
| ``/camera/camera/color/image_raw`` | Image ``rgb8`` | ``camera_color_optical_frame`` |
| ``/camera/camera/color/camera_info`` | CameraInfo | ``camera_color_optical_frame`` |
| ``/camera/camera/aligned_depth_to_color/image_raw`` | Image ``16UC1`` mm | ``camera_color_optical_frame`` |
| ``/camera/camera/aligned_depth_to_color/camera_info`` | CameraInfo | ``camera_color_optical_frame`` |
| ``/odom`` | Odometry | ``odom`` → ``base_footprint`` |
| ``/joint_states`` | JointState (wheel angles; the tilt head's angle and the camera lift's position when it has them) | ``base_link`` |
| ``/imu`` | Imu (yaw, yaw rate) | ``imu_link`` |
| ``/tf`` | odom → base_footprint (only where ``tf2_msgs`` is importable) | |
| ``/tf_static`` | base_footprint → camera_color_optical_frame (the camera mount; same) | |
| ``/clock`` | rosgraph_msgs/Clock | |
| ``/camera/camera/semantic/image_raw`` | Image ``mono8`` ground-truth labels (sim only) | ``camera_color_optical_frame`` |
| ``/camera/inspection/image_raw`` + ``camera_info`` | the full-resolution colour stream, every ``capture_period_s`` (off by default) | ``camera_color_optical_frame`` |
| ``/camera/inspection/depth/image_rect_raw`` + ``camera_info`` | the inspection camera's depth aligned to its colour, with each capture where the robot gives one | ``camera_color_optical_frame`` |

With a camera tilt head (``model: burger_tilt``, or ``robot.sim.tilt_head``) it also obeys
``/tilt_controller/commands`` (``std_msgs/Float64MultiArray``, one angle in rad, as ros2_control's
forward position controller takes it), moves the head at its speed limit, reports the measured
angle in ``/joint_states`` under the head's joint name, and sends the camera mount on ``/tf`` at
the measured tilt (on ``/tf_static`` only when there is no head).

It obeys ``/cmd_vel`` (``TwistStamped``, or ``Twist`` with ``twist_stamped=False``) and, like the
TurtleBot3 node, holds the last command until the next one (``cmd_timeout_s`` > 0 adds a base
timeout). Images go out with sensor-data QoS as the RealSense driver sends them. Standard ROS
arguments (``BridgeConfig.ros_args``: ``-r /cmd_vel:=/robot/cmd_vel`` ...) apply to its node.
"""

from __future__ import annotations

import collections
import json
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from robots.port import Robot
from robots.ros2 import check_domain_id, keep_dds_local

LABELS_TOPIC = "/camera/camera/semantic/image_raw"
"""Ground-truth Tokaido label image, only in simulation (for ``--segmenter oracle``)."""


@dataclass(frozen=True)
class BridgeConfig:
    """How the bridge paces the simulator and what it publishes."""

    step_s: float = 1.0 / 30.0
    """Simulator step per loop (odometry, joint states, /clock go out every step)."""
    rtf: float = 1.0
    """Real-time factor to hold (1 = real time; 0 = as fast as the simulator runs)."""
    twist_stamped: bool = True
    """Subscribe ``/cmd_vel`` as ``TwistStamped`` (Jazzy TurtleBot3); False for ``Twist``."""
    cmd_timeout_s: float = 0.0
    """Zero the wheels when no command came for this long; 0 holds the last one (TurtleBot3)."""
    color_encoding: str = "rgb8"
    """``rgb8`` (RealSense default) or ``bgr8``."""
    camera_frame: str = "camera_color_optical_frame"
    duration_s: float | None = None
    """Stop after this much simulated time (None = until interrupted)."""
    domain_id: int | None = None
    node_name: str = "turtlebot3_sim"
    ros_args: tuple[str, ...] = ()
    """Standard ROS arguments for the node (remaps, ``-p``), without ``--ros-args``."""
    base_frame: str = "base_footprint"
    tilt_command_topic: str = "/tilt_controller/commands"
    """Position command of the tilt head (used when the robot has one)."""
    lift_command_topic: str = "/lift_controller/commands"
    """Position command of the camera lift (used when the robot has one)."""
    capture_period_s: float = 0.0
    """Publish the full-resolution inspection stream (``Robot.capture_image``) this often in
    simulated time; 0: not at all (a 1920x1080 render costs several perception frames)."""
    capture_topic: str = "/camera/inspection/image_raw"
    """Topic of the inspection stream; its ``CameraInfo`` goes to the sibling ``camera_info``."""
    capture_depth_topic: str = "/camera/inspection/depth/image_rect_raw"
    """Depth of the inspection camera aligned to its colour (``Robot.capture_depth``, published
    with each capture where the robot gives one, in 16UC1 millimetres); its ``CameraInfo`` goes
    to the sibling ``camera_info``."""


class SimBridge:
    """Publishes a simulated robot as ROS topics and applies ``/cmd_vel`` to it."""

    def __init__(self, robot: Robot, config: BridgeConfig | None = None) -> None:
        self.robot = robot
        self.config = config or BridgeConfig()
        self._node: Any = None
        self._context: Any = None
        self._stop = threading.Event()
        self._last_cmd_sim = 0.0
        self._wheel_rad = [0.0, 0.0]
        self.counts = {
            "frames": 0,
            "odom": 0,
            "cmd_vel": 0,
            "clock": 0,
            "tilt": 0,
            "lift": 0,
            "captures": 0,
        }
        self._next_capture_s = 0.0
        self.cmd_tail: collections.deque[list[float | None]] = collections.deque(maxlen=200)
        """``[wall time.time(), v, w, header stamp (s) or None, sim time]`` of the last commands
        received (summary ``cmd_tail``)."""
        self.trail_world: list[list[float]] = []
        self.has_tf = False
        self._cmd_topic = "/cmd_vel"
        self.wall0 = time.monotonic()
        """When ``run()`` started (monotonic clock)."""

    def setup(self) -> None:
        """Create the node and its publishers; the robot must already be set up."""
        keep_dds_local()
        import rclpy
        from geometry_msgs.msg import Twist, TwistStamped
        from nav_msgs.msg import Odometry as OdometryMsg
        from rclpy.context import Context
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, Image, Imu, JointState

        from robots.ros2.params import init_context

        self._context = Context()
        init_context(self._context, self.config.ros_args, check_domain_id(self.config.domain_id))
        node = rclpy.create_node(self.config.node_name, context=self._context)
        self._node = node
        ns = "/camera/camera"
        self._pub = {
            "color": node.create_publisher(Image, f"{ns}/color/image_raw", qos_profile_sensor_data),
            "color_info": node.create_publisher(CameraInfo, f"{ns}/color/camera_info", 10),
            "depth": node.create_publisher(
                Image, f"{ns}/aligned_depth_to_color/image_raw", qos_profile_sensor_data
            ),
            "depth_info": node.create_publisher(
                CameraInfo, f"{ns}/aligned_depth_to_color/camera_info", 10
            ),
            "odom": node.create_publisher(OdometryMsg, "/odom", 10),
            "joints": node.create_publisher(JointState, "/joint_states", 10),
            "imu": node.create_publisher(Imu, "/imu", 10),
            "clock": node.create_publisher(Clock, "/clock", 10),
            "labels": node.create_publisher(Image, LABELS_TOPIC, qos_profile_sensor_data),
        }
        try:  # not among the pip wheels; present with a sourced system Jazzy
            from tf2_msgs.msg import TFMessage

            self._pub["tf"] = node.create_publisher(TFMessage, "/tf", 10)
            self.has_tf = True
            if self.robot.spec.tilt_head is None:
                self._publish_camera_mount(node, TFMessage)
        except ImportError:
            node.get_logger().info("tf2_msgs not importable: /tf is not published")
        twist_type = TwistStamped if self.config.twist_stamped else Twist
        sub = node.create_subscription(twist_type, "/cmd_vel", self._on_cmd, 10)
        self._cmd_topic = sub.topic_name
        from std_msgs.msg import Float64MultiArray

        for joint, present, topic, command in (
            (
                "tilt",
                self.robot.spec.tilt_head,
                self.config.tilt_command_topic,
                self.robot.set_tilt,
            ),
            ("lift", self.robot.spec.lift, self.config.lift_command_topic, self.robot.set_lift),
        ):
            if present is not None:
                on_msg = partial(self._on_position, joint, command)
                node.create_subscription(Float64MultiArray, topic, on_msg, 10)
        if self.config.capture_period_s > 0:
            base = self.config.capture_topic.rsplit("/", 1)[0]
            self._pub["capture"] = node.create_publisher(
                Image, self.config.capture_topic, qos_profile_sensor_data
            )
            self._pub["capture_info"] = node.create_publisher(CameraInfo, f"{base}/camera_info", 10)
            depth_base = self.config.capture_depth_topic.rsplit("/", 1)[0]
            self._pub["capture_depth"] = node.create_publisher(
                Image, self.config.capture_depth_topic, qos_profile_sensor_data
            )
            self._pub["capture_depth_info"] = node.create_publisher(
                CameraInfo, f"{depth_base}/camera_info", 10
            )

    def _publish_camera_mount(self, node: Any, tf_type: Any) -> None:
        """The camera mount on ``/tf_static`` (latched, as a static broadcaster sends it)."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from robots.ros2.convert import s_to_stamp
        from robots.ros2.tf import TF_STATIC_TOPIC, matrix_to_transform

        qos = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        pub = node.create_publisher(tf_type, TF_STATIC_TOPIC, qos)
        T = self.robot.T_base_cam
        tf = matrix_to_transform(
            self.config.base_frame, self.config.camera_frame, T, s_to_stamp(0.0)
        )
        pub.publish(tf_type(transforms=[tf]))
        self._pub["tf_static"] = pub

    def _on_cmd(self, msg: Any) -> None:
        from robots.ros2.convert import stamp_to_s

        twist = getattr(msg, "twist", msg)
        v, w = float(twist.linear.x), float(twist.angular.z)
        self.robot.drive(v, w)
        self._last_cmd_sim = self.robot.now()
        self.counts["cmd_vel"] += 1
        header = getattr(msg, "header", None)
        sent = stamp_to_s(header.stamp) if header is not None else None
        self.cmd_tail.append([round(time.time(), 4), v, w, sent, round(self.robot.now(), 4)])

    def _on_position(self, joint: str, command: Callable[[float], None], msg: Any) -> None:
        """A forward-position-controller command for ``joint`` (``tilt``: one angle in rad;
        ``lift``: one position in m), passed to ``command``. Outside the joint's limits it is
        refused with a warning (ros2_control's limits would clamp; the mission plans within
        them, so a command outside is a bug worth seeing)."""
        if len(msg.data) != 1:
            self._node.get_logger().warning(f"{joint} command with {len(msg.data)} values, not 1")
            return
        try:
            command(float(msg.data[0]))
        except ValueError as e:
            self._node.get_logger().warning(str(e))
            return
        self.counts[joint] += 1

    def stop(self) -> None:
        """Ask ``run()`` to return after the current step (thread-safe)."""
        self._stop.set()

    def run(self) -> dict[str, Any]:
        """Step and publish until ``duration_s``, ``stop()`` or Ctrl-C; returns a summary."""
        if self._node is None:
            self.setup()
        cfg = self.config
        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor(context=self._context)
        executor.add_node(self._node)
        self.wall0 = wall0 = time.monotonic()
        sim0 = self.robot.now()
        self.publish_state()
        try:
            while not self._stop.is_set():
                self._drain(executor)
                if (
                    cfg.cmd_timeout_s > 0
                    and self.robot.now() - self._last_cmd_sim > cfg.cmd_timeout_s
                ):
                    self.robot.drive(0.0, 0.0)
                self.robot.step(cfg.step_s)
                self.publish_state()
                sim = self.robot.now() - sim0
                if cfg.duration_s is not None and sim >= cfg.duration_s:
                    break
                if cfg.rtf > 0:  # hold the real-time factor, serving callbacks while waiting
                    ahead = sim / cfg.rtf - (time.monotonic() - wall0)
                    while ahead > 0 and not self._stop.is_set():
                        executor.spin_once(timeout_sec=min(ahead, 0.01))
                        self._drain(executor)
                        ahead = sim / cfg.rtf - (time.monotonic() - wall0)
        finally:
            self.robot.stop()
            executor.shutdown(timeout_sec=0.5)
        return self.summary(time.monotonic() - wall0)

    def _drain(self, executor: Any, limit: int = 200) -> None:
        """Handle every command waiting, not one per step: when the simulator is slower than the
        commands come (CPU-bound), one per step builds a queue and the robot obeys seconds late."""
        for _ in range(limit):
            n = self.counts["cmd_vel"]
            executor.spin_once(timeout_sec=0.0)
            if self.counts["cmd_vel"] == n:
                return

    def publish_state(self) -> None:
        """One simulator step's worth of messages: clock, odom, joints, imu, tf, and a new frame."""
        from rosgraph_msgs.msg import Clock

        from robots.ros2.convert import s_to_stamp

        t = self.robot.now()
        stamp = s_to_stamp(t)
        self._pub["clock"].publish(Clock(clock=stamp))
        self.counts["clock"] += 1
        odom = self.robot.get_odometry()
        self._publish_base(odom, stamp)
        gt = self.robot.ground_truth_pose()
        if gt is not None:
            self.trail_world.append([round(t, 3), *(round(v, 4) for v in gt.as_list())])
        frame = self.robot.get_frame()
        if frame is not None:
            self.publish_frame(frame)
        if "capture" in self._pub and t >= self._next_capture_s:
            self._next_capture_s = t + self.config.capture_period_s
            self.publish_capture(stamp)

    def _publish_base(self, odom: Any, stamp: Any) -> None:
        from sensor_msgs.msg import Imu, JointState

        from robots.ros2.convert import odometry_to_msg, yaw_to_quat

        self._pub["odom"].publish(odometry_to_msg(odom, stamp))
        self.counts["odom"] += 1
        spec = self.robot.spec
        dt = self.config.step_s
        half = 0.5 * spec.wheel_separation_m * odom.w_radps
        for i, v_wheel in enumerate((odom.v_mps - half, odom.v_mps + half)):
            self._wheel_rad[i] += v_wheel * dt / spec.wheel_radius_m
        js = JointState()
        js.header.stamp, js.header.frame_id = stamp, "base_link"
        js.name = ["wheel_left_joint", "wheel_right_joint"]
        js.position = [float(a) for a in self._wheel_rad]
        js.velocity = [float((odom.v_mps + s * half) / spec.wheel_radius_m) for s in (-1, 1)]
        if spec.tilt_head is not None:
            js.name.append(spec.tilt_head.joint_name)
            js.position.append(float(self.robot.tilt_rad()))
            js.velocity.append(0.0)
        lift = spec.lift
        if lift is not None:
            js.name.append(lift.joint_name)
            js.position.append(float(self.robot.lift_m()))
            js.velocity.append(0.0)
        self._pub["joints"].publish(js)
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, "imu_link"
        imu.orientation = yaw_to_quat(odom.pose.yaw)
        imu.angular_velocity.z = float(odom.w_radps)
        self._pub["imu"].publish(imu)
        if self.has_tf:
            from geometry_msgs.msg import TransformStamped
            from tf2_msgs.msg import TFMessage

            tf = TransformStamped()
            tf.header.stamp, tf.header.frame_id = stamp, "odom"
            tf.child_frame_id = self.config.base_frame
            tf.transform.translation.x = float(odom.pose.x)
            tf.transform.translation.y = float(odom.pose.y)
            tf.transform.rotation = yaw_to_quat(odom.pose.yaw)
            transforms = [tf]
            if spec.tilt_head is not None:  # the camera follows the measured tilt
                from robots.ros2.tf import matrix_to_transform

                T = self.robot.T_base_cam_at(self.robot.tilt_rad())
                cfg = self.config
                transforms.append(matrix_to_transform(cfg.base_frame, cfg.camera_frame, T, stamp))
            self._pub["tf"].publish(TFMessage(transforms=transforms))

    def publish_frame(self, frame: Any) -> None:
        """A colour + aligned depth pair with their camera_info, stamped with the frame's time."""
        from robots.ros2.convert import (
            depth_to_image,
            intrinsics_to_camera_info,
            labels_to_image,
            rgb_to_image,
            s_to_stamp,
        )

        stamp = s_to_stamp(frame.t)
        cam = self.config.camera_frame
        info = intrinsics_to_camera_info(frame.intrinsics, stamp, cam)
        self._pub["color_info"].publish(info)
        self._pub["depth_info"].publish(info)
        if frame.gt_labels is not None:  # before colour: a frame is complete with its colour
            self._pub["labels"].publish(labels_to_image(frame.gt_labels, stamp, cam))
        self._pub["depth"].publish(depth_to_image(frame.depth_m, stamp, cam))
        self._pub["color"].publish(rgb_to_image(frame.rgb, stamp, cam, self.config.color_encoding))
        self.counts["frames"] += 1

    def publish_capture(self, stamp: Any) -> None:
        """One image of the full-resolution inspection stream with its camera_info, and the
        inspection camera's depth with its own where the robot gives one."""
        from robots.ros2.convert import depth_to_image, intrinsics_to_camera_info, rgb_to_image

        got = self.robot.capture_image()
        if got is None:
            return
        rgb, K = got
        cam = self.config.camera_frame
        self._pub["capture_info"].publish(intrinsics_to_camera_info(K, stamp, cam))
        depth = self.robot.capture_depth()
        if depth is not None:  # before colour: a capture is complete with its colour
            self._pub["capture_depth_info"].publish(intrinsics_to_camera_info(depth[1], stamp, cam))
            self._pub["capture_depth"].publish(depth_to_image(depth[0], stamp, cam))
        self._pub["capture"].publish(rgb_to_image(rgb, stamp, cam, self.config.color_encoding))
        self.counts["captures"] += 1

    def summary(self, wall_s: float) -> dict[str, Any]:
        """What happened in the simulator (ground truth: only evaluation may read it)."""
        return {
            "sim_time_s": round(self.robot.now(), 3),
            "wall_time_s": round(wall_s, 3),
            "collisions": int(self.robot.collisions()),
            "counts": dict(self.counts),
            "tf_published": self.has_tf,
            "cmd_tail": list(self.cmd_tail),
            "cmd_vel_topic": self._cmd_topic,
            "trail_world": self.trail_world,
        }

    def close(self) -> None:
        """Zero the wheels, destroy the node and shut the context down. Idempotent."""
        self.robot.stop()
        if self._node is not None:
            self._node.destroy_node()
            self._node = None
        if self._context is not None and self._context.ok():
            self._context.shutdown()


def run_bridge(
    robot: Robot, config: BridgeConfig, out_dir: str | Path | None = None
) -> dict[str, Any]:
    """Set up ``robot``, bridge it until done or interrupted, write ``bridge_summary.json``."""
    bridge = SimBridge(robot, config)
    interrupted = False
    prev = None
    if threading.current_thread() is threading.main_thread():
        prev = signal.signal(signal.SIGTERM, lambda s, f: bridge.stop())
    summary: dict[str, Any] = {}
    try:
        robot.setup()
        bridge.setup()
        summary = bridge.run()
    except KeyboardInterrupt:
        interrupted = True
        summary = bridge.summary(time.monotonic() - bridge.wall0)
    finally:
        bridge.close()
        robot.close()
        if prev is not None:
            signal.signal(signal.SIGTERM, prev)
    summary["outcome"] = "interrupted" if interrupted else "done"
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / "bridge_summary.json.tmp"
        tmp.write_text(json.dumps(summary))
        os.replace(tmp, out / "bridge_summary.json")
    return summary
