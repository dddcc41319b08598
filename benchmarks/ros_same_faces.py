"""Does the mission over ROS 2 reach the same faces as the same mission in-process?

    .venv/bin/python -m benchmarks.ros_same_faces [--world viaduct_2] [--seed 1] [--rtf 0.5]

Runs the mission twice with the same world, seed and tree: once in-process (``bridge-inspect
run``), once as two processes talking over DDS on loopback (``bridge-inspect ros sim`` publishing
the simulator, ``bridge-inspect ros executive`` driving it). A face counts as reached when a
capture was taken within 25 cm of its true goal; the in-process captures carry the true pose, the
ROS captures are placed with the bridge's ground-truth trail at the capture's ROS time (the
executive's ``t`` plus ``robot_stats.clock_offset_s``). Prints both sets and their difference;
``--json`` keeps them.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from executive.evaluation.tables import reached_goals
from executive.mission.captures import read_captures
from robots.ros2.testing import stop_process
from sim.world import load_world, true_face_goals

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "executive.cli", *args]


def run_in_process(a: argparse.Namespace, out: Path) -> dict[str, Any]:
    cmd = _cli("run", "--world", a.world, "--seed", str(a.seed), "--segmenter", a.segmenter)
    cmd += ["--resolution", a.resolution, "--max-sim-time", str(a.max_sim_time)]
    cmd += ["--out", str(out), "--quiet"]
    t0 = time.monotonic()
    subprocess.run(cmd, cwd=ROOT, check=False, stdout=subprocess.DEVNULL)
    summary = json.loads((out / "summary.json").read_text())
    return {"summary": summary, "wall_s": time.monotonic() - t0}


def run_over_ros(a: argparse.Namespace, out: Path, bridge_out: Path) -> dict[str, Any]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(a.domain))
    sim_cmd = _cli("ros", "sim", "--world", a.world, "--seed", str(a.seed))
    sim_cmd += ["--resolution", a.resolution, "--rtf", str(a.rtf), "--out", str(bridge_out)]
    sim_cmd += ["--domain-id", str(a.domain)]
    exe_cmd = _cli("ros", "executive", "--out", str(out), "--domain-id", str(a.domain))
    exe_cmd += ["--seed", str(a.seed), "--segmenter", a.segmenter, "--quiet"]
    exe_cmd += ["--max-sim-time", str(a.max_sim_time)]
    t0 = time.monotonic()
    logs = out.parent
    with (logs / "ros_sim.log").open("wb") as sim_log, (logs / "ros_exe.log").open("wb") as ex_log:
        sim = subprocess.Popen(sim_cmd, cwd=ROOT, env=env, stdout=sim_log, stderr=subprocess.STDOUT)
        exe = subprocess.Popen(exe_cmd, cwd=ROOT, env=env, stdout=ex_log, stderr=subprocess.STDOUT)
        try:
            exe.wait(timeout=a.max_sim_time / max(a.rtf, 0.05) + 300)
        except subprocess.TimeoutExpired:
            pass  # stopped below like the simulator
        finally:
            stop_process(exe, 30.0)
            stop_process(sim, 30.0)
    summary = json.loads((out / "summary.json").read_text())
    bridge = json.loads((bridge_out / "bridge_summary.json").read_text())
    return {"summary": summary, "bridge": bridge, "wall_s": time.monotonic() - t0}


def place_ros_captures(records: list[dict], offset_s: float, trail: list[list[float]]) -> list:
    """The ROS captures with ``pose_world`` from the bridge's trail at their ROS time."""
    if not trail:
        return []
    T = np.asarray(trail, dtype=np.float64)
    placed = []
    for r in records:
        i = int(np.argmin(np.abs(T[:, 0] - (float(r["t"]) + offset_s))))
        placed.append({**r, "pose_world": T[i, 1:4].tolist()})
    return placed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--world", default="viaduct_2")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--segmenter", default="model", choices=["model", "oracle"])
    ap.add_argument("--resolution", default="320x240")
    ap.add_argument("--rtf", type=float, default=0.5, help="real-time factor the ROS sim holds")
    ap.add_argument("--max-sim-time", type=float, default=400.0)
    ap.add_argument("--domain", type=int, default=77, help="ROS_DOMAIN_ID of the ROS run")
    ap.add_argument("--out", type=Path, default=Path("out/bench/ros_same_faces"))
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    world = load_world(a.world)
    goals = true_face_goals(world, 1.0)

    inproc = run_in_process(a, a.out / "inproc")
    ros = run_over_ros(a, a.out / "ros", a.out / "bridge")
    offset = float(ros["summary"].get("robot_stats", {}).get("clock_offset_s", 0.0))
    ros_caps = place_ros_captures(
        read_captures(a.out / "ros" / "captures.jsonl"),
        offset,
        ros["bridge"].get("trail_world", []),
    )
    faces_in = reached_goals(read_captures(a.out / "inproc" / "captures.jsonl"), goals, 0.25)
    faces_ros = reached_goals(ros_caps, goals, 0.25)
    report = {
        "world": a.world,
        "seed": a.seed,
        "segmenter": a.segmenter,
        "faces_total": len(goals),
        "in_process": {
            "faces_reached": sorted(faces_in),
            "outcome": inproc["summary"].get("outcome"),
            "sim_time_s": inproc["summary"].get("sim_time_s"),
            "wall_s": round(inproc["wall_s"], 1),
        },
        "ros": {
            "faces_reached": sorted(faces_ros),
            "outcome": ros["summary"].get("outcome"),
            "sim_time_s": ros["summary"].get("sim_time_s"),
            "wall_s": round(ros["wall_s"], 1),
            "collisions": ros["bridge"].get("collisions"),
        },
        "same_faces": faces_in == faces_ros,
        "only_in_process": sorted(faces_in - faces_ros),
        "only_ros": sorted(faces_ros - faces_in),
    }
    print(json.dumps(report, indent=1))
    print(
        f"\n| run | faces within 25 cm | outcome | sim s | wall s |\n|---|---|---|---|---|\n"
        f"| in-process | {len(faces_in)}/{len(goals)} | {report['in_process']['outcome']} | "
        f"{report['in_process']['sim_time_s']} | {report['in_process']['wall_s']} |\n"
        f"| ROS 2 (two processes, DDS) | {len(faces_ros)}/{len(goals)} | "
        f"{report['ros']['outcome']} | {report['ros']['sim_time_s']} | {report['ros']['wall_s']} |"
        f"\n\nsame faces: {report['same_faces']}"
    )
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(report, indent=1))
    return 0 if report["same_faces"] else 1


if __name__ == "__main__":
    sys.exit(main())
