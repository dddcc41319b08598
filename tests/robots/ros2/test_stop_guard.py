"""The stop guard: its decisions on a given clock, then as a process over DDS (domain ids 70-73,
localhost only): a silent /cmd_vel after a non-zero command is zeroed after the timeout, a zero
command arms nothing, and a SIGKILLed parent is answered with zeros at once."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from robots.ros2.stop_guard import StopGuardConfig, StopLogic, parent_gone

ROOT = Path(__file__).resolve().parents[3]


def test_logic_zeros_only_after_silence_following_a_non_zero_command() -> None:
    logic = StopLogic(timeout_s=0.5, zero_repeats=3)
    assert logic.poll(10.0) == 0, "nothing commanded yet: nothing to stop"
    logic.on_command(0.2, 0.0, now=1.0)
    assert logic.armed and logic.poll(1.5) == 0, "exactly the timeout is not yet silence"
    logic.on_command(0.2, 0.1, now=1.4)  # commands keep coming: no trip
    assert logic.poll(1.85) == 0
    assert [logic.poll(t) for t in (1.91, 1.93, 1.95, 1.97)] == [1, 1, 1, 0]
    assert logic.trips == 1 and not logic.armed
    assert logic.poll(5.0) == 0, "one burst per trip, not a stream of zeros"


def test_logic_a_zero_command_disarms_and_a_new_command_voids_the_burst() -> None:
    logic = StopLogic(timeout_s=0.5, zero_repeats=3)
    logic.on_command(0.1, 0.0, now=0.0)
    logic.on_command(0.0, 0.0, now=0.1)  # the executive stopped the robot itself
    assert logic.poll(2.0) == 0 and logic.trips == 0
    logic.on_command(0.0, -0.3, now=3.0)  # turning in place counts as moving
    assert logic.poll(3.6) == 1
    logic.on_command(0.1, 0.0, now=3.61)  # the executive is back before the burst ended
    assert logic.poll(3.62) == 0 and logic.armed


def test_config_refuses_a_non_positive_timeout() -> None:
    with pytest.raises(ValueError, match="stop guard timeout 0: must be > 0"):
        StopGuardConfig(timeout_s=0)


def test_parent_gone_for_a_watched_pid() -> None:
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        assert not parent_gone(proc.pid, was_parent=False)
        assert not parent_gone(os.getppid(), was_parent=True), "our own parent is alive"
    finally:
        proc.kill()
        proc.wait()
    assert parent_gone(proc.pid, was_parent=False)
    assert not parent_gone(None, was_parent=False)


# --- over DDS ------------------------------------------------------------------------------------
@pytest.fixture(autouse=True)
def _localhost(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _env(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))


@pytest.fixture
def probe70() -> Iterator[object]:
    from robots.ros2.testing import TopicProbe

    probe = TopicProbe(domain_id=70, name="guard_probe")
    yield probe
    probe.close()


@pytest.mark.ros
def test_guard_process_zeros_a_silent_topic_after_its_timeout(probe70: object) -> None:
    from geometry_msgs.msg import TwistStamped

    from robots.ros2.stop_guard import StopGuardProcess
    from robots.ros2.testing import TopicProbe, wait_until

    assert isinstance(probe70, TopicProbe)
    probe = probe70
    guard = StopGuardProcess.start("/cmd_vel", timeout_s=0.4, frame_id="base_link", domain_id=70)
    try:
        pub = probe.node.create_publisher(TwistStamped, "/cmd_vel", 10)
        assert wait_until(lambda: pub.get_subscription_count() >= 2, 10.0), "guard and probe"
        assert wait_until(lambda: probe.node.count_publishers("/cmd_vel") >= 2, 10.0), "both ways"
        zero = TwistStamped()
        for _ in range(3):  # a zero arms nothing: no zeros of the guard follow
            pub.publish(zero)
            time.sleep(0.05)
        time.sleep(0.8)
        assert len(probe.commands()) == 3, [c.v for c in probe.commands()]
        move = TwistStamped()
        move.twist.linear.x, move.twist.angular.z = 0.15, 0.3
        for _ in range(5):
            time.sleep(0.05)
            pub.publish(move)
        last = time.time()
        assert wait_until(lambda: len(probe.commands()) >= 3 + 5 + 3, 3.0)
        time.sleep(0.3)
        guard_zeros = probe.commands()[8:]
        delays = [c.wall - last for c in guard_zeros]
        assert [(c.v, c.w, c.frame_id) for c in guard_zeros] == [(0.0, 0.0, "base_link")] * 3
        assert 0.4 <= delays[0] < 0.55, delays  # timeout + one 20 ms look + delivery
        assert delays[-1] - delays[0] < 0.15, "the burst is three looks long"
    finally:
        assert guard.stop() == 0


HOLDER = """
import sys, time
from robots.ros2.stop_guard import StopGuardProcess
g = StopGuardProcess.start("/cmd_vel", timeout_s=1.0, domain_id=71)
print(g.proc.pid, flush=True)
time.sleep(60)
"""
"""A stand-in executive: starts the guard as its child, says the guard's pid, then idles."""


@pytest.mark.ros
def test_guard_answers_a_sigkilled_parent_with_zeros_and_exits() -> None:
    from geometry_msgs.msg import TwistStamped

    from robots.ros2.testing import TopicProbe, wait_until

    probe = TopicProbe(domain_id=71, name="guard_probe")
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER], cwd=ROOT, env=_env(71), stdout=subprocess.PIPE
    )
    try:
        line = holder.stdout.readline() if holder.stdout else b""
        guard_pid = int(line)
        pub = probe.node.create_publisher(TwistStamped, "/cmd_vel", 10)
        move = TwistStamped()
        move.twist.linear.x = 0.2

        def zeroed() -> bool:
            return any((c.v, c.w) == (0.0, 0.0) for c in probe.commands())

        for _ in range(8):  # a timeout trip proves the guard hears us and we hear it
            pub.publish(move)
            if wait_until(zeroed, 1.6):
                break
        assert zeroed(), "the guard never answered a silent topic"
        time.sleep(0.3)  # its burst of zeros is over
        seen = len(probe.commands())
        pub.publish(move)  # moving again; the guard's own timeout is 1 s away
        assert wait_until(lambda: len(probe.commands()) == seen + 1, 2.0)
        killed = time.time()
        holder.kill()  # SIGKILL: no handler, no atexit, nothing of the parent runs
        holder.wait()
        reaped = time.time()  # the kernel's teardown of the parent, not the guard's doing
        assert wait_until(lambda: len(probe.commands()) > seen + 1, 5.0), "no zero after the kill"
        first_zero = probe.commands()[seen + 1]
        assert (first_zero.v, first_zero.w) == (0.0, 0.0)
        print(
            f"parent reaped {(reaped - killed) * 1e3:.0f} ms after SIGKILL, first zero "
            f"{(first_zero.wall - killed) * 1e3:.0f} ms"
        )
        # the parent's end, not the 1 s timeout, sent it
        assert first_zero.wall - reaped < 0.3, (first_zero.wall - killed, reaped - killed)
        # ... and the guard exits by itself
        assert wait_until(lambda: not Path(f"/proc/{guard_pid}").exists(), 5.0)
    finally:
        if holder.poll() is None:
            holder.kill()
        probe.close()


@pytest.mark.ros
def test_stop_guard_command_with_plain_twist_remap_and_parameter() -> None:
    from geometry_msgs.msg import Twist

    from robots.ros2.testing import TopicProbe, wait_until

    probe = TopicProbe(domain_id=72, twist_stamped=False, cmd_vel_topic="/robot/cmd_vel")
    cmd = [
        sys.executable, "-m", "executive.cli", "ros", "stop-guard", "--twist",
        "--ros-args", "-r", "/cmd_vel:=/robot/cmd_vel", "-p", "timeout_s:=0.25",
    ]  # fmt: skip
    guard = subprocess.Popen(cmd, cwd=ROOT, env=_env(72), stderr=subprocess.PIPE)
    try:
        pub = probe.node.create_publisher(Twist, "/robot/cmd_vel", 10)
        assert wait_until(lambda: pub.get_subscription_count() >= 2, 15.0)
        assert wait_until(lambda: probe.node.count_publishers("/robot/cmd_vel") >= 2, 15.0)
        move = Twist()
        move.angular.z = 0.5
        pub.publish(move)
        sent = time.time()
        assert wait_until(lambda: len(probe.commands()) >= 2, 3.0)
        zero = probe.commands()[1]
        assert (zero.v, zero.w, zero.frame_id) == (0.0, 0.0, None), "plain Twist has no header"
        assert 0.25 <= zero.wall - sent < 1.5, "the -p timeout_s took effect (default 2 s)"
    finally:
        from robots.ros2.testing import stop_process

        rc = stop_process(guard)
        err = guard.stderr.read().decode() if guard.stderr else ""
        probe.close()
    assert rc == 0, err
    assert "stop_guard ready: /robot/cmd_vel Twist, timeout 0.25 s" in err
