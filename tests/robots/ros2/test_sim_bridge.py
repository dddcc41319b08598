"""SimBridge over real DDS: what it publishes (names, types, encodings, frames) and that it obeys
/cmd_vel; then driver ↔ bridge round trip on sim time. Domain ids 60–69, localhost only."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import numpy as np
import pytest
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry as OdometryMsg
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState

from robots.ros2.convert import image_to_depth_m, image_to_rgb, stamp_to_s
from robots.ros2.driver import Ros2Config, Ros2Robot
from robots.ros2.sim_bridge import LABELS_TOPIC, BridgeConfig, SimBridge
from robots.ros2.testing import ScriptedRobot, TopicProbe, wait_until
from robots.spec import TurtleBot3Spec

pytestmark = pytest.mark.ros
CAM = "/camera/camera"


@pytest.fixture(autouse=True)
def _localhost(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


class Running:
    """A bridge on a scripted robot, run in a thread."""

    def __init__(
        self, domain: int, tilt_head: bool = False, lift: bool = False, **cfg: object
    ) -> None:
        self.sim = ScriptedRobot(tilt_head=tilt_head, lift=lift)
        self.bridge = SimBridge(self.sim, BridgeConfig(domain_id=domain, **cfg))  # type: ignore[arg-type]
        self.bridge.setup()
        self.thread = threading.Thread(target=self.bridge.run, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.bridge.stop()
        self.thread.join(timeout=5.0)
        self.bridge.close()


@pytest.fixture
def bridge60() -> Iterator[Running]:
    r = Running(60)
    yield r
    r.close()


def test_bridge_publishes_what_turtlebot3_and_realsense_publish(bridge60: Running) -> None:
    probe = TopicProbe(domain_id=60)
    try:
        probe.listen(Image, f"{CAM}/color/image_raw", qos_profile_sensor_data)
        probe.listen(Image, f"{CAM}/aligned_depth_to_color/image_raw", qos_profile_sensor_data)
        probe.listen(CameraInfo, f"{CAM}/color/camera_info")
        probe.listen(CameraInfo, f"{CAM}/aligned_depth_to_color/camera_info")
        probe.listen(OdometryMsg, "/odom")
        probe.listen(JointState, "/joint_states")
        probe.listen(Clock, "/clock")
        rx = probe.received
        assert wait_until(lambda: all(len(v) >= 3 for v in rx.values()), 10.0), {
            k: len(v) for k, v in rx.items()
        }
        colour = rx[f"{CAM}/color/image_raw"][-1]
        assert (colour.encoding, colour.header.frame_id) == ("rgb8", "camera_color_optical_frame")
        rgb = image_to_rgb(colour)
        assert rgb.shape == (48, 64, 3) and rgb[0, 5, 1] == 5  # green = column index
        depths = rx[f"{CAM}/aligned_depth_to_color/image_raw"]
        depth = next(d for d in depths if d.header.stamp == colour.header.stamp)
        assert depth.encoding == "16UC1" and depth.header.frame_id == colour.header.frame_id
        d = image_to_depth_m(depth)
        assert d[0, 0] == 0.0 and d[10, 10] == pytest.approx(1.5)
        assert np.frombuffer(bytes(depth.data), "<u2")[1] == 1500  # millimetres on the wire
        info = rx[f"{CAM}/color/camera_info"][-1]
        assert (info.width, info.height, info.k[0]) == pytest.approx(
            (64, 48, 32.0 / np.tan(np.pi / 6))
        )
        odom = rx["/odom"][-1]
        assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_footprint")
        assert rx["/joint_states"][-1].name == ["wheel_left_joint", "wheel_right_joint"]
        clocks = [stamp_to_s(c.clock) for c in rx["/clock"]]
        assert all(b > a for a, b in zip(clocks, clocks[1:])), "sim time only moves forward"
        # frames come at 30 Hz of sim time
        stamps = sorted({stamp_to_s(m.header.stamp) for m in rx[f"{CAM}/color/image_raw"]})
        assert np.median(np.diff(stamps)) == pytest.approx(1.0 / 30.0, abs=2e-3)
        # /cmd_vel is obeyed (TwistStamped by default)
        pub = probe.node.create_publisher(TwistStamped, "/cmd_vel", 10)
        msg = TwistStamped()
        msg.twist.linear.x, msg.twist.angular.z = 0.2, -0.4
        assert wait_until(lambda: pub.publish(msg) or bridge60.sim.cmd == (0.2, -0.4), 5.0, 0.05)
    finally:
        probe.close()


def test_bridge_with_plain_twist_and_base_timeout() -> None:
    run = Running(61, twist_stamped=False, cmd_timeout_s=0.3)
    probe = TopicProbe(domain_id=61, twist_stamped=False)
    try:
        pub = probe.node.create_publisher(Twist, "/cmd_vel", 10)
        msg = Twist()
        msg.linear.x = 0.1
        assert wait_until(lambda: pub.publish(msg) or run.sim.cmd == (0.1, 0.0), 5.0, 0.05)
        # no more commands: after 0.3 s of sim time the base stops by itself
        assert wait_until(lambda: run.sim.cmd == (0.0, 0.0), 3.0)
    finally:
        probe.close()
        run.close()


def test_driver_over_bridge_follows_sim_time_and_moves_the_robot() -> None:
    run = Running(62, rtf=2.0)
    robot = Ros2Robot(Ros2Config(domain_id=62, setup_timeout_s=10.0, labels_topic=LABELS_TOPIC))
    try:
        robot.setup()
        assert robot.stats()["use_sim_time"], "/clock is published, so sim time is used"
        assert abs(robot.now() - run.sim.now()) < 0.2
        t0, x0 = robot.now(), robot.get_odometry().pose.x
        frames = []
        while robot.now() - t0 < 1.0:
            robot.step(0.05)
            robot.drive(0.2, 0.0)
            if (f := robot.get_frame()) is not None:
                frames.append(f)
        robot.stop()
        assert robot.now() - t0 == pytest.approx(1.0, abs=0.1)
        # ~0.2 m in 1 s of sim time, minus the first command's trip to the bridge
        dx = run.sim.pose.x - x0
        assert 0.12 < dx < 0.23
        assert len(frames) >= 10 and all(f.rgb.shape == (48, 64, 3) for f in frames)
        reds = [int(f.rgb[0, 0, 0]) for f in frames]
        assert reds == sorted(reds), "frames arrive in order, each once"
        # the simulator's ground-truth labels travel with their frame (oracle segmenter)
        assert all(
            f.gt_labels is not None and f.gt_labels[3, 3] == r % 9 for f, r in zip(frames, reds)
        )
        t_end = robot.now()
    finally:
        robot.close()
        run.close()
    assert run.sim.cmd == (0.0, 0.0)
    assert robot.now() >= t_end, "the clock keeps its last reading after close()"


def test_driver_moves_the_bridges_tilt_head_and_reads_its_inspection_stream() -> None:
    """ros2_control-style tilt command in, measured angle on /joint_states out, and the
    full-resolution stream every capture period: the whole loop the tilt mission uses."""
    run = Running(63, tilt_head=True, rtf=2.0, capture_period_s=0.2)
    cfg = Ros2Config(
        domain_id=63,
        setup_timeout_s=10.0,
        spec=TurtleBot3Spec.burger().with_tilt_head(),
        capture_topic="/camera/inspection/image_raw",
        capture_info_topic="/camera/inspection/camera_info",
        capture_depth_topic="/camera/inspection/depth/image_rect_raw",
        capture_depth_info_topic="/camera/inspection/depth/camera_info",
    )
    robot = Ros2Robot(cfg)
    try:
        robot.setup()
        robot.set_tilt(0.5)
        t0 = robot.now()
        while robot.now() - t0 < 1.5 and abs(robot.tilt_rad() - 0.5) > 1e-6:
            robot.step(0.05)
        assert robot.tilt_rad() == pytest.approx(0.5, abs=1e-6)
        # the head moves at its speed limit (1 rad/s): 0.5 rad takes >= 0.5 s of sim time
        assert robot.now() - t0 >= 0.45
        assert run.sim.tilt == pytest.approx(0.5)
        with pytest.raises(ValueError, match="limits"):
            robot.set_tilt(2.0)
        t1 = robot.now()
        got = None
        while robot.now() - t1 < 1.0:
            robot.step(0.05)
            got = robot.capture_image()
            if got is not None and int(got[0][0, 0, 2]) == 50:
                break
        assert got is not None
        rgb, K = got
        assert rgb.shape == (96, 128, 3) and (K.width, K.height) == (128, 96)
        assert int(rgb[0, 0, 2]) == 50, "the capture was taken at the measured tilt"
        # the inspection camera's depth came with it (16UC1 mm on the wire), at its own size
        got_d = robot.capture_depth()
        assert got_d is not None
        depth, Kd = got_d
        assert depth.shape == (24, 32) and (Kd.width, Kd.height) == (32, 24)
        np.testing.assert_allclose(depth, 1.5, atol=1e-3)
    finally:
        robot.close()
        run.close()
    assert run.bridge.counts["tilt"] == 1 and run.bridge.counts["captures"] >= 2


def test_driver_moves_the_bridges_camera_lift_and_reads_its_position() -> None:
    """A second forward-position controller for the lift, its position on /joint_states beside
    the head's angle, the inspection camera's pose following the measured position."""
    run = Running(64, tilt_head=True, lift=True, rtf=2.0)
    cfg = Ros2Config(
        domain_id=64,
        setup_timeout_s=10.0,
        spec=TurtleBot3Spec.burger().with_tilt_head().with_lift(),
    )
    robot = Ros2Robot(cfg)
    try:
        robot.setup()
        robot.set_lift(0.5)
        robot.set_tilt(0.2)
        t0 = robot.now()
        while robot.now() - t0 < 5.0 and abs(robot.lift_m() - 0.5) > 1e-6:
            robot.step(0.05)
        assert robot.lift_m() == pytest.approx(0.5, abs=1e-6)
        # 0.5 m at the lift's 0.2 m/s: >= 2.5 s of sim time
        assert robot.now() - t0 >= 2.4
        assert run.sim.lift == pytest.approx(0.5) and robot.tilt_rad() == pytest.approx(0.2)
        T = robot.T_base_inspection_at(robot.tilt_rad())
        assert T[2, 3] == pytest.approx(0.2 + 0.5)
        with pytest.raises(ValueError, match="travel"):
            robot.set_lift(2.0)
    finally:
        robot.close()
        run.close()
    assert run.bridge.counts["lift"] == 1
