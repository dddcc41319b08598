"""Image-to-cmd_vel latency through ROS 2 (two processes over DDS on loopback).

The robot side (this process) publishes 30 Hz colour + aligned depth + camera_info + odom, as the
RealSense and TurtleBot3 drivers do, with a frame code in pixel (0, 0); the executive side (a
child process) runs ``Ros2Robot`` in the mission loop shape — ``step(dt)``, ``get_frame()``, the
per-frame work, ``drive(v)`` with ``v`` carrying the frame code — and the robot side times each
``/cmd_vel`` against the publication of the frame it answers.

    .venv/bin/python -m benchmarks.ros_latency                    # dt 0.1 s (the runner's tick)
    .venv/bin/python -m benchmarks.ros_latency --dt 0.0333 --work perception --json out.json

``--work perception`` adds the mission's per-frame perception (segmentation + SLAM tracking) on
frames rendered by the simulator; ``none`` measures the ROS path alone.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from core.camera import RgbdFrame

ROOT = Path(__file__).resolve().parents[1]

CODES = 200
"""Frame k is answered with v = (k % CODES) / 1000 m/s (below the Burger's 0.22 m/s)."""


def sim_frames(n: int, width: int, height: int) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """``n`` frames rendered by the simulator on viaduct_2 while turning (None without sim)."""
    try:
        from sim.robot import SimRobot
    except Exception:
        return None
    robot = SimRobot("viaduct_2", seed=0, width=width, height=height)
    out: list[tuple[np.ndarray, np.ndarray]] = []
    robot.drive(0.1, 0.4)
    while len(out) < n:
        robot.step(1.0 / 30.0)
        f = robot.get_frame()
        if f is not None:
            out.append((f.rgb, f.depth_m))
    robot.close()
    return out


def executive(args: argparse.Namespace) -> int:
    """The child: the mission loop on Ros2Robot with optional perception work per frame."""
    from robots.ros2.driver import Ros2Config, Ros2Robot

    robot = Ros2Robot(Ros2Config(domain_id=args.domain, setup_timeout_s=20.0))
    robot.setup()
    work = None
    if args.work == "perception":
        from perception.segmentation import make_segmenter
        from perception.slam import Slam

        seg = make_segmenter("model")
        slam = Slam(robot.intrinsics, T_base_cam=robot.T_base_cam)

        def work(frame: RgbdFrame) -> None:
            seg.segment(frame)
            slam.track(frame, robot.get_odometry().pose)

    print("READY", flush=True)
    end = time.monotonic() + args.seconds + 5.0
    try:
        while time.monotonic() < end:
            robot.step(args.dt)
            frame = robot.get_frame()
            if frame is None:
                continue
            if work is not None:
                work(frame)
            code = int(frame.rgb[0, 0, 0]) % CODES
            robot.drive(code / 1000.0, 0.0)
    finally:
        robot.close()
    return 0


def measure(args: argparse.Namespace) -> dict[str, object]:
    from robots.ros2.testing import TopicProbe

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    w, h = args.width, args.height
    frames = sim_frames(30, w, h) if args.work == "perception" else None
    probe = TopicProbe(domain_id=args.domain, width=w, height=h)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain))
    cmd = [sys.executable, __file__, "--role", "executive", "--dt", str(args.dt),
           "--work", args.work, "--domain", str(args.domain), "--seconds", str(args.seconds)]  # fmt: skip
    child = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    published: dict[int, list[float]] = {}
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    depth_mm = np.full((h, w), 1500, np.uint16)
    k = 0
    t_start = None
    try:
        period = 1.0 / 30.0
        next_t = time.monotonic()
        deadline = time.monotonic() + args.seconds + 30.0
        while time.monotonic() < deadline:
            if frames is not None:
                rgb, depth = frames[k % len(frames)]
                rgb = rgb.copy()
                dmm = np.rint(depth * 1000).astype(np.uint16)
            else:
                rgb, dmm = base.copy(), depth_mm
            rgb[0, 0, 0] = k % CODES
            wall = time.time()
            probe.publish_sensors(wall, rgb=rgb, depth_mm=dmm)
            published.setdefault(k % CODES, []).append(wall)
            k += 1
            if t_start is None and any(c.v > 0 for c in probe.commands()):
                t_start = time.monotonic()  # the executive is up: the measured window starts
            if t_start is not None and time.monotonic() - t_start > args.seconds:
                break
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
    finally:
        child.wait(timeout=30)
        probe.close()
    lat = []
    for c in probe.commands():
        code = int(round(c.v * 1000))
        if c.v <= 0 or code not in published:
            continue
        sent = [t for t in published[code] if t <= c.wall]
        if sent:
            lat.append(c.wall - sent[-1])
    lat_ms = np.array(lat) * 1e3
    return {
        "dt_s": args.dt,
        "work": args.work,
        "resolution": f"{w}x{h}",
        "frames_published": k,
        "commands_matched": len(lat),
        "median_ms": round(float(np.median(lat_ms)), 1) if lat else None,
        "p90_ms": round(float(np.percentile(lat_ms, 90)), 1) if lat else None,
        "max_ms": round(float(lat_ms.max()), 1) if lat else None,
        "load_avg_1min": round(os.getloadavg()[0], 1),
        "cpus": os.cpu_count(),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--role", choices=("robot", "executive"), default="robot")
    ap.add_argument("--dt", type=float, default=0.1, help="mission tick on the robot clock (s)")
    ap.add_argument("--work", choices=("none", "perception"), default="none")
    ap.add_argument("--seconds", type=float, default=15.0, help="measured window (s)")
    ap.add_argument("--domain", type=int, default=88, help="ROS_DOMAIN_ID for both processes")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--json", type=Path, default=None, help="write the result here")
    args = ap.parse_args()
    if args.role == "executive":
        return executive(args)
    result = measure(args)
    print(json.dumps(result))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
    ok = result["median_ms"] is not None and float(result["median_ms"]) <= 100.0  # type: ignore[arg-type]
    print(f"median image-to-cmd_vel latency {result['median_ms']} ms (target <= 100 ms): "
          + ("met" if ok else "missed"))  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
