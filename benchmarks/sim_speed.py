"""Simulator figures: render time, real-time factor of a mission-like drive, ORB keypoints.

    .venv/bin/python -m benchmarks.sim_speed            # full run (a few minutes on 2 cores)
    .venv/bin/python -m benchmarks.sim_speed --quick    # fewer frames

1. Render: median wall time (and CPU time) of one RGB-D + label frame at 640x480 and 320x240,
   over poses along the auto survey path of viaduct_6.
2. Real-time factor: the robot follows the survey path with the physics at 240 Hz and takes a
   frame at 10 Hz (perception rate), simulation alone: RTF = sim time / wall time.
3. ORB keypoints (cv2.ORB_create(1000)) per 640x480 frame on column pixels, with the camera facing
   each face of each column from 1, 2 and 3 m, per world; the low-texture world must be harder.

The machine is shared: the load average is printed with the results.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from core.labels import Label
from robots.port import Pose2D
from sim.robot import SimRobot
from sim.survey import PathFollower, auto_survey_path
from sim.world import load_world, true_face_goals


def survey_poses(world_name: str, n: int) -> list[Pose2D]:
    """``n`` poses spread along a drive of the auto survey path (ground truth)."""
    world = load_world(world_name)
    robot = SimRobot(world, width=32, height=24)
    follower = PathFollower(auto_survey_path(world))
    poses = []
    while not follower.done and robot.now() < 600:
        robot.drive(*follower.command(robot.ground_truth_pose()))
        robot.step(0.1)
        poses.append(robot.ground_truth_pose())
    robot.close()
    idx = np.linspace(0, len(poses) - 1, n).astype(int)
    return [poses[i] for i in idx]


def bench_render(width: int, height: int, poses: list[Pose2D]) -> dict:
    robot = SimRobot("viaduct_6", width=width, height=height)
    robot.render(poses[0])  # build the renderer
    wall, cpu = [], []
    for p in poses:
        t0, c0 = time.perf_counter(), time.process_time()
        robot.render(p)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    robot.close()
    return {
        "width": width,
        "height": height,
        "frames": len(poses),
        "wall_ms_median": 1000 * float(np.median(wall)),
        "wall_ms_p90": 1000 * float(np.percentile(wall, 90)),
        "cpu_ms_median": 1000 * float(np.median(cpu)),
    }


def bench_rtf(width: int, height: int, sim_s: float) -> dict:
    """Drive the survey path for ``sim_s`` seconds, a frame at 10 Hz; RTF = sim / wall."""
    world = load_world("viaduct_6")
    robot = SimRobot(world, width=width, height=height)
    follower = PathFollower(auto_survey_path(world))
    robot.render(robot.ground_truth_pose())  # renderer built outside the timing
    frames = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while robot.now() < sim_s - 1e-9:
        robot.drive(*follower.command(robot.ground_truth_pose()))
        robot.step(0.1)
        if robot.get_frame() is not None:
            frames += 1
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    sim_time = robot.now()
    robot.close()
    return {
        "width": width,
        "height": height,
        "sim_s": sim_time,
        "wall_s": wall,
        "frames": frames,
        "rtf": sim_time / wall,
        "cpu_s": cpu,
        "cpu_s_per_sim_s": cpu / sim_time,
    }


def bench_orb(world_name: str, distances_m: tuple[float, ...]) -> dict:
    world = load_world(world_name)
    robot = SimRobot(world, width=640, height=480)
    orb = cv2.ORB_create(1000)  # type: ignore[attr-defined]
    on_column, total = [], []
    for d in distances_m:
        for g in true_face_goals(world, d):
            rgb, _, labels = robot.render(Pose2D(g.x, g.y, g.yaw))
            if (labels == Label.COLUMN).mean() < 0.05:
                continue  # goal blocked or the face out of view
            kps = orb.detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), None)
            uv = np.array([k.pt for k in kps]).reshape(-1, 2).round().astype(int)
            uv[:, 0] = uv[:, 0].clip(0, 639)
            uv[:, 1] = uv[:, 1].clip(0, 479)
            on_column.append(int((labels[uv[:, 1], uv[:, 0]] == Label.COLUMN).sum()))
            total.append(len(kps))
    robot.close()
    return {
        "world": world_name,
        "views": len(on_column),
        "column_kp_mean": float(np.mean(on_column)),
        "column_kp_min": int(np.min(on_column)),
        "all_kp_mean": float(np.mean(total)),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer frames and a shorter drive")
    ap.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    ap.add_argument("--parts", default="render,rtf,orb", help="subset of render,rtf,orb")
    args = ap.parse_args()
    n_frames = 15 if args.quick else 40
    sim_s = 20.0 if args.quick else 60.0
    load0 = os.getloadavg()[0]
    results: dict = {"cpus": os.cpu_count(), "load_before": load0}
    parts = set(args.parts.split(","))
    sizes = ((640, 480), (320, 240))
    if "render" in parts:
        poses = survey_poses("viaduct_6", n_frames)
        results["render"] = [bench_render(w, h, poses) for w, h in sizes]
    if "rtf" in parts:
        results["rtf"] = [bench_rtf(w, h, sim_s) for w, h in sizes]
    if "orb" in parts:
        worlds = ("viaduct_6", "skewed_6", "cluttered_6", "lowtexture_6")
        results["orb"] = [bench_orb(w, (1.0, 2.0, 3.0)) for w in worlds]
    results["load_after"] = os.getloadavg()[0]

    print(
        f"\n{results['cpus']} CPUs, load average {load0:.1f} before, "
        f"{results['load_after']:.1f} after\n"
    )
    if "render" in results:
        print("| frame | render wall ms (median / p90) | CPU ms (all threads) |")
        print("|---|---|---|")
        for r in results["render"]:
            print(
                f"| {r['width']}x{r['height']} | {r['wall_ms_median']:.1f} / "
                f"{r['wall_ms_p90']:.1f} | {r['cpu_ms_median']:.1f} |"
            )
    if "rtf" in results:
        print("\n| frame | drive, a frame at 10 Hz: RTF (sim s / wall s) | CPU s per sim s |")
        print("|---|---|---|")
        for f in results["rtf"]:
            print(
                f"| {f['width']}x{f['height']} | {f['rtf']:.2f}x "
                f"({f['sim_s']:.0f} / {f['wall_s']:.1f}) | {f['cpu_s_per_sim_s']:.3f} |"
            )
    if "orb" in results:
        print(
            "\n| world | views (faces x 1, 2, 3 m) | ORB keypoints on the column, mean (min) | all |"
        )
        print("|---|---|---|---|")
        for o in results["orb"]:
            print(
                f"| {o['world']} | {o['views']} | {o['column_kp_mean']:.0f} "
                f"({o['column_kp_min']}) | {o['all_kp_mean']:.0f} |"
            )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
