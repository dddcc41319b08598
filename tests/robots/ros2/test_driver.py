"""Ros2Robot over real DDS on loopback: frames, odometry, cmd_vel, watchdog and shutdown paths.

Every test uses its own ROS_DOMAIN_ID (50–59) and keeps discovery on localhost.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from robots.ros2.driver import Ros2Config, Ros2Robot, Ros2SetupError
from robots.ros2.testing import TopicProbe, wait_until

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(autouse=True)
def _localhost(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


class Feeder:
    """Publishes camera + odometry at 30 Hz, stamped with wall time, until told otherwise."""

    def __init__(self, probe: TopicProbe) -> None:
        self.probe = probe
        self.camera = True
        self.odom = True
        self.last_camera_wall = 0.0
        self.last_odom_wall = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(1.0 / 30.0):
            cam, odom = self.camera, self.odom
            self.probe.publish_sensors(time.time(), camera=cam, odom=odom)
            if cam:
                self.last_camera_wall = time.time()
            if odom:
                self.last_odom_wall = time.time()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)


@pytest.fixture
def probe(request: pytest.FixtureRequest) -> Iterator[TopicProbe]:
    p = TopicProbe(domain_id=request.param if hasattr(request, "param") else 50)
    yield p
    p.close()


@pytest.mark.parametrize("probe", [50], indirect=True)
def test_frames_pair_by_stamp_and_commands_are_clipped(probe: TopicProbe) -> None:
    probe.publish_sensors(0.0)  # nothing listens yet; the robot must still connect below
    robot = Ros2Robot(Ros2Config(domain_id=50, setup_timeout_s=5.0))
    feeder = threading.Thread(
        target=lambda: [
            probe.publish_sensors(1.0 + 0.01 * i) or time.sleep(0.03) for i in range(40)
        ]
    )
    feeder.start()
    try:
        robot.setup()
        feeder.join()
        assert robot.intrinsics == probe.K
        # a frame made of colour k and depth in millimetres, same stamp
        rgb = np.zeros((probe.K.height, probe.K.width, 3), np.uint8)
        rgb[5, 7] = (10, 20, 30)
        depth_mm = np.full((probe.K.height, probe.K.width), 2345, np.uint16)
        depth_mm[0, 0] = 0
        robot.get_frame()  # drain the feeder's frames
        probe.publish_sensors(5.0, rgb=rgb, depth_mm=depth_mm)
        got = []

        def frame_at_5() -> bool:
            f = robot.get_frame()
            if f is not None and f.t == pytest.approx(5.0 - robot.clock_offset_s):
                got.append(f)
            return bool(got)

        assert wait_until(frame_at_5, 3.0)
        frame = got[0]
        # wall clock: the mission's clock starts at setup, stamps move with it
        assert robot.clock_offset_s > 1e9 and 0.0 < robot.now() < 5.0
        assert frame is not None and frame.t == pytest.approx(5.0 - robot.clock_offset_s)
        np.testing.assert_array_equal(frame.rgb, rgb)
        assert frame.depth_m[0, 0] == 0.0 and frame.depth_m[1, 1] == pytest.approx(2.345)
        assert robot.get_frame() is None  # each frame is returned once
        # colour and depth 50 ms apart do not make a frame
        probe.publish_sensors(6.0, depth_stamp_offset_s=0.05)
        time.sleep(0.3)
        assert robot.get_frame() is None
        # commands: stamped, in base_footprint, clipped to the Burger's limits
        probe.publish_sensors(7.0)
        time.sleep(0.1)
        robot.drive(5.0, -10.0)
        assert wait_until(lambda: any(c.v > 0 for c in probe.commands()), 3.0)
        cmd = [c for c in probe.commands() if c.v > 0][-1]
        assert (cmd.v, cmd.w, cmd.frame_id) == pytest.approx((0.22, -2.84, "base_footprint"))
    finally:
        robot.close()
    zeros = [c for c in probe.commands() if c.v == 0 and c.w == 0]
    assert zeros, "close() sends zero twist"


def test_setup_without_robot_names_the_missing_topics() -> None:
    robot = Ros2Robot(Ros2Config(domain_id=59, setup_timeout_s=0.4))
    t0 = time.monotonic()
    with pytest.raises(Ros2SetupError, match=r"/camera/camera/color/camera_info.*/odom"):
        robot.setup()
    assert time.monotonic() - t0 < 3.0


@pytest.mark.parametrize(
    ("probe", "timeout_s", "bound_s"), [(51, 0.5, 0.6), (52, 0.3, 0.5)], indirect=["probe"]
)
def test_watchdog_zeroes_twist_when_camera_or_odometry_stop(
    probe: TopicProbe, timeout_s: float, bound_s: float
) -> None:
    domain = 51 if timeout_s == 0.5 else 52
    feeder = Feeder(probe)
    robot = Ros2Robot(Ros2Config(domain_id=domain, watchdog_timeout_s=timeout_s))
    stop = threading.Event()

    def mission() -> None:  # keeps asking for 0.1 m/s, as a navigating tree would
        while not stop.wait(0.02):
            robot.drive(0.1, 0.0)

    try:
        robot.setup()
        loop = threading.Thread(target=mission, daemon=True)
        loop.start()
        assert wait_until(lambda: any(c.v == pytest.approx(0.1) for c in probe.commands()), 3.0)
        feeder.camera = False
        time.sleep(0.05)
        t_stop = feeder.last_camera_wall
        time.sleep(bound_s + 0.3)
        after = [c for c in probe.commands() if c.wall > t_stop]
        first_zero = next(c for c in after if c.v == 0.0 and c.w == 0.0)
        assert timeout_s - 0.02 <= first_zero.wall - t_stop <= bound_s
        late = [c for c in after if c.wall > first_zero.wall]
        assert late and all(c.v == 0.0 for c in late), "drive() is held at zero while stale"
        assert robot.watchdog_trips >= 1
        # camera back: the mission's commands go through again
        feeder.camera = True
        assert wait_until(lambda: probe.commands()[-1].v == pytest.approx(0.1), 2.0)
        # odometry stops: the same
        feeder.odom = False
        time.sleep(0.05)
        t_odom = feeder.last_odom_wall
        time.sleep(bound_s + 0.2)
        zero = next(c for c in probe.commands() if c.wall > t_odom and c.v == 0.0)
        assert zero.wall - t_odom <= bound_s
    finally:
        stop.set()
        robot.close()
        feeder.close()


@pytest.mark.parametrize("probe", [55], indirect=True)
def test_a_hung_executive_does_not_leave_the_robot_coasting(probe: TopicProbe) -> None:
    feeder = Feeder(probe)
    robot = Ros2Robot(Ros2Config(domain_id=55, command_timeout_s=0.3))
    try:
        robot.setup()
        robot.drive(0.1, 0.2)  # ... and then no more commands, while data keep flowing
        t_cmd = time.time()
        assert wait_until(lambda: any(c.v == pytest.approx(0.1) for c in probe.commands()), 3.0)
        zeros = lambda: [c for c in probe.commands() if c.wall > t_cmd and c.v == 0.0]  # noqa: E731
        assert wait_until(lambda: bool(zeros()), 2.0) and robot.command_timeouts == 1
        zero = zeros()[0]
        # not before the 0.3 s timeout; the upper bound leaves room for a loaded CI machine
        assert 0.28 <= zero.wall - t_cmd <= 1.5
        assert robot.watchdog_trips == 0, "data never stopped"
    finally:
        robot.close()
        feeder.close()


CHILD = """
import sys, time
from robots.ros2.driver import Ros2Config, Ros2Robot
robot = Ros2Robot(Ros2Config(domain_id={domain}))
robot.setup()
print("READY", flush=True)
while True:  # no exception handling: atexit / SIGTERM handling must stop the robot
    robot.step(0.05)
    robot.drive(0.15, 0.3)
"""


@pytest.mark.parametrize(
    ("probe", "sig"), [(53, signal.SIGINT), (54, signal.SIGTERM)], indirect=["probe"]
)
def test_signal_sends_zero_twist_before_exit(probe: TopicProbe, sig: signal.Signals) -> None:
    domain = 53 if sig == signal.SIGINT else 54
    feeder = Feeder(probe)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD.format(domain=domain)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_until(lambda: any(c.v == pytest.approx(0.15) for c in probe.commands()), 20.0)
        t_sig = time.time()
        child.send_signal(sig)
        rc = child.wait(timeout=10)
        t_exit = time.time()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        feeder.close()
    assert rc != 0
    after = [c for c in probe.commands() if c.wall >= t_sig]
    assert after and after[-1].v == 0.0 and after[-1].w == 0.0
    assert min(c.wall for c in after if c.v == 0.0) <= t_exit


@pytest.mark.parametrize("probe", [57], indirect=True)
def test_tilt_head_command_and_joint_states_round_trip(probe: TopicProbe) -> None:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from robots.spec import TurtleBot3Spec

    spec = TurtleBot3Spec.burger().with_tilt_head()
    probe.listen(Float64MultiArray, "/tilt_controller/commands")
    joints = probe.node.create_publisher(JointState, "/joint_states", 10)
    feeder = Feeder(probe)
    robot = Ros2Robot(Ros2Config(domain_id=57, setup_timeout_s=5.0, spec=spec))
    try:
        robot.setup()
        assert robot.tilt_rad() == 0.0  # nothing measured yet
        robot.set_tilt(0.5)
        got = probe.received["/tilt_controller/commands"]
        assert wait_until(lambda: bool(got), 3.0)
        assert list(got[-1].data) == [0.5]  # forward position controller: one angle, rad
        with pytest.raises(ValueError, match="limits"):
            robot.set_tilt(1.2)
        msg = JointState(name=["wheel_left_joint", "camera_tilt_joint"], position=[3.0, 0.42])
        joints.publish(msg)
        assert wait_until(lambda: robot.tilt_rad() == pytest.approx(0.42), 3.0)
    finally:
        robot.close()
        feeder.close()


@pytest.mark.parametrize("bad", [float("inf"), float("-inf"), float("nan")])
def test_a_non_finite_command_stops_instead_of_driving_at_the_limit(bad: float) -> None:
    """Clipping inf would give full speed: a broken command is a stop (as SimRobot.drive)."""
    robot = Ros2Robot(Ros2Config(domain_id=61))
    robot.drive(bad, 0.0)
    assert robot._cmd == (0.0, 0.0)
    robot.drive(0.1, bad)
    assert robot._cmd == (0.0, 0.0)
    robot.drive(5.0, -9.0)  # finite commands are still clipped to the limits
    assert robot._cmd == (robot.spec.max_linear_mps, -robot.spec.max_angular_radps)
