"""End to end over DDS: ``ros sim`` and ``ros executive`` as two processes on loopback.

The executive maps viaduct_2 and captures a face through the ROS topics alone; the test ends it
with SIGINT once ``/inspection/captures`` reports a capture (or at the time bound), then reads
the executive's ``summary.json`` and the bridge's ``bridge_summary.json``. Domain id 75.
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
ROOT = Path(__file__).resolve().parents[1]
DOMAIN = 75
BOUND_S = 170.0
"""Wall-clock bound of the whole test (the house limit for slow tests is 3 minutes)."""


def _start(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(DOMAIN))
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
