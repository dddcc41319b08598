"""``Ros2Robot``: the ``Robot`` port over ROS 2 Jazzy (TurtleBot3 bringup + realsense2_camera).

Subscribes the RealSense colour, aligned depth and camera_info topics and ``/odom``; publishes
``/cmd_vel`` (``TwistStamped`` by default, plain ``Twist`` with ``twist_stamped=False``) and the
executive's ``/inspection/*`` outputs. Every scalar setting of ``Ros2Config`` and the camera mount
(``camera_mount.x_m`` ...) is a ROS parameter of the node, set by ``-p`` / ``--params-file`` in
``Ros2Config.ros_args`` (remaps too); with ``tf2_msgs`` importable the mount may come from
``/tf_static`` instead (``camera_mount_source``). The executor spins in a background thread, so data keeps
arriving while the mission computes; a separate watchdog thread, on the wall clock, sends zero
twist when camera or odometry data are older than ``watchdog_timeout_s`` and keeps drive commands
at zero until data are fresh again. ``close()``, an atexit hook and SIGTERM (turned into
``KeyboardInterrupt`` when nobody else handles it) all end in a zero twist that is waited for.
"""

from __future__ import annotations

import atexit
import dataclasses
import math
import signal
import threading
import time
import weakref
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame
from robots.port import Odometry, Pose2D, Robot
from robots.ros2 import check_domain_id, keep_dds_local
from robots.ros2.frames import FrameAssembler
from robots.spec import TurtleBot3Spec


class Ros2SetupError(ValueError):
    """The robot's topics did not appear in time (a one-line message naming the missing topics)."""


@dataclass(frozen=True)
class Ros2Config:
    """Topic names and timing of the ROS 2 driver; defaults match TurtleBot3 + RealSense on Jazzy."""

    color_topic: str = "/camera/camera/color/image_raw"
    """Colour image (``rgb8`` or ``bgr8``), realsense2_camera's name."""
    depth_topic: str = "/camera/camera/aligned_depth_to_color/image_raw"
    """Depth registered to the colour image, ``16UC1`` millimetres (``32FC1`` metres accepted)."""
    camera_info_topic: str = "/camera/camera/color/camera_info"
    """Intrinsics of the colour image (the aligned depth shares them)."""
    odom_topic: str = "/odom"
    """``nav_msgs/Odometry`` of the base (odom -> base_footprint)."""
    labels_topic: str | None = None
    """Ground-truth label image (``mono8`` Tokaido ids) that only the simulator bridge publishes
    (``robots.ros2.sim_bridge.LABELS_TOPIC``); when set, a frame also waits for its labels and
    carries them as ``gt_labels`` (for the oracle segmenter; never on a real robot)."""
    cmd_vel_topic: str = "/cmd_vel"
    """Velocity commands to the base (the stop guard watches the same topic)."""
    twist_stamped: bool = True
    """Publish ``geometry_msgs/TwistStamped`` (Jazzy TurtleBot3 default); False for ``Twist``."""
    base_frame: str = "base_footprint"
    """``frame_id`` of the stamped twist; the robot's frame in ``/tf_static`` lookups."""
    map_frame: str = "map"
    """Frame of ``/inspection/map`` and ``/inspection/path`` (the SLAM map frame)."""
    odom_frame: str = "odom"
    """Frame of ``/odom``'s poses: the child of the published map -> odom transform."""
    camera_frame: str = "camera_color_optical_frame"
    """The colour camera's optical frame: ``frame_id`` of the captured images, and the frame
    looked up in ``/tf_static`` for the camera mount."""
    camera_mount_source: str = "auto"
    """``parameters`` (``camera_mount.*``), ``tf_static`` (base_frame -> camera_frame from
    ``/tf_static``, an error when absent) or ``auto`` (``/tf_static`` when it has the chain by
    the end of setup, else the parameters)."""
    watchdog_timeout_s: float = 0.5
    """Zero twist when camera or odometry data are older than this (wall clock)."""
    command_timeout_s: float | None = 3.0
    """Zero twist when the mission sent a non-zero command and then none for this long (wall
    clock): the executive hung. None or <= 0 disables it."""
    watchdog_period_s: float = 0.02
    """How often the watchdog looks."""
    pair_tolerance_s: float = 0.015
    """Colour and depth with stamps closer than this form one frame (RealSense aligned depth
    carries the colour stamp, so 0 in practice)."""
    use_sim_time: bool | None = None
    """Follow ``/clock``; None = on if someone publishes ``/clock`` when the robot connects."""
    setup_timeout_s: float = 15.0
    """How long ``setup()`` waits for camera_info, the first frame and odometry."""
    step_timeout_factor: float = 20.0
    """``step(dt)`` returns after ``dt * factor + 1 s`` of wall time even if the clock stalls."""
    domain_id: int | None = None
    """ROS domain id of this node (None = ``ROS_DOMAIN_ID`` from the environment, else 0)."""
    node_name: str = "bridge_inspector"
    tilt_command_topic: str = "/tilt_controller/commands"
    """Position command of the camera tilt head (``std_msgs/Float64MultiArray``, one angle in
    rad: ros2_control's forward position controller); used when the spec has a tilt head
    (``model: burger_tilt``)."""
    lift_command_topic: str = "/lift_controller/commands"
    """Position command of the camera lift (``std_msgs/Float64MultiArray``, one position in m:
    a second forward position controller); used when the spec has a lift."""
    joint_states_topic: str = "/joint_states"
    """``sensor_msgs/JointState`` with the tilt head's measured angle (its ``joint_name``)."""
    capture_topic: str | None = None
    """Full-resolution colour image of the inspection stream (e.g. realsense2_camera's
    ``color/image_raw`` of a 1920x1080 profile on a second camera node); None: captures store
    the perception frame."""
    capture_info_topic: str | None = None
    """``CameraInfo`` of ``capture_topic`` (needed with it)."""
    capture_depth_topic: str | None = None
    """Depth of the inspection camera aligned to its colour (realsense2_camera's
    ``aligned_depth_to_color/image_raw`` on the mast's camera node; 16UC1 mm or 32FC1 m): what
    a mast looks up at the faces' top with (``Robot.capture_depth``); None: no such depth."""
    capture_depth_info_topic: str | None = None
    """``CameraInfo`` of ``capture_depth_topic`` (needed with it)."""
    spec: TurtleBot3Spec = field(default_factory=TurtleBot3Spec.burger)
    ros_args: tuple[str, ...] = ()
    """Standard ROS arguments for the node (``-r``, ``-p``, ``--params-file``), without the
    leading ``--ros-args``."""

    def check(self) -> None:
        """One-line ``ValueError`` for settings no robot can run with (after parameters)."""
        for name in ("watchdog_timeout_s", "watchdog_period_s", "setup_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} {getattr(self, name)}: must be > 0")
        if not self.pair_tolerance_s >= 0:
            raise ValueError(f"pair_tolerance_s {self.pair_tolerance_s}: must be >= 0")
        if self.camera_mount_source not in MOUNT_SOURCES:
            raise ValueError(
                f"camera_mount_source {self.camera_mount_source!r}: expected "
                + ", ".join(MOUNT_SOURCES)
            )


MOUNT_SOURCES = ("auto", "parameters", "tf_static")
NOT_PARAMETERS = ("use_sim_time", "domain_id", "node_name")
"""``Ros2Config`` fields that are not node parameters (``use_sim_time`` is ROS's own)."""


class _Odom:
    """The latest odometry and its wall-clock arrival (thread-safe)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.odom: Odometry | None = None
        self.rx = -math.inf


_LIVE: weakref.WeakSet[Ros2Robot] = weakref.WeakSet()


def _stop_all_at_exit() -> None:
    for robot in list(_LIVE):
        robot.close()


atexit.register(_stop_all_at_exit)


class Ros2Robot(Robot):
    """A TurtleBot3 with a RealSense, reached over ROS 2. ``__init__`` touches no middleware."""

    def __init__(self, config: Ros2Config | None = None) -> None:
        self.config = config or Ros2Config()
        self.spec = self.config.spec
        self.intrinsics = CameraIntrinsics.from_hfov(640, 480, math.radians(69.0))
        """RealSense D435 colour defaults until camera_info arrives (``setup`` waits for it)."""
        self._frames = FrameAssembler(self.config.pair_tolerance_s, bool(self.config.labels_topic))
        self._odom = _Odom()
        self._cmd = (0.0, 0.0)
        self._tripped = True
        self._last_zero_wall = -math.inf
        self._last_drive_wall = math.inf
        self.watchdog_trips = 0
        """How many times the watchdog stopped the robot for stale data."""
        self.command_timeouts = 0
        """How many times it stopped the robot because ``drive()`` calls stopped coming."""
        self.cmd_sent: list[tuple[float, float, float]] = []
        """(wall time, v, w) of the last published commands (bounded), for latency checks."""
        self._closed = False
        self.clock_offset_s = 0.0
        self._final_now = 0.0
        """Subtracted from ROS time in ``now()`` and stamps: the wall time at ``setup()`` (so a
        mission's clock starts near 0 as in sim), or 0 under ``use_sim_time``."""
        self._node: Any = None
        self._context: Any = None
        self._executor: Any = None
        self._threads: list[threading.Thread] = []
        self._stop_evt = threading.Event()
        self._pub_lock = threading.Lock()
        self.inspection: Any = None
        """``robots.ros2.inspection.InspectionPublisher`` once set up."""
        self._tf_static: Any = None
        self.mount_source = "parameters"
        """Where the camera mount came from: ``parameters`` or ``tf_static``."""
        self._odom_given: Odometry | None = None
        self._tilt: float | None = None
        """Measured tilt head angle from ``/joint_states`` (None before the first message)."""
        self._tilt_pub: Any = None
        self._lift: float | None = None
        """Measured camera lift position from ``/joint_states`` (None before the first message)."""
        self._lift_pub: Any = None
        self._capture: tuple[Any, CameraIntrinsics | None] = (None, None)
        """(latest capture image message, intrinsics of the capture stream)."""
        self._capture_depth: tuple[Any, CameraIntrinsics | None] = (None, None)
        """(latest inspection depth message, its intrinsics)."""

    # --- connection ---------------------------------------------------------------------------
    def connect(self) -> None:
        """Create the node and read its parameters (no waiting for data; ``setup`` calls it).

        Afterwards ``config`` and ``spec`` hold what ``ros_args`` set, and ``declare_settings``
        can read further settings (the mission's) from the same node. Idempotent.
        """
        if self._node is not None:
            return
        keep_dds_local()
        import rclpy
        from geometry_msgs.msg import Twist, TwistStamped
        from rclpy.context import Context
        from rclpy.parameter import Parameter

        from robots.ros2.params import declare_config, init_context, parameter_fields

        cfg = self.config
        self._context = Context()
        # a private context: rclpy installs no signal handlers, several robots may coexist
        init_context(self._context, cfg.ros_args, check_domain_id(cfg.domain_id))
        overrides = []
        if cfg.use_sim_time:
            overrides.append(Parameter("use_sim_time", Parameter.Type.BOOL, True))
        try:
            node = rclpy.create_node(
                cfg.node_name, context=self._context, parameter_overrides=overrides
            )
            self._node = node
            names = parameter_fields(Ros2Config, exclude=NOT_PARAMETERS)
            cfg = declare_config(node, cfg, names)
            model = node.declare_parameter("model", cfg.spec.model).value
            spec = cfg.spec
            if model != spec.model:
                spec = dataclasses.replace(TurtleBot3Spec.by_name(str(model)), camera=spec.camera)
            mount = declare_config(node, spec.camera, prefix="camera_mount.")
            cfg = dataclasses.replace(cfg, spec=dataclasses.replace(spec, camera=mount))
            cfg.check()
        except BaseException:
            self._shutdown_node()
            raise
        self.config, self.spec = cfg, cfg.spec
        self._twist_type = TwistStamped if cfg.twist_stamped else Twist
        self._cmd_pub = node.create_publisher(self._twist_type, cfg.cmd_vel_topic, 10)
        if cfg.camera_mount_source != "parameters":
            from robots.ros2.tf import TfStaticListener

            self._tf_static = TfStaticListener(node)
            if not self._tf_static.available and cfg.camera_mount_source == "tf_static":
                self._shutdown_node()
                raise Ros2SetupError(
                    "camera_mount_source tf_static: tf2_msgs is not importable (source a ROS "
                    "install, or set the camera_mount.* parameters)"
                )

    @property
    def cmd_vel_topic(self) -> str:
        """The command topic after remaps and namespace (after ``connect``)."""
        return (
            str(self._cmd_pub.topic_name) if self._node is not None else self.config.cmd_vel_topic
        )

    def declare_parameter(self, name: str, default: Any, description: str = "") -> Any:
        """Declare a further parameter on the node (any type: ``dynamic_typing``) and return its
        value: ``default`` unless ``-p`` or a params file set it; None when unset, a list for
        an array. Needs ``connect()``."""
        from rcl_interfaces.msg import ParameterDescriptor

        if self._node is None:
            raise RuntimeError("Ros2Robot.declare_parameter() before connect()")
        descriptor = ParameterDescriptor(description=description, dynamic_typing=True)
        value = self._node.declare_parameter(name, default, descriptor).value
        return (
            list(value) if isinstance(value, (list, tuple)) or hasattr(value, "typecode") else value
        )

    def setup(self) -> None:
        """Connect, start spinning and wait (bounded) for camera_info, a frame and odom."""
        if self._executor is not None:
            return
        self.connect()
        from nav_msgs.msg import Odometry as OdometryMsg
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import CameraInfo, Image

        from robots.ros2.inspection import InspectionPublisher
        from robots.ros2.params import overridden

        cfg = self.config
        node = self._node
        self._frames = FrameAssembler(cfg.pair_tolerance_s, bool(cfg.labels_topic))
        sensor = qos_profile_sensor_data
        node.create_subscription(Image, cfg.color_topic, partial(self._on_image, "colour"), sensor)
        node.create_subscription(Image, cfg.depth_topic, partial(self._on_image, "depth"), sensor)
        node.create_subscription(CameraInfo, cfg.camera_info_topic, self._on_info, 10)
        if cfg.labels_topic:
            node.create_subscription(
                Image, cfg.labels_topic, partial(self._on_image, "labels"), sensor
            )
        node.create_subscription(OdometryMsg, cfg.odom_topic, self._on_odom, 20)
        if self.spec.tilt_head is not None or self.spec.lift is not None:
            from sensor_msgs.msg import JointState
            from std_msgs.msg import Float64MultiArray

            if self.spec.tilt_head is not None:
                self._tilt_pub = node.create_publisher(
                    Float64MultiArray, cfg.tilt_command_topic, 10
                )
            if self.spec.lift is not None:
                self._lift_pub = node.create_publisher(
                    Float64MultiArray, cfg.lift_command_topic, 10
                )
            node.create_subscription(JointState, cfg.joint_states_topic, self._on_joints, 20)
        if cfg.capture_topic:
            node.create_subscription(Image, cfg.capture_topic, self._on_capture, sensor)
            node.create_subscription(
                CameraInfo,
                cfg.capture_info_topic or cfg.camera_info_topic,
                self._on_capture_info,
                10,
            )
        if cfg.capture_depth_topic:
            node.create_subscription(Image, cfg.capture_depth_topic, self._on_capture_depth, sensor)
            node.create_subscription(
                CameraInfo,
                cfg.capture_depth_info_topic or cfg.capture_info_topic or cfg.camera_info_topic,
                self._on_capture_depth_info,
                10,
            )
        self.inspection = InspectionPublisher(
            node,
            cfg.map_frame,
            odom_frame=cfg.odom_frame,
            camera_frame=cfg.camera_frame,
            odometry=self.odometry_for_tf,
        )
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(node)
        self._start_thread(self._spin, "ros2-spin")
        self._start_thread(self._watchdog, "ros2-watchdog")
        _LIVE.add(self)
        self._install_sigterm()
        self._wait_for_data()
        self._mount_from_tf_static()
        if (
            cfg.use_sim_time is None
            and not overridden(node, "use_sim_time")
            and node.count_publishers("/clock") > 0
        ):
            node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
            self._wait(lambda: self.now() > 0.0, 2.0)
        if not node.get_parameter("use_sim_time").value:
            self.clock_offset_s = self._ros_now()

    def _mount_from_tf_static(self) -> None:
        """Take the camera mount from ``/tf_static`` (``camera_mount_source``)."""
        from robots.ros2.tf import rotation_angle_rad
        from robots.spec import CameraMount

        cfg = self.config
        listener = self._tf_static
        if listener is None or not listener.available:
            return
        T = listener.lookup(cfg.base_frame, cfg.camera_frame)
        if T is None and cfg.camera_mount_source == "tf_static":
            self._wait(lambda: listener.lookup(cfg.base_frame, cfg.camera_frame) is not None, 2.0)
            T = listener.lookup(cfg.base_frame, cfg.camera_frame)
            if T is None:
                self.close()
                raise Ros2SetupError(
                    f"no {cfg.base_frame} -> {cfg.camera_frame} chain on /tf_static "
                    "(camera_mount_source tf_static)"
                )
        if T is None:
            self.mount_source = "parameters"
            return
        mount = CameraMount.from_T_base_cam(T)
        dropped = rotation_angle_rad(mount.T_base_cam()[:3, :3].T @ T[:3, :3])
        if dropped > math.radians(1.0):
            self._node.get_logger().warn(
                f"/tf_static camera mount has {math.degrees(dropped):.1f} deg of roll/yaw that "
                "the mount model drops"
            )
        self.spec = dataclasses.replace(self.spec, camera=mount)
        self.config = dataclasses.replace(self.config, spec=self.spec)
        self.mount_source = "tf_static"

    def _start_thread(self, target: Any, name: str) -> None:
        th = threading.Thread(target=target, name=name, daemon=True)
        th.start()
        self._threads.append(th)

    def _spin(self) -> None:
        while not self._stop_evt.is_set():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us during close()
                if self._stop_evt.is_set():
                    return
                raise

    def _wait(self, predicate: Any, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(0.01)
        return bool(predicate())

    def _wait_for_data(self) -> None:
        cfg = self.config

        def ready() -> bool:
            return (
                self._frames.intrinsics is not None
                and self._odom.odom is not None
                and self._frames.pending()
            )

        if not self._wait(ready, cfg.setup_timeout_s):
            missing = [
                name
                for name, ok in (
                    (cfg.camera_info_topic, self._frames.intrinsics is not None),
                    (f"{cfg.color_topic} + {cfg.depth_topic}", self._frames.pending()),
                    (cfg.odom_topic, self._odom.odom is not None),
                )
                if not ok
            ]
            self.close()
            raise Ros2SetupError(
                f"no data on {', '.join(missing)} within {cfg.setup_timeout_s:g} s "
                "(robot or `bridge-inspect ros sim` running? same ROS_DOMAIN_ID?)"
            )

    def _install_sigterm(self) -> None:
        """SIGTERM → KeyboardInterrupt in the main thread, so every shutdown path runs close()."""
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return  # the application handles it already

        def on_term(signum: int, frame: Any) -> None:
            self.stop()
            raise KeyboardInterrupt("SIGTERM")

        signal.signal(signal.SIGTERM, on_term)

    # --- callbacks (executor thread) ----------------------------------------------------------
    def _on_info(self, msg: Any) -> None:
        from robots.ros2.convert import camera_info_to_intrinsics

        K = camera_info_to_intrinsics(msg, self.intrinsics.depth_scale)
        self._frames.set_intrinsics(K)
        self.intrinsics = K

    def _on_image(self, kind: str, msg: Any) -> None:
        rejected = self._frames.rejected
        self._frames.add(kind, msg)
        if self._frames.rejected != rejected:
            self._node.get_logger().warn(
                f"dropping frame: {self._frames.last_reject}", throttle_duration_sec=5.0
            )

    def _on_joints(self, msg: Any) -> None:
        names = list(msg.name)
        head, lift = self.spec.tilt_head, self.spec.lift
        if head is not None and head.joint_name in names:
            i = names.index(head.joint_name)
            if i < len(msg.position):
                self._tilt = float(msg.position[i])
        if lift is not None and lift.joint_name in names:
            i = names.index(lift.joint_name)
            if i < len(msg.position):
                self._lift = float(msg.position[i])

    def _on_capture(self, msg: Any) -> None:
        self._capture = (msg, self._capture[1])

    def _on_capture_info(self, msg: Any) -> None:
        from robots.ros2.convert import camera_info_to_intrinsics

        self._capture = (self._capture[0], camera_info_to_intrinsics(msg))

    def _on_capture_depth(self, msg: Any) -> None:
        self._capture_depth = (msg, self._capture_depth[1])

    def _on_capture_depth_info(self, msg: Any) -> None:
        from robots.ros2.convert import camera_info_to_intrinsics

        self._capture_depth = (self._capture_depth[0], camera_info_to_intrinsics(msg))

    def _on_odom(self, msg: Any) -> None:
        from robots.ros2.convert import odometry_from_msg

        odom = odometry_from_msg(msg)
        with self._odom.lock:
            self._odom.odom = odom
            self._odom.rx = time.monotonic()

    # --- watchdog (its own thread, wall clock) -------------------------------------------------
    def data_age_s(self) -> float:
        """Wall-clock age of the stalest of colour, depth and odometry (inf before any)."""
        now = time.monotonic()
        with self._odom.lock:
            odom_age = now - self._odom.rx
        return max(self._frames.camera_age_s(), odom_age)

    def _watchdog(self) -> None:
        period = self.config.watchdog_period_s
        hold = self.config.command_timeout_s
        if hold is not None and hold <= 0:
            hold = None
        while not self._stop_evt.wait(period):
            if (
                hold is not None
                and self._cmd != (0.0, 0.0)
                and time.monotonic() - self._last_drive_wall > hold
            ):
                self._cmd = (0.0, 0.0)  # the executive stopped commanding: do not coast on
                self.command_timeouts += 1
                self._publish(0.0, 0.0)
            stale = self.data_age_s() > self.config.watchdog_timeout_s
            if stale:
                first = not self._tripped
                self._tripped = True
                if first:
                    self.watchdog_trips += 1
                # zero at once when tripping, then twice a second while data stay away
                if first or time.monotonic() - self._last_zero_wall > 0.5:
                    self._publish(0.0, 0.0)
            elif self._tripped:
                self._tripped = False

    # --- the port -----------------------------------------------------------------------------
    def _ros_now(self) -> float:
        return self._node.get_clock().now().nanoseconds * 1e-9

    def now(self) -> float:
        """ROS time (sim time under ``use_sim_time``) minus ``clock_offset_s``; after ``close()``
        the last time seen."""
        if self._node is None:
            return self._final_now
        return self._ros_now() - self.clock_offset_s

    def step(self, dt_s: float) -> None:
        """Wait until ``dt_s`` has passed on the node clock (sim time under ``use_sim_time``)."""
        if self._node is None:
            raise RuntimeError("Ros2Robot.step() before setup()")
        target = self.now() + max(0.0, dt_s)
        deadline = time.monotonic() + dt_s * self.config.step_timeout_factor + 1.0
        while self.now() < target and time.monotonic() < deadline and not self._closed:
            time.sleep(min(0.002, max(dt_s, 0.0005)))

    def get_frame(self) -> RgbdFrame | None:
        frame = self._frames.take()
        if frame is None or self.clock_offset_s == 0.0:
            return frame
        return dataclasses.replace(frame, t=frame.t - self.clock_offset_s)

    def frame_receipt_wall(self, t: float) -> float | None:
        """Wall time (``time.time``) at which the frame ``get_frame()`` gave with time ``t`` was
        complete here."""
        return self._frames.receipt_wall(t + self.clock_offset_s)

    def tilt_rad(self) -> float:
        """The tilt head's angle from ``/joint_states`` (0 before the first message, and
        without a head)."""
        return 0.0 if self._tilt is None else self._tilt

    def _command_tilt(self, tilt_rad: float) -> None:
        if self._tilt_pub is None:
            raise ValueError("set_tilt before setup(): no tilt command publisher")
        from std_msgs.msg import Float64MultiArray

        with self._pub_lock:
            self._tilt_pub.publish(Float64MultiArray(data=[float(tilt_rad)]))

    def lift_m(self) -> float:
        """The camera lift's position from ``/joint_states`` (0 before the first message, and
        without a lift)."""
        return 0.0 if self._lift is None else self._lift

    def _command_lift(self, lift_m: float) -> None:
        if self._lift_pub is None:
            raise ValueError("set_lift before setup(): no lift command publisher")
        from std_msgs.msg import Float64MultiArray

        with self._pub_lock:
            self._lift_pub.publish(Float64MultiArray(data=[float(lift_m)]))

    def capture_image(self) -> tuple[np.ndarray, CameraIntrinsics] | None:
        """The latest image of ``capture_topic`` with its camera_info's intrinsics (None
        without the topic, or before both have arrived)."""
        msg, K = self._capture
        if msg is None or K is None:
            return None
        from robots.ros2.convert import image_to_rgb

        return image_to_rgb(msg), K

    def capture_depth(self) -> tuple[np.ndarray, CameraIntrinsics] | None:
        """The latest image of ``capture_depth_topic`` in metres with its camera_info's
        intrinsics (None without the topic, or before both have arrived)."""
        msg, K = self._capture_depth
        if msg is None or K is None:
            return None
        from robots.ros2.convert import image_to_depth_m

        return image_to_depth_m(msg), K

    def capture_intrinsics(self) -> CameraIntrinsics:
        K = self._capture[1]
        if K is not None:
            return K
        return (
            self.spec.inspection_camera.intrinsics()
            if self.config.capture_topic
            else self.intrinsics
        )

    def get_odometry(self) -> Odometry:
        with self._odom.lock:
            odom = self._odom.odom
        self._odom_given = odom
        if odom is None:
            return Odometry(self.now(), Pose2D(0.0, 0.0, 0.0), 0.0, 0.0)
        if self.clock_offset_s == 0.0:
            return odom
        return dataclasses.replace(odom, t=odom.t - self.clock_offset_s)

    def odometry_for_tf(self) -> Odometry | None:
        """The odometry (ROS time, odom frame) that ``get_odometry`` handed out last: the one
        the mission's current pose was computed with, so map -> odom pairs the two."""
        return self._odom_given

    def drive(self, v_mps: float, w_radps: float) -> None:
        """Clip to the robot's limits and publish; zero while the watchdog holds the robot."""
        s = self.spec
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            v_mps, w_radps = (
                0.0,
                0.0,
            )  # nan or inf is a broken command: stop (clipping inf would drive)
        v = float(np.clip(v_mps, -s.max_linear_mps, s.max_linear_mps))
        w = float(np.clip(w_radps, -s.max_angular_radps, s.max_angular_radps))
        self._cmd = (v, w)
        self._last_drive_wall = time.monotonic()
        if self._node is None or self._closed:
            return
        if self.data_age_s() > self.config.watchdog_timeout_s:
            v, w = 0.0, 0.0  # stale data: the watchdog's zero holds
        self._publish(v, w)

    def _publish(self, v: float, w: float) -> None:
        from geometry_msgs.msg import TwistStamped

        with self._pub_lock:
            if self._node is None or self._context is None or not self._context.ok():
                return
            msg = self._twist_type()
            twist = msg
            if isinstance(msg, TwistStamped):
                msg.header.stamp = self._node.get_clock().now().to_msg()
                msg.header.frame_id = self.config.base_frame
                twist = msg.twist
            twist.linear.x, twist.angular.z = float(v), float(w)
            self._cmd_pub.publish(msg)
            now = time.time()
            if v == 0.0 and w == 0.0:
                self._last_zero_wall = time.monotonic()
            self.cmd_sent.append((now, v, w))
            if len(self.cmd_sent) > 2000:
                del self.cmd_sent[:1000]

    def close(self) -> None:
        """Zero twist (waited for up to 0.5 s), then stop the threads and the node. Idempotent."""
        if self._closed:
            return
        self._closed = True
        _LIVE.discard(self)
        if self._node is None:
            return
        from rclpy.duration import Duration

        for _ in range(3):
            self._publish(0.0, 0.0)
        try:
            self._cmd_pub.wait_for_all_acked(Duration(seconds=0.5))
        except Exception:  # best effort: the zero is already on the wire
            pass
        self._final_now = self.now()
        self._stop_evt.set()
        for th in self._threads:
            if th is not threading.current_thread():
                th.join(timeout=1.0)
        self._shutdown_node()

    def _shutdown_node(self) -> None:
        with self._pub_lock:
            try:
                if self._executor is not None:
                    self._executor.shutdown(timeout_sec=0.5)
                if self._node is not None:
                    self._node.destroy_node()
            finally:
                if self._context is not None and self._context.ok():
                    self._context.shutdown()
                self._node = None

    # --- /inspection/* -------------------------------------------------------------------------
    def publish_tree(self, json_str: str) -> bool:
        """The tree snapshot (JSON) on ``/inspection/tree``, only when it changed."""
        return bool(self.inspection and self.inspection.publish_tree(json_str))

    def publish_map(self, columns: Any, goals: Any) -> None:
        """Column boxes and face goals on ``/inspection/map`` (MarkerArray)."""
        if self.inspection:
            self.inspection.publish_map(columns, goals)

    def publish_path(self, xy: Any) -> None:
        """The global path (M, 2) on ``/inspection/path``."""
        if self.inspection:
            self.inspection.publish_path(xy)

    def publish_capture(self, meta: Any) -> None:
        """A capture record (JSON) on ``/inspection/captures``."""
        if self.inspection:
            self.inspection.publish_capture(meta)

    def stats(self) -> dict[str, Any]:
        """Counters for the summary: frames paired/returned, watchdog trips, and the ROS time of
        the mission's t = 0 (``clock_offset_s``: a capture's ROS time is its t plus this)."""
        return {
            "frames_paired": self._frames.paired,
            "frames_returned": self._frames.returned,
            "frames_rejected": self._frames.rejected,
            "watchdog_trips": self.watchdog_trips,
            "command_timeouts": self.command_timeouts,
            "use_sim_time": bool(self._node and self._node.get_parameter("use_sim_time").value),
            "clock_offset_s": self.clock_offset_s,
            "camera_mount": dataclasses.asdict(self.spec.camera),
            "camera_mount_source": self.mount_source,
        }
