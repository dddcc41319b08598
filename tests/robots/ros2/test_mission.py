"""End to end over DDS: ``ros sim`` and ``ros executive`` as two processes on loopback.

The executive maps viaduct_2 and captures a face through the ROS topics alone; the test ends it
with SIGINT once ``/inspection/captures`` reports a capture (or at the time bound), then reads
the executive's ``summary.json`` and the bridge's ``bridge_summary.json``. Domain id 75. A second
test runs both with remapped ``/cmd_vel`` and ROS parameters and SIGKILLs the executive while it
drives: the stop guard must stop the robot. Domain id 80.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from std_msgs.msg import String

from robots.ros2.inspection import CAPTURES_TOPIC
from robots.ros2.testing import TopicProbe, stop_process, wait_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[3]
DOMAIN = 75
BOUND_S = 170.0
"""Wall-clock bound of the whole test (the house limit for slow tests is 3 minutes)."""


def _start(args: list[str], log: Path, domain: int = DOMAIN) -> subprocess.Popen[bytes]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
    return subprocess.Popen(
        [sys.executable, "-m", "executive.cli", *args],
        cwd=ROOT,
        env=env,
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
    )


def test_ros_sim_and_ros_executive_capture_a_face(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    t0 = time.monotonic()
    out, bridge_out = tmp_path / "mission", tmp_path / "bridge"
    sim = _start(
        ["ros", "sim", "--world", "viaduct_2", "--resolution", "320x240", "--rtf", "0.5",
         "--domain-id", str(DOMAIN), "--out", str(bridge_out)],
        tmp_path / "sim.log",
    )  # fmt: skip
    probe = TopicProbe(domain_id=DOMAIN, name="test_probe")
    probe.listen(String, CAPTURES_TOPIC, 50)
    exe = _start(
        ["ros", "executive", "--out", str(out), "--domain-id", str(DOMAIN), "--quiet",
         "--segmenter", "oracle",
         "--max-sim-time", "600"],
        tmp_path / "executive.log",
    )  # fmt: skip
    try:
        wait_until(
            lambda: bool(probe.received[CAPTURES_TOPIC]) or exe.poll() is not None,
            BOUND_S - (time.monotonic() - t0) - 25.0,
            0.5,
        )
        exe_rc = stop_process(exe)  # SIGINT: the executive stops the robot and writes its summary
    finally:
        stop_process(exe)
        stop_process(sim)
        probe.close()
    logs = {p.name: p.read_text(errors="replace")[-1500:] for p in tmp_path.glob("*.log")}
    summary = json.loads((out / "summary.json").read_text())
    bridge = json.loads((bridge_out / "bridge_summary.json").read_text())
    brief = {k: summary.get(k) for k in ("outcome", "sim_time_s", "columns_mapped", "images")}
    assert exe_rc in (0, 130), logs
    assert summary["robot"] == "ros2"
    assert bridge["counts"]["cmd_vel"] > 10, "cmd_vel flows to the simulator"
    assert summary["columns_mapped"] >= 1, (brief, logs)
    assert probe.received[CAPTURES_TOPIC], f"no capture within {BOUND_S:g} s: {brief}"
    assert summary["images"] >= 1, brief
    event = json.loads(probe.received[CAPTURES_TOPIC][0].data)
    stored = [json.loads(line) for line in (out / "captures.jsonl").read_text().splitlines()]
    same = [r for r in stored if (r["column"], r["face"]) == (event["column"], event["face"])]
    assert same and all((out / r["image"]).is_file() for r in same), (event, stored[:2])
    assert bridge["collisions"] == 0


KILL_DOMAIN = 80
KILL_BOUND_S = 150.0


def _guard_of(parent_pid: int) -> int | None:
    """The pid of the stop guard started by ``parent_pid`` (from /proc), if any."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"robots.ros2.stop_guard" in argv and str(parent_pid).encode() in argv:
            return int(entry.name)
    return None


def _get_parameter(probe: TopicProbe, node: str, name: str) -> object:
    """A parameter of another node through its ``get_parameters`` service (``ros2 param get``)."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = probe.node.create_client(GetParameters, f"/{node}/get_parameters")
    assert client.wait_for_service(timeout_sec=10.0), f"{node} has no parameter services"
    future = client.call_async(GetParameters.Request(names=[name]))
    assert wait_until(future.done, 10.0)
    return parameter_value_to_python(future.result().values[0])


def test_remapped_executive_with_parameters_drives_and_a_sigkill_is_stopped_by_the_guard(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--ros-args -r /cmd_vel:=/robot/cmd_vel -p base_frame:=tb3_base -p
    mission.standoff_m:=1.3`` on the executive, the bridge remapped the same way: the robot
    moves on the remapped topic with the parameter's frame id; then the executive is SIGKILLed
    while driving and the bridge receives a zero command within 0.5 s (from the stop guard)."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out, bridge_out = tmp_path / "mission", tmp_path / "bridge"
    remap = ["--ros-args", "-r", "/cmd_vel:=/robot/cmd_vel"]
    sim = _start(
        ["ros", "sim", "--world", "viaduct_2", "--resolution", "320x240", "--rtf", "0.5",
         "--domain-id", str(KILL_DOMAIN), "--out", str(bridge_out), *remap],
        tmp_path / "sim.log", KILL_DOMAIN,
    )  # fmt: skip
    probe = TopicProbe(domain_id=KILL_DOMAIN, name="kill_probe", cmd_vel_topic="/robot/cmd_vel")
    exe = _start(
        ["ros", "executive", "--out", str(out), "--domain-id", str(KILL_DOMAIN), "--quiet",
         "--segmenter", "oracle", "--max-sim-time", "600",
         *remap, "-p", "base_frame:=tb3_base", "-p", "mission.standoff_m:=1.3"],
        tmp_path / "executive.log", KILL_DOMAIN,
    )  # fmt: skip
    killed = None
    try:

        def driving() -> bool:
            cmds = probe.commands()
            moving = [c for c in cmds if (c.v, c.w) != (0.0, 0.0)]
            last = cmds[-1] if cmds else None
            return (
                len(moving) >= 20
                and last is not None
                and (last.v, last.w) != (0.0, 0.0)
                and time.time() - last.wall < 0.2
            ) or exe.poll() is not None

        wait_until(driving, KILL_BOUND_S - 40.0, 0.02)
        assert exe.poll() is None, "the executive ended before it drove"
        standoff = _get_parameter(probe, "bridge_inspector", "mission.standoff_m")
        guard = _guard_of(exe.pid)
        before = probe.commands()
        exe.kill()  # SIGKILL: the executive's own watchdog and shutdown never run
        killed = time.time()
        exe.wait()
        reaped = time.time() - killed
        wait_until(lambda: guard is not None and not Path(f"/proc/{guard}").exists(), 5.0)
        guard_left = guard is not None and Path(f"/proc/{guard}").exists()
        time.sleep(max(0.0, killed + 2.0 - time.time()))  # whatever was still on its way lands
    finally:
        if exe.poll() is None:
            exe.kill()
        stop_process(sim)
        probe.close()
    logs = {p.name: p.read_text(errors="replace")[-1500:] for p in tmp_path.glob("*.log")}
    bridge = json.loads((bridge_out / "bridge_summary.json").read_text())
    assert bridge["cmd_vel_topic"] == "/robot/cmd_vel", logs
    moving = [c for c in before if (c.v, c.w) != (0.0, 0.0)]
    assert moving and {c.frame_id for c in before} == {"tb3_base"}, "-p base_frame took effect"
    assert standoff == 1.3, "-p mission.standoff_m is the node's parameter"
    # the guard's timeout only runs after a non-zero command: the executive's longest such gap
    gaps = [b.wall - a.wall for a, b in zip(before, before[1:]) if (a.v, a.w) != (0.0, 0.0)]
    print(
        f"{len(before)} commands before the kill; longest gap after a moving one {max(gaps):.3f} s"
    )
    # what the bridge received around the kill
    after = [(t - killed, v, w) for t, v, w, *_ in bridge["cmd_tail"] if t > killed]
    print(f"the kernel reaped the executive {reaped * 1e3:.0f} ms after SIGKILL")
    assert after, f"the bridge received nothing after the kill: {logs}"
    first_zero = next(dt for dt, v, w in after if (v, w) == (0.0, 0.0))
    late_moves = [dt for dt, v, w in after if (v, w) != (0.0, 0.0)]
    print(f"first zero at the bridge {first_zero * 1e3:.0f} ms after SIGKILL")
    assert first_zero < 0.5, after
    assert all(dt < 0.05 for dt in late_moves), f"moving commands after the kill: {after}"
    assert (after[-1][1], after[-1][2]) == (0.0, 0.0), "the robot is left stopped"
    assert guard is not None, "ros executive started a stop guard"
    assert not guard_left, "the guard exits once its parent is gone"
