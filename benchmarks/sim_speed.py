"""Simulator figures: render time, real-time factor of a mission-like drive, ORB keypoints.

    .venv/bin/python -m benchmarks.sim_speed            # full run (a few minutes on 2 cores)
    .venv/bin/python -m benchmarks.sim_speed --quick    # fewer frames
    .venv/bin/python -m benchmarks.sim_speed --parts render --baseline COMMIT --rounds 3

1. Render: median wall time (and CPU time) of one RGB-D + label frame at 640x480 and 320x240,
   over poses along the auto survey path of viaduct_6, with the realistic sensor off (the ray
   cast alone) and on (ray cast + ``sim.sensor``, each pose with the robot's velocity there).
   With ``--baseline COMMIT`` the same poses are rendered by that commit's tree (extracted with
   ``git archive``) in runs alternating with this tree's, each run in its own process, so both
   see the same load; the table gives the median of the run medians and the ratio.
2. Real-time factor: the robot follows the survey path with the physics at 240 Hz and takes a
   frame at 10 Hz (perception rate), simulation alone: RTF = sim time / wall time.
3. ORB keypoints (cv2.ORB_create(1000)) per 640x480 frame on column pixels, with the camera facing
   each face of each column from 1, 2 and 3 m, per world; the low-texture world must be harder.

The machine is shared: the load average is printed with the results. ``--results DIR`` writes
``simulator.md`` and ``simulator.json`` there (docs/results).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from core.labels import Label
from robots.port import Pose2D
from sim.robot import SimParams, SimRobot
from sim.survey import PathFollower, auto_survey_path
from sim.world import load_world, true_face_goals


def survey_poses(world_name: str, n: int) -> list[Pose2D]:
    """``n`` poses spread along a drive of the auto survey path (ground truth)."""
    return [p for p, _ in survey_states(world_name, n)]


def survey_states(world_name: str, n: int) -> list[tuple[Pose2D, tuple[float, float]]]:
    """``n`` (pose, (v m/s, w rad/s)) spread along a drive of the auto survey path."""
    world = load_world(world_name)
    robot = SimRobot(world, width=32, height=24)
    follower = PathFollower(auto_survey_path(world))
    states = []
    while not follower.done and robot.now() < 600:
        robot.drive(*follower.command(robot.ground_truth_pose()))
        robot.step(0.1)
        states.append((robot.ground_truth_pose(), robot.velocity))
    robot.close()
    idx = np.linspace(0, len(states) - 1, n).astype(int)
    return [states[i] for i in idx]


_TIMER = r"""
import dataclasses, json, pickle, sys, time
import numpy as np
from sim.robot import SimRobot
try:
    from sim.robot import SimParams
except ImportError:  # a baseline tree from before the rename
    from sim.robot import SimOptions as SimParams
states, width, height, realism = pickle.load(open(sys.argv[1], "rb"))
names = {f.name for f in dataclasses.fields(SimParams)}
opts = SimParams(sensor_realism=realism) if "sensor_realism" in names else SimParams()
if realism and "sensor_realism" not in names:
    print(json.dumps(None)); sys.exit(0)
robot = SimRobot("viaduct_6", width=width, height=height, options=opts)
robot.render(states[0][0])
wall, cpu, frames = [], [], {}
for i, (pose, (v, w)) in enumerate(states):
    kw = {}
    if realism:
        kw = {"motion": robot._camera_motion(v, w, 0.0, 0.0), "t_s": 0.1 * i}
    t0, c0 = time.perf_counter(), time.process_time()
    out = robot.render(pose, **kw)
    wall.append(time.perf_counter() - t0)
    cpu.append(time.process_time() - c0)
    if len(sys.argv) > 2 and i < 5:
        for k, a in zip(("rgb", "depth", "labels"), out):
            frames[f"{k}{i}"] = a
robot.close()
if frames:
    np.savez(sys.argv[2], **frames)
print(json.dumps({"wall_ms": 1000 * float(np.median(wall)), "cpu_ms": 1000 * float(np.median(cpu)),
                  "wall_ms_p90": 1000 * float(np.percentile(wall, 90))}))
"""


def _tree_of(commit: str, into: Path) -> Path:
    """The files of ``commit`` (``git archive``) under ``into``."""
    root = Path(__file__).resolve().parents[1]
    tar = into / "tree.tar"
    with open(tar, "wb") as fh:
        subprocess.run(["git", "archive", commit], cwd=root, stdout=fh, check=True)
    with tarfile.open(tar) as t:
        t.extractall(into / "tree", filter="data")
    return into / "tree"


def _timed_run(tree: Path, states_file: Path, frames: Path | None = None) -> dict | None:
    """One render run in a fresh process with ``tree`` first on the import path (and the
    first poses' frames saved to ``frames``)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(
        [sys.executable, "-c", _TIMER, str(states_file)] + ([str(frames)] if frames else []),
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_render_alternating(
    states: list, sizes: tuple, baseline: str | None, rounds: int
) -> list[dict]:
    """Per frame size and sensor setting: the median over ``rounds`` runs of each run's median
    wall and CPU ms, this tree's and (with ``baseline``) that commit's, in alternating runs."""
    here = Path(__file__).resolve().parents[1]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base_tree = _tree_of(baseline, Path(tmp)) if baseline else None
        for width, height in sizes:
            for realism in (False, True):
                f = Path(tmp) / f"states_{width}_{realism}.pkl"
                f.write_bytes(pickle.dumps((states, width, height, realism)))
                runs: dict[str, list[dict]] = {"now": [], "base": []}
                shots = {who: Path(tmp) / f"frames_{who}_{width}_{realism}.npz" for who in runs}
                for k in range(rounds):
                    mine = _timed_run(here, f, shots["now"] if k == 0 else None)
                    if mine is not None:
                        runs["now"].append(mine)
                    if base_tree is not None:
                        r = _timed_run(base_tree, f, shots["base"] if k == 0 else None)
                        if r is not None:
                            runs["base"].append(r)
                row: dict = {"width": width, "height": height, "realism": realism}
                if all(p.exists() for p in shots.values()):
                    row["diff"] = frame_difference(*(dict(np.load(shots[w])) for w in runs))
                for who, rs in runs.items():
                    rs = [r for r in rs if r]
                    if rs:
                        row[who] = {
                            k: float(np.median([r[k] for r in rs]))
                            for k in ("wall_ms", "cpu_ms", "wall_ms_p90")
                        }
                        row[who]["runs"] = len(rs)
                rows.append(row)
    return rows


def frame_difference(now: dict, base: dict) -> dict:
    """How far this tree's frames are from the baseline's (the same poses, ``rgb<i>``,
    ``depth<i>``, ``labels<i>``): the colour's mean absolute difference (8-bit levels, all
    pixels and channels, the worst frame), the worst frame's share of pixels whose colour
    differs at all, the largest depth difference (m) and the worst share of changed labels."""
    n = sum(1 for k in now if k.startswith("rgb"))
    out = {"frames": n, "colour_mean_abs": 0.0, "colour_changed": 0.0}
    out |= {"depth_max_abs_m": 0.0, "labels_changed": 0.0}
    for i in range(n):
        d = np.abs(now[f"rgb{i}"].astype(np.int16) - base[f"rgb{i}"])
        out["colour_mean_abs"] = max(out["colour_mean_abs"], float(d.mean()))
        out["colour_changed"] = max(out["colour_changed"], float(d.any(-1).mean()))
        dz = np.abs(now[f"depth{i}"].astype(np.float64) - base[f"depth{i}"])
        out["depth_max_abs_m"] = max(out["depth_max_abs_m"], float(dz.max()))
        lab = float((now[f"labels{i}"] != base[f"labels{i}"]).mean())
        out["labels_changed"] = max(out["labels_changed"], lab)
    return out


def bench_coherent(states: list, width: int = 640, height: int = 480) -> dict:
    """The coherent cast (the renderer's default) against casting every ray, on the clean
    frames of ``states``' poses: the share of the rays Embree casts, and per frame (the worst)
    the pixels whose triangle or label differs, the largest depth difference (m), the colour's
    mean absolute difference (levels) and share of pixels changed."""
    from sim.render import RaycastRenderer

    robot = SimRobot("viaduct_6", width=width, height=height)
    robot.render(states[0][0])
    coherent = robot._renderer
    assert coherent is not None
    full = RaycastRenderer(coherent.mesh, coherent.atlas, coherent.K, cast_stride=1)
    rays = {"full": 0, "coherent": 0}
    out = {"frames": len(states), "triangles": 0, "labels": 0, "depth_max_abs_m": 0.0}
    out |= {"colour_mean_abs": 0.0, "colour_changed": 0.0}
    for pose, _ in states:
        T = pose.T() @ robot.T_base_cam_at(0.0)
        o, R = T[:3, 3].astype(np.float32), T[:3, :3].astype(np.float32)
        to_cast = coherent._floor(float(o[2]), R)["up"] | coherent._floor_occluders(o, R)
        cast = np.flatnonzero(to_cast)
        rays["full"] += len(cast)
        ids = full._cast(cast, o, R)[1].copy()
        ids2 = coherent._cast_coherent(to_cast, o, R)[1][cast]
        out["triangles"] = max(out["triangles"], int((ids != ids2).sum()))
        rgb1, d1, l1 = full.render(T)
        rgb2, d2, l2 = coherent.render(T)
        rays["coherent"] += coherent.rays_cast
        out["labels"] = max(out["labels"], int((l1 != l2).sum()))
        dz = float(np.abs(d1.astype(np.float64) - d2).max())
        out["depth_max_abs_m"] = max(out["depth_max_abs_m"], dz)
        dc = np.abs(rgb1.astype(np.int16) - rgb2)
        out["colour_mean_abs"] = max(out["colour_mean_abs"], float(dc.mean()))
        out["colour_changed"] = max(out["colour_changed"], float(dc.any(-1).mean()))
    out["ray_share"] = rays["coherent"] / rays["full"]
    full.close()
    robot.close()
    return out


def bench_rtf(width: int, height: int, sim_s: float, realism: bool = True) -> dict:
    """Drive the survey path for ``sim_s`` seconds, a frame at 10 Hz; RTF = sim / wall."""
    world = load_world("viaduct_6")
    robot = SimRobot(world, width=width, height=height, options=SimParams(sensor_realism=realism))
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
        "realism": realism,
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


def _render_table(rows: list[dict], baseline: str | None) -> str:
    head = "| frame | realistic sensor | this tree: wall ms median (p90) | CPU ms |"
    sep = "|---|---|---|---|"
    if baseline:
        head += f" `{baseline}`: wall ms | CPU ms | wall ratio | CPU ratio |"
        sep += "---|---|---|---|"
    lines = [head, sep]
    for r in rows:
        now = r["now"]
        line = (
            f"| {r['width']}x{r['height']} | {'on' if r['realism'] else 'off'} | "
            f"{now['wall_ms']:.1f} ({now['wall_ms_p90']:.1f}) | {now['cpu_ms']:.1f} |"
        )
        if baseline:
            base = r.get("base")
            if base:
                line += (
                    f" {base['wall_ms']:.1f} | {base['cpu_ms']:.1f} | "
                    f"{now['wall_ms'] / base['wall_ms']:.2f} | {now['cpu_ms'] / base['cpu_ms']:.2f} |"
                )
            else:
                line += " – | – | – | – |"
        lines.append(line)
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer frames and a shorter drive")
    ap.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    ap.add_argument("--parts", default="render,rtf,orb", help="subset of render,coherent,rtf,orb")
    ap.add_argument("--baseline", default=None, help="commit to re-measure the render against")
    ap.add_argument("--rounds", type=int, default=3, help="alternating render runs per tree")
    ap.add_argument("--frames", type=int, default=None, help="render poses (default 40, quick 15)")
    ap.add_argument("--results", type=Path, default=None, help="write simulator.md/.json here")
    args = ap.parse_args()
    if args.rounds < 1 or (args.frames is not None and args.frames < 1):
        print(f"--rounds {args.rounds} / --frames {args.frames}: must be >= 1", file=sys.stderr)
        return 2
    n_frames = args.frames or (15 if args.quick else 40)
    sim_s = 20.0 if args.quick else 60.0
    load0 = os.getloadavg()[0]
    results: dict = {"cpus": os.cpu_count(), "load_before": load0, "baseline": args.baseline}
    parts = set(args.parts.split(","))
    sizes = ((640, 480), (320, 240))
    if "render" in parts:
        states = survey_states("viaduct_6", n_frames)
        results["render"] = bench_render_alternating(states, sizes, args.baseline, args.rounds)
    if "coherent" in parts:
        results["coherent"] = bench_coherent(survey_states("viaduct_6", n_frames))
    if "rtf" in parts:
        results["rtf"] = [
            bench_rtf(w, h, sim_s, realism) for w, h in sizes for realism in (False, True)
        ]
    if "orb" in parts:
        worlds = ("viaduct_6", "skewed_6", "cluttered_6", "lowtexture_6")
        results["orb"] = [bench_orb(w, (1.0, 2.0, 3.0)) for w in worlds]
    results["load_after"] = os.getloadavg()[0]

    body = [
        f"{results['cpus']} CPUs, load average {load0:.1f} before, "
        f"{results['load_after']:.1f} after: the machine is shared, wall times are upper "
        "bounds; CPU time (all threads) is the steadier figure."
    ]
    if "render" in results:
        body.append(
            f"\n## Render time per frame\n\nviaduct_6, {n_frames} poses along the auto survey "
            f"path, {args.rounds} runs per tree in separate processes"
            + (", alternating with the baseline" if args.baseline else "")
            + "; median of the run medians. Sensor on: ray cast + `sim.sensor` with each pose's "
            "velocity on the survey (motion blur, rolling shutter).\n\n"
            + _render_table(results["render"], args.baseline)
        )
    diffs = [r for r in results.get("render", []) if "diff" in r]
    if diffs:
        lines = [
            f"\n## Frames against `{args.baseline}`\n\nThe first poses' frames of both trees "
            "(the realistic sensor's, when on, with the same seed), worst frame of each.\n",
            "| frame | realistic sensor | frames | colour: mean abs diff (levels) | pixels "
            "changed | depth: max abs diff (m) | labels changed |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in diffs:
            d = r["diff"]
            lines.append(
                f"| {r['width']}x{r['height']} | {'on' if r['realism'] else 'off'} | "
                f"{d['frames']} | {d['colour_mean_abs']:.4f} | {100 * d['colour_changed']:.2f} % | "
                f"{d['depth_max_abs_m']:.2g} | {100 * d['labels_changed']:.3f} % |"
            )
        body.append("\n".join(lines))
    if "coherent" in results:
        c = results["coherent"]
        body.append(
            "\n## Coherent cast against the full cast\n\n"
            f"viaduct_6, 640x480 clean frames at the {c['frames']} render poses, "
            "`RaycastRenderer(cast_stride=2)` (the default) against `cast_stride=1` (every ray "
            "cast); per frame the worst.\n\n"
            "| rays cast (share of the full cast's) | triangles differing (pixels) | labels "
            "differing (pixels) | depth: max abs diff (m) | colour: mean abs diff (levels) | "
            "pixels changed |\n|---|---|---|---|---|---|\n"
            f"| {100 * c['ray_share']:.1f} % | {c['triangles']} | {c['labels']} | "
            f"{c['depth_max_abs_m']:.2g} | {c['colour_mean_abs']:.4f} | "
            f"{100 * c['colour_changed']:.3f} % |"
        )
    if "rtf" in results:
        lines = [
            "\n## Real-time factor\n\nThe survey path driven for "
            f"{sim_s:.0f} s of robot time, physics at 240 Hz, a frame at 10 Hz.\n",
            "| frame | realistic sensor | RTF (sim s / wall s) | CPU s per sim s |",
            "|---|---|---|---|",
        ]
        for f in results["rtf"]:
            lines.append(
                f"| {f['width']}x{f['height']} | {'on' if f['realism'] else 'off'} | "
                f"{f['rtf']:.2f}x ({f['sim_s']:.0f} / {f['wall_s']:.1f}) | "
                f"{f['cpu_s_per_sim_s']:.3f} |"
            )
        body.append("\n".join(lines))
    if "orb" in results:
        lines = [
            "\n## Texture for visual SLAM\n\nORB keypoints (`cv2.ORB_create(1000)`) per "
            "640x480 frame, the camera facing every face from 1, 2 and 3 m.\n",
            "| world | views | ORB keypoints on the column, mean (min) | all |",
            "|---|---|---|---|",
        ]
        for o in results["orb"]:
            lines.append(
                f"| {o['world']} | {o['views']} | {o['column_kp_mean']:.0f} "
                f"({o['column_kp_min']}) | {o['all_kp_mean']:.0f} |"
            )
        body.append("\n".join(lines))
    text = "\n".join(body)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    if args.results:
        from executive.io.provenance import write_result

        intro = (
            "How the simulator works: [../simulator.md](../simulator.md). "
            "Target: <= 40 ms per 640x480 frame with the realistic sensor on.\n\n"
        )
        j, m = write_result("simulator", results, "Results: simulator", intro + text, args.results)
        print(f"wrote {j} and {m}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
