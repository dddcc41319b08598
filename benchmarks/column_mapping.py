"""Column-mapping benchmarks (figures in docs/results/mapping.md).

    python -m benchmarks.column_mapping                 # synthetic survey + box fit vs Open3D (minutes)
    python -m benchmarks.column_mapping synthetic       # viaduct_6 columns, ground-truth-sampled points
    python -m benchmarks.column_mapping fit             # fit_box vs Open3D's minimal oriented box
    python -m benchmarks.column_mapping sim --segmenters oracle,model   # SimRobot + SLAM + seg + mapper

``synthetic``: the viaduct_6 columns from the world file, map points sampled on their faces and
on the floor (50k in all, 1 cm noise), observed along the auto survey path with 90 % correct
labels (the paper's column accuracy). ``sim``: the real pipeline, SimRobot driven along
``sim.survey.auto_survey_path`` by the ground-truth follower, every ``--every``-th frame through
``perception.slam.Slam``, a segmenter and ``ColumnMapper``; boxes are compared with the world
file through the robot's true start pose (map frame = base_footprint at the start).

Per-frame cost of ``ColumnMapper.update`` is reported as wall time and as thread CPU time (the
machine is shared; CPU time is what the mapper itself spends).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from executive.io.tum import write_trajectory
from mapping import ColumnMapper
from mapping.boxes import Box, fit_box
from mapping.dense import DepthPoints, mix_ids, mix_points
from mapping.parametric_map import MapEvent
from mapping.synthetic import SyntheticSurvey, TrueColumn, sample_column

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Evaluation:
    found: int
    n_true: int
    false: int
    center_err_m: list[float]
    size_err: list[float]
    yaw_err_deg: list[float]

    def row(self) -> dict:
        def med(v: list[float]) -> float:
            return float(np.median(v)) if v else float("nan")

        def mx(v: list[float]) -> float:
            return float(np.max(v)) if v else float("nan")

        return {
            "found": f"{self.found}/{self.n_true}",
            "false": self.false,
            "center_median_cm": round(100 * med(self.center_err_m), 2),
            "center_max_cm": round(100 * mx(self.center_err_m), 2),
            "size_median_pct": round(100 * med(self.size_err), 2),
            "size_max_pct": round(100 * mx(self.size_err), 2),
            "yaw_median_deg": round(med(self.yaw_err_deg), 2),
            "yaw_max_deg": round(mx(self.yaw_err_deg), 2),
        }


def to_world(box: Box, start_xy_yaw: tuple[float, float, float]) -> Box:
    """A map-frame box in the world frame, the map being base_footprint at the start pose."""
    x0, y0, yaw0 = start_xy_yaw
    c, s = np.cos(yaw0), np.sin(yaw0)
    center = np.array([[c, -s], [s, c]]) @ box.center_xy + [x0, y0]
    return Box(center, box.size.copy(), box.yaw_rad + yaw0, box.z_min, box.z_max, box.n_points)


def evaluate(boxes: list[Box], truth: list[TrueColumn], match_m: float = 1.0) -> Evaluation:
    """Match boxes (world frame) to true columns one to one by centre distance (< match_m)."""
    pairs = []
    for i, b in enumerate(boxes):
        for j, t in enumerate(truth):
            d = float(np.hypot(b.center_xy[0] - t.x, b.center_xy[1] - t.y))
            if d < match_m:
                pairs.append((d, i, j))
    pairs.sort()
    used_b: set[int] = set()
    used_t: set[int] = set()
    ce, se, ye = [], [], []
    for d, i, j in pairs:
        if i in used_b or j in used_t:
            continue
        used_b.add(i)
        used_t.add(j)
        t = truth[j]
        b = boxes[i].aligned_to(t.yaw_rad)
        ce.append(d)
        se.append(float(np.max(np.abs(b.size - [t.width, t.depth]) / [t.width, t.depth])))
        dy = (b.yaw_rad - t.yaw_rad + np.pi / 4) % (np.pi / 2) - np.pi / 4
        ye.append(float(abs(np.rad2deg(dy))))
    return Evaluation(len(used_t), len(truth), len(boxes) - len(used_b), ce, se, ye)


def rigid_align(boxes: list[Box], truth: list[TrueColumn], match_m: float) -> list[Box]:
    """The boxes moved by the least-squares 2-D rotation + translation (Kabsch) that takes the
    centres paired by ``evaluate`` onto the true centres; unchanged with fewer than two pairs."""
    pairs = []
    for b in boxes:
        d = [float(np.hypot(*(b.center_xy - (t.x, t.y)))) for t in truth]
        j = int(np.argmin(d)) if d else -1
        if j >= 0 and d[j] < match_m:
            pairs.append((b.center_xy, np.array([truth[j].x, truth[j].y])))
    if len(pairs) < 2:
        return boxes
    p = np.array([a for a, _ in pairs])
    q = np.array([b for _, b in pairs])
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    u, _, vt = np.linalg.svd((p - pc).T @ (q - qc))
    r = (u @ vt).T
    if np.linalg.det(r) < 0:  # a reflection is not a drift
        u[:, -1] *= -1
        r = (u @ vt).T
    dyaw = float(np.arctan2(r[1, 0], r[0, 0]))
    return [
        Box(
            r @ (b.center_xy - pc) + qc,
            b.size.copy(),
            b.yaw_rad + dyaw,
            b.z_min,
            b.z_max,
            b.n_points,
        )
        for b in boxes
    ]


def timing_row(wall_ms: np.ndarray, cpu_ms: np.ndarray) -> dict:
    return {
        "frames": len(wall_ms),
        "wall_median_ms": round(float(np.median(wall_ms)), 3),
        "wall_p95_ms": round(float(np.percentile(wall_ms, 95)), 3),
        "wall_max_ms": round(float(np.max(wall_ms)), 1),
        "cpu_median_ms": round(float(np.median(cpu_ms)), 3),
        "cpu_p95_ms": round(float(np.percentile(cpu_ms, 95)), 3),
        "cpu_mean_ms": round(float(np.mean(cpu_ms)), 3),
    }


def true_columns(world) -> list[TrueColumn]:
    return [TrueColumn(c.x, c.y, c.width, c.depth, c.yaw_rad, c.height) for c in world.columns]


def survey_positions(world, step_m: float) -> np.ndarray:
    """(F, 2) positions every ``step_m`` along the auto survey path, from the robot start."""
    from sim.survey import auto_survey_path

    pts = [(world.robot.x, world.robot.y)] + [(w.x, w.y) for w in auto_survey_path(world)]
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(np.ceil(np.hypot(b[0] - a[0], b[1] - a[1]) / step_m)))
        out += [np.array(a) + (np.array(b) - a) * k / n for k in range(n)]
    return np.array(out)


def run_synthetic(args: argparse.Namespace) -> dict:
    from sim.world import load_world

    world = load_world(args.world)
    truth = true_columns(world)
    path = survey_positions(world, step_m=0.018)  # 0.18 m/s at 10 frames/s
    n_col = 0
    survey = SyntheticSurvey(truth, path[:1], n_background=0, seed=args.seed)
    n_col = len(survey.ids)
    survey = SyntheticSurvey(
        truth,
        path,
        n_background=int((args.points - n_col) * 1.2),
        seed=args.seed,
        label_accuracy=0.9,
    )
    keep = np.arange(min(args.points, len(survey.ids)))
    mapper = ColumnMapper()
    wall, cpu = [], []
    frames = range(0, len(path), max(1, len(path) // args.frames) if args.frames else 1)
    for i in frames:
        obs, labels, vp = survey.frame(i)
        obs_keep = obs < len(keep)
        t0, c0 = time.perf_counter(), time.thread_time()
        mapper.update(
            obs[obs_keep], labels[obs_keep], survey.ids[keep], survey.xyz[keep], viewpoint_xy=vp
        )
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    mapper.flush()
    ev = evaluate([e.box for e in mapper.columns()], truth)
    return {
        "source": "synthetic (ground-truth-sampled points)",
        "world": args.world,
        "map_points": int(len(keep)),
        "column_points": int(n_col),
        **ev.row(),
        **timing_row(np.array(wall) * 1e3, np.array(cpu) * 1e3),
    }


def run_fit(args: argparse.Namespace) -> dict:
    """fit_box vs Open3D's get_minimal_oriented_bounding_box on random partial noisy boxes."""
    import open3d as o3d

    rng = np.random.default_rng(args.seed)
    res: dict[str, list] = {"ours": [], "open3d": []}
    times: dict[str, list] = {"ours": [], "open3d": []}
    for _ in range(args.trials):
        (x, y), (width, depth) = rng.uniform(-5, 5, 2), rng.uniform(0.5, 1.5, 2)
        col = TrueColumn(float(x), float(y), float(width), float(depth), rng.uniform(-np.pi, np.pi))
        first, n_faces = int(rng.integers(4)), int(rng.integers(2, 5))
        faces = [(first + k) % 4 for k in range(n_faces)]
        pts = sample_column(col, faces, rng, density_per_m2=150.0, noise_m=0.01)
        out = np.column_stack(
            [
                rng.uniform(-0.3, 0.3, (len(pts) // 50, 2)) + [col.x, col.y],
                rng.uniform(0, 2.5, len(pts) // 50),
            ]
        )
        pts = np.concatenate([pts, out])
        t0 = time.perf_counter()
        box = fit_box(pts)
        times["ours"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        obb = pcd.get_minimal_oriented_bounding_box()
        times["open3d"].append(time.perf_counter() - t0)
        R, ext, c = np.asarray(obb.R), np.asarray(obb.extent), np.asarray(obb.center)
        up = int(np.argmax(np.abs(R[2])))
        horiz = [k for k in range(3) if k != up]
        yaw = float(np.arctan2(R[1, horiz[0]], R[0, horiz[0]]))
        o3d_box = Box(c[:2].copy(), ext[horiz].copy(), yaw, 0.0, 1.0)
        for name, b in (("ours", box), ("open3d", o3d_box)):
            if b is None:
                res[name].append((np.nan, np.nan, np.nan))
                continue
            ev = evaluate([b], [col])
            res[name].append(
                (ev.center_err_m[0], ev.size_err[0], ev.yaw_err_deg[0])
                if ev.found
                else (np.nan,) * 3
            )
    rows = {}
    for name in res:
        e = np.array(res[name], dtype=float)
        rows[name] = {
            "trials": args.trials,
            "no_box": int(np.isnan(e[:, 0]).sum()),
            "center_median_cm": round(100 * float(np.nanmedian(e[:, 0])), 2),
            "center_p95_cm": round(100 * float(np.nanpercentile(e[:, 0], 95)), 2),
            "size_median_pct": round(100 * float(np.nanmedian(e[:, 1])), 2),
            "size_p95_pct": round(100 * float(np.nanpercentile(e[:, 1], 95)), 2),
            "yaw_median_deg": round(float(np.nanmedian(e[:, 2])), 2),
            "yaw_p95_deg": round(float(np.nanpercentile(e[:, 2], 95)), 2),
            "ms_per_fit": round(1e3 * float(np.median(times[name])), 2),
        }
    return rows


class GtPointMap:
    """SLAM stand-in with the true camera pose: ORB keypoints with valid depth, back-projected
    and given persistent ids by a 3 cm voxel hash (isolates mapping + segmentation from SLAM)."""

    def __init__(self, start_xy_yaw: tuple[float, float, float], voxel_m: float = 0.03) -> None:
        import cv2

        x0, y0, yaw0 = start_xy_yaw
        c, s = np.cos(yaw0), np.sin(yaw0)
        T_world_map = np.eye(4)
        T_world_map[:2, :2] = [[c, -s], [s, c]]
        T_world_map[:2, 3] = [x0, y0]
        self.T_map_world = np.linalg.inv(T_world_map)
        self.voxel_m = voxel_m
        self._orb = cv2.ORB_create(1000)  # type: ignore[attr-defined]
        self._cv2 = cv2
        self._index: dict[tuple[int, int, int], int] = {}
        self._sum = np.zeros((0, 3))
        self._n = np.zeros(0)

    def track(self, frame, T_world_cam: np.ndarray):
        """(ids, pixels (N, 2), T_map_cam) of one frame."""
        gray = self._cv2.cvtColor(frame.rgb, self._cv2.COLOR_RGB2GRAY)
        kps = self._orb.detect(gray, None)
        uv = np.array([k.pt for k in kps], dtype=float).reshape(-1, 2)
        ui, vi = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        z = frame.depth_m[vi, ui] if len(uv) else np.zeros(0)
        ok = (z > 0.15) & (z < 8.0)
        uv, z = uv[ok], z[ok]
        K = frame.intrinsics
        cam = np.column_stack([(uv[:, 0] - K.cx) / K.fx * z, (uv[:, 1] - K.cy) / K.fy * z, z])
        T_map_cam = self.T_map_world @ T_world_cam
        xyz = cam @ T_map_cam[:3, :3].T + T_map_cam[:3, 3]
        keys = np.floor(xyz / self.voxel_m).astype(np.int64)
        ids = np.empty(len(keys), dtype=np.int64)
        for i, key in enumerate(map(tuple, keys.tolist())):
            pid = self._index.get(key)
            if pid is None:
                pid = len(self._index)
                self._index[key] = pid
            ids[i] = pid
        if len(self._index) > len(self._n):
            extra = len(self._index) - len(self._n)
            self._sum = np.concatenate([self._sum, np.zeros((extra, 3))])
            self._n = np.concatenate([self._n, np.zeros(extra)])
        np.add.at(self._sum, ids, xyz)
        np.add.at(self._n, ids, 1.0)
        return ids, uv, T_map_cam

    def map_points(self) -> tuple[np.ndarray, np.ndarray]:
        seen = self._n > 0
        return np.flatnonzero(seen), self._sum[seen] / self._n[seen, None]


def parse_assignment(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE read as YAML (numbers, true/false, null), for --slam-param."""
    import yaml

    from perception.slam import SlamParams

    key, sep, value = text.partition("=")
    fields = {f.name for f in dataclasses.fields(SlamParams)}
    if not sep or key not in fields:
        raise SystemExit(f"--slam-param {text!r}: expected KEY=VALUE with KEY a SlamParams field")
    return key, yaml.safe_load(value)


def run_sim(args: argparse.Namespace) -> dict:
    from perception.segmentation import make_segmenter
    from perception.slam import Slam, SlamParams, TrackingState
    from perception.slam.metrics import heading_error_deg
    from sim.robot import SimRobot
    from sim.survey import PathFollower, auto_survey_path
    from sim.world import load_world

    world = load_world(args.world)
    truth = true_columns(world)
    robot = SimRobot(world, seed=args.seed, width=args.width, height=args.height)
    start = robot.start_pose_world
    gt_map = GtPointMap((start.x, start.y, start.yaw)) if args.slam == "gt" else None
    overrides: dict[str, Any] = dict(parse_assignment(a) for a in args.slam_param)
    params = dataclasses.replace(SlamParams(compass=args.compass), **overrides)
    slam = Slam(robot.intrinsics, params, T_base_cam=robot.T_base_cam)
    segmenters = {}
    for kind in args.segmenters.split(","):
        try:
            segmenters[kind] = make_segmenter(kind)
        except (FileNotFoundError, ValueError) as exc:
            print(f"segmenter {kind}: skipped ({exc})", flush=True)
    mappers = {k: ColumnMapper() for k in segmenters}
    # the mission's depth voxels (mapping.dense), one set per segmenter (their labels differ)
    dense = {k: DepthPoints() for k in segmenters} if args.dense and gt_map is None else {}
    timings: dict[str, tuple[list, list]] = {k: ([], []) for k in segmenters}
    follower = PathFollower(auto_survey_path(world))
    dt = 1.0 / robot.rate_hz
    step = 0
    n_frames = 0
    lost = 0
    slam_errors: list[str] = []
    # camera drift: SLAM pose against the true one, both in the map frame (base at the start)
    c0, s0 = np.cos(start.yaw), np.sin(start.yaw)
    T_world_map = np.array(
        [[c0, -s0, 0, start.x], [s0, c0, 0, start.y], [0, 0, 1, 0], [0, 0, 0, 1]], float
    )
    T_map_world = np.linalg.inv(T_world_map)
    drift_xy: list[float] = []
    drift_yaw: list[float] = []
    trajectories: tuple[list, list] = ([], [])  # SLAM, truth: (stamp, T_map_cam), map frame
    t_start = time.perf_counter()
    try:
        while not follower.done and n_frames < args.max_frames:
            if time.perf_counter() - t_start > args.time_limit_s:
                print(f"  time limit: stopped after {n_frames} frames", flush=True)
                break
            if step % args.every == 0:
                frame = robot.get_frame()
                if frame is not None:
                    odom = robot.get_odometry().pose
                    n_frames += 1
                    if gt_map is not None:
                        point_ids, pixels, T_map_cam = gt_map.track(
                            frame, robot.last_frame_T_world_cam()
                        )
                        ok = True
                    else:
                        try:
                            track = slam.track(frame, odom)
                        except IndexError as exc:  # reported as slam_errors
                            slam_errors.append(f"frame {n_frames}: {exc}")
                            step += 1
                            robot.step(dt)
                            continue
                        ok = track.state == TrackingState.OK and track.T_map_cam is not None
                        point_ids, pixels, T_map_cam = (
                            track.point_ids,
                            track.pixels,
                            track.T_map_cam,
                        )
                    if not ok:
                        lost += 1
                    else:
                        if gt_map is None:
                            T_true = T_map_world @ robot.last_frame_T_world_cam()
                            drift_xy.append(float(np.hypot(*(T_map_cam[:2, 3] - T_true[:2, 3]))))
                            drift_yaw.append(float(heading_error_deg(T_map_cam, T_true)))
                            for poses, T in zip(trajectories, (T_map_cam, T_true)):
                                poses.append((frame.t, np.asarray(T, float)))
                        if gt_map is not None:
                            map_ids, map_xyz = gt_map.map_points()
                            culled = None
                        else:
                            map_ids, map_xyz = slam.map_points()
                            culled = slam.pop_culled_ids()
                        vp = T_map_cam[:2, 3]
                        uv = np.round(pixels).astype(int)
                        u = np.clip(uv[:, 0], 0, frame.depth_m.shape[1] - 1)
                        v = np.clip(uv[:, 1], 0, frame.depth_m.shape[0] - 1)
                        for kind, seg in segmenters.items():
                            label_image = seg.segment(frame)
                            ids, labels = point_ids, label_image[v, u]
                            all_ids, all_xyz, gone = map_ids, map_xyz, culled
                            if kind in dense:  # as behaviors/perception.py does
                                if track.keyframe_corrections is not None:
                                    dense[kind].move(track.keyframe_corrections)
                                d_ids, d_labels = dense[kind].observe(
                                    frame.depth_m,
                                    label_image,
                                    T_map_cam,
                                    frame.intrinsics,
                                    keyframe=track.keyframe,
                                )
                                ids, labels = mix_points(point_ids, labels, d_ids, d_labels)
                                all_ids, all_xyz = mix_points(
                                    map_ids, map_xyz, *dense[kind].points()
                                )
                                slam_culled = np.zeros(0, np.int64) if culled is None else culled
                                gone = mix_ids(slam_culled, np.zeros(0, np.int64))
                            t0, c0 = time.perf_counter(), time.thread_time()
                            mappers[kind].update(
                                ids,
                                labels,
                                all_ids,
                                all_xyz,
                                culled_ids=gone,
                                viewpoint_xy=vp,
                            )
                            if kind in dense and track.map_corrected:
                                mappers[kind].flush()
                            timings[kind][1].append(time.thread_time() - c0)
                            timings[kind][0].append(time.perf_counter() - t0)
                    if n_frames % 200 == 0:
                        print(
                            f"  frame {n_frames}, {time.perf_counter() - t_start:.0f} s, "
                            f"map {len((gt_map or slam).map_points()[0])} points, columns "
                            + ", ".join(f"{k}: {len(m.columns())}" for k, m in mappers.items()),
                            flush=True,
                        )
            v_cmd, w_cmd = follower.command(robot.ground_truth_pose())
            robot.drive(v_cmd, w_cmd)
            robot.step(dt)
            step += 1
        map_ids, map_xyz = (gt_map or slam).map_points()
        rows = {}
        if args.save is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            for name, poses in zip(("slam_trajectory.txt", "groundtruth.txt"), trajectories):
                stamps = np.array([p[0] for p in poses])
                write_trajectory(args.save / name, stamps, np.array([p[1] for p in poses]))
        for kind, mapper in mappers.items():
            all_ids, all_xyz = map_ids, map_xyz
            if kind in dense:
                all_ids, all_xyz = mix_points(map_ids, map_xyz, *dense[kind].points())
            mapper.update(np.zeros(0, np.int64), np.zeros(0, np.uint8), all_ids, all_xyz)
            mapper.flush()
            boxes = [to_world(e.box, (start.x, start.y, start.yaw)) for e in mapper.columns()]
            ev = evaluate(boxes, truth)
            aligned = evaluate(rigid_align(boxes, truth, 1.5), truth, 1.5).row()
            wall, cpu = timings[kind]
            rows[kind] = {
                "source": f"sim + {'true-pose points' if gt_map else 'SLAM'}"
                + (" + compass" if args.compass and not gt_map else "")
                + (" + depth voxels" if kind in dense else "")
                + f" + {kind} segmenter",
                "compass_corrections": slam.stats.get("compass_corrections", 0),
                "loops": {  # tries / matches / already consistent / applied
                    k: slam.stats.get(k, 0)
                    for k in ("loop_tries", "loop_matches", "loop_consistent", "loops")
                },
                "world": args.world,
                "frames_processed": n_frames,
                "slam_lost_frames": lost,
                "slam_errors": len(slam_errors),
                "slam_error_first": slam_errors[0] if slam_errors else "",
                "map_points": int(len(map_ids)),
                "path_done": f"{follower.index}/{len(follower.waypoints)}",
                **ev.row(),
                "aligned_center_median_cm": aligned["center_median_cm"],
                "aligned_yaw_median_deg": aligned["yaw_median_deg"],
                "camera_xy_err_final_cm": round(100 * drift_xy[-1], 1) if drift_xy else None,
                "camera_xy_err_max_cm": round(100 * max(drift_xy), 1) if drift_xy else None,
                "camera_yaw_err_final_deg": round(drift_yaw[-1], 2) if drift_yaw else None,
                "camera_yaw_err_max_deg": round(max(map(abs, drift_yaw)), 2) if drift_yaw else None,
                **timing_row(np.array(wall) * 1e3, np.array(cpu) * 1e3),
                "map_events": [e for e in mapper.map.events if e[0] is not MapEvent.ADDED],
                "boxes_world": [
                    {
                        "center": [round(float(v), 3) for v in b.center_xy],
                        "size": [round(float(v), 3) for v in b.size],
                        "yaw_deg": round(float(np.rad2deg(b.yaw_rad)), 2),
                    }
                    for b in boxes
                ],
            }
    finally:
        slam.close()
        robot.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "mode", nargs="?", default="default", choices=["default", "synthetic", "fit", "sim"]
    )
    ap.add_argument("--world", default="viaduct_6")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--points", type=int, default=50_000, help="synthetic: map points in all")
    ap.add_argument("--frames", type=int, default=0, help="synthetic: frames (0: whole path)")
    ap.add_argument("--trials", type=int, default=200, help="fit: random boxes")
    ap.add_argument("--segmenters", default="oracle,model", help="sim: comma-separated kinds")
    ap.add_argument(
        "--slam",
        default="slam",
        choices=["slam", "gt"],
        help="sim: perception.slam.Slam, or true-pose points (ORB keypoints, voxel-hashed ids)",
    )
    ap.add_argument("--every", type=int, default=3, help="sim: process every n-th 30 Hz frame")
    ap.add_argument("--width", type=int, default=320, help="sim: image width")
    ap.add_argument("--height", type=int, default=240, help="sim: image height")
    ap.add_argument("--max-frames", type=int, default=100_000, help="sim: stop after n frames")
    ap.add_argument(
        "--time-limit-s", type=float, default=1e9, help="sim: stop the survey after this long"
    )
    ap.add_argument(
        "--compass",
        action="store_true",
        help="sim: SLAM with the structure compass (yaw from walls)",
    )
    ap.add_argument(
        "--dense",
        action="store_true",
        help="sim: the mission's depth voxels (mapping.dense) vote beside the SLAM points",
    )
    ap.add_argument(
        "--save",
        type=Path,
        default=None,
        help="sim: write slam_trajectory.txt and groundtruth.txt (TUM, map frame) here",
    )
    ap.add_argument(
        "--slam-param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="sim: override a SlamParams field (repeatable), e.g. loop_confirm_within_kf=8",
    )
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    results: dict = {}
    if args.mode in ("default", "synthetic"):
        results["synthetic"] = run_synthetic(args)
        print(json.dumps(results["synthetic"], indent=1), flush=True)
    if args.mode in ("default", "fit"):
        results["fit"] = run_fit(args)
        print(json.dumps(results["fit"], indent=1), flush=True)
    if args.mode == "sim":
        results["sim"] = run_sim(args)
        print(json.dumps(results["sim"], indent=1), flush=True)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
