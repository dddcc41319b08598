"""SLAM benchmark: ours vs Open3D's RGB-D odometry on simulator sequences, plus robustness.

    .venv/bin/python -m benchmarks.slam [--cache out/slam_cache] [--frames 1800] [--part all]

Sequences are recorded once with ``bridge-inspect sim record`` into the cache (gitignored) and
reused. Parts: ``baseline`` (Open3D ``compute_rgbd_odometry``, hybrid term, frame to frame, on the
10 Hz subsequence; cached because it is slow), ``ours`` (30 fps and the same 10 Hz frames), ``map``
(distance of map points to the simulator's true surfaces), ``robust`` (1 s blackout, fast 90° turn),
``lowtexture``, ``tum`` (the real TUM fr1/xyz pair), ``mission`` (the survey driven live at a
mission's 320x240 and 10 Hz with wheel odometry, the odometry prior on and off, ``--mission-s``),
``scale`` (distance measured by tracking alone against the true distance, the floor rendered with
one ray per pixel and with the renderer's floor samples). Results go to ``--json`` and a Markdown
table is printed (figures in docs/results/slam.md).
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

from core.camera import RgbdFrame
from executive.io import tum
from perception.slam import Slam, SlamParams, TrackingState
from perception.slam.geometry import inv, pose_delta
from perception.slam.metrics import ate, camera_heading

ROOT = Path(__file__).resolve().parents[1]


def ensure_sequence(cache: Path, world: str, frames: int) -> Path:
    """The cached survey recording of ``world`` (recorded when missing or short)."""
    folder = cache / world
    rgb = folder / "rgb.txt"
    if rgb.is_file() and (folder / "recording.yaml").is_file():
        n = sum(1 for line in rgb.read_text().splitlines() if line and not line.startswith("#"))
        if n >= frames:
            return folder
    cmd = [sys.executable, "-m", "executive.cli", "sim", "record", "--world", world]
    cmd += ["--out", str(folder), "--path", "auto", "--frames", str(frames)]
    print("recording:", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)
    return folder


def entries(folder: Path, frames: int, step: int = 1) -> list:
    return tum.list_folder(folder)[:frames][::step]


def run_ours(
    folder: Path,
    ents: list,
    params: SlamParams | None = None,
    blackout: tuple[float, float] | None = None,
    odom: dict | None = None,
) -> dict:
    """Track every entry; frames with ``blackout[0] <= t < blackout[1]`` arrive black and empty."""
    K = tum.read_camera_yaml(folder)
    assert K is not None
    T_base_cam = None
    if odom is not None:
        from robots.spec import TurtleBot3Spec

        T_base_cam = TurtleBot3Spec.burger().camera.T_base_cam()  # the simulator's Burger mount
    slam = Slam(K, params, T_base_cam=T_base_cam)
    states, stamps_all, ms = [], [], []
    t0 = time.perf_counter()
    for e in ents:
        frame = tum.read_frame(e, K)
        if blackout is not None and blackout[0] <= e.t < blackout[1]:
            frame = RgbdFrame(e.t, np.zeros_like(frame.rgb), np.zeros_like(frame.depth_m), K)
        a = time.perf_counter()
        r = slam.track(frame, None if odom is None else odom.get(round(e.t, 6)))
        ms.append((time.perf_counter() - a) * 1e3)
        states.append(r.state)
        stamps_all.append(e.t)
    slam.finish()
    wall = time.perf_counter() - t0
    stamps, poses = slam.trajectory()
    ids, xyz = slam.map_points()
    out = {
        "stamps": stamps,
        "poses": poses,
        "states": states,
        "stamps_all": np.array(stamps_all),
        "ms": np.array(ms),
        "wall_s": wall,
        "keyframes": len(slam.keyframes),
        "map_xyz": xyz,
        "stats": dict(slam.stats),
    }
    slam.close()
    return out


def run_open3d(folder: Path, ents: list) -> dict:
    """Open3D's legacy ``compute_rgbd_odometry`` (hybrid term), chained frame to frame."""
    import open3d as o3d

    K = tum.read_camera_yaml(folder)
    assert K is not None
    intr = o3d.camera.PinholeCameraIntrinsic(K.width, K.height, K.fx, K.fy, K.cx, K.cy)
    option = o3d.pipelines.odometry.OdometryOption()
    jac = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()

    def rgbd(f: RgbdFrame):
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(f.rgb)),  # type: ignore[call-overload]
            o3d.geometry.Image(np.ascontiguousarray(f.depth_m)),  # type: ignore[call-overload]
            depth_scale=1.0,
            depth_trunc=8.0,
            convert_rgb_to_intensity=True,
        )

    T = np.eye(4)
    poses, ms, ok_count = [T.copy()], [], 0
    prev = None
    t0 = time.perf_counter()
    for e in ents:
        f = tum.read_frame(e, K)
        a = time.perf_counter()
        cur = rgbd(f)
        if prev is not None:
            # source = current, target = previous: trans maps current-camera points to previous
            ok, trans, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
                cur, prev, intr, np.eye(4), jac, option
            )
            if ok:
                T = T @ trans
                ok_count += 1
            poses.append(T.copy())
        ms.append((time.perf_counter() - a) * 1e3)
        prev = cur
    return {
        "stamps": np.array([e.t for e in ents]),
        "poses": np.array(poses),
        "ms": np.array(ms),
        "wall_s": time.perf_counter() - t0,
        "ok_share": ok_count / max(1, len(ents) - 1),
    }


def map_quality(world: str, xyz_map: np.ndarray, T_world_map: np.ndarray) -> dict:
    """Distances of map points to the simulator's true surfaces (Open3D RaycastingScene)."""
    import open3d as o3d

    from sim.robot import SimRobot

    robot = SimRobot(world)
    try:
        verts, tris, labels = robot.scene_mesh()
    finally:
        robot.close()
    scene = o3d.t.geometry.RaycastingScene()
    tensor: Any = o3d.core.Tensor
    scene.add_triangles(tensor(verts.astype(np.float32)), tensor(tris.astype(np.uint32)))
    pts = xyz_map @ T_world_map[:3, :3].T + T_world_map[:3, 3]
    q = tensor(pts.astype(np.float32))
    d = scene.compute_distance(q).numpy()
    tri = scene.compute_closest_points(q)["primitive_ids"].numpy().astype(np.int64)
    names = {
        1: "nonbridge",
        2: "slab",
        3: "beam",
        4: "column",
        5: "nonstructural",
        6: "rail",
        7: "sleeper",
        8: "other",
    }
    share = {
        names.get(int(k), str(int(k))): float(np.mean(labels[tri] == k)) for k in np.unique(labels)
    }
    return {
        "n": len(d),
        "mean_m": float(d.mean()),
        "within_5cm": float(np.mean(d < 0.05)),
        "share_by_label": share,
    }


def gt_of(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    return tum.read_trajectory(folder / "groundtruth.txt")


def summarise(name: str, res: dict, folder: Path, n_frames: int) -> dict:
    gt_t, gt = gt_of(folder)
    a = ate(res["stamps"], res["poses"], gt_t, gt)
    ms = res["ms"]
    row = {
        "name": name,
        "frames": n_frames,
        "ate_rmse_m": a.rmse,
        "ate_n": a.n,
        "ms_median": float(np.median(ms)),
        "ms_p95": float(np.percentile(ms, 95)),
        "wall_ms_per_frame": 1e3 * res["wall_s"] / n_frames,
    }
    if "states" in res:
        row["tracked_share"] = float(np.mean([s is TrackingState.OK for s in res["states"]]))
        row["keyframes"] = res["keyframes"]
        row["map_points"] = len(res["map_xyz"])
    else:
        row["tracked_share"] = res["ok_share"]
    return row


def first_ok_after(res: dict, t_back: float) -> float | None:
    """Seconds from ``t_back`` to the first tracked frame at or after it."""
    for t, s in zip(res["stamps_all"], res["states"]):
        if t >= t_back - 1e-9 and s is TrackingState.OK:
            return float(t - t_back)
    return None


def fast_turn_sequence(cache: Path) -> tuple[Path, dict]:
    """Record (once) 1 s forward, a 90° turn at the Burger's top rate, 1.5 s forward; with odometry."""
    from sim.robot import SimRobot

    folder = cache / "fast_turn"
    odom_file = folder / "odometry.txt"
    if not odom_file.is_file():
        robot = SimRobot("viaduct_6")
        w_max = robot.spec.max_angular_radps
        plan = [(1.0, 0.15, 0.0), (0.5 * np.pi / w_max, 0.0, w_max), (1.5, 0.15, 0.0)]
        dt = 1.0 / robot.rate_hz
        lines = []
        try:
            with tum.TumWriter(folder, robot.intrinsics, with_labels=False) as w:
                for duration, v, wz in plan:
                    t_end = robot.now() + duration
                    while robot.now() < t_end - 1e-9:
                        robot.drive(v, wz)
                        robot.step(dt)
                        f = robot.get_frame()
                        if f is not None:
                            w.write(f, robot.last_frame_T_world_cam())
                            o = robot.get_odometry().pose
                            lines.append(f"{f.t:.6f} {o.x:.6f} {o.y:.6f} {o.yaw:.6f}")
                for _ in range(int(robot.rate_hz)):  # a last second standing still
                    robot.drive(0.0, 0.0)
                    robot.step(dt)
                    f = robot.get_frame()
                    if f is not None:
                        w.write(f, robot.last_frame_T_world_cam())
                        o = robot.get_odometry().pose
                        lines.append(f"{f.t:.6f} {o.x:.6f} {o.y:.6f} {o.yaw:.6f}")
        finally:
            robot.close()
        turn = (plan[0][0], plan[0][0] + plan[1][0])
        tum.write_text_atomic(
            odom_file, f"# turn {turn[0]:.6f} {turn[1]:.6f}\n" + "\n".join(lines) + "\n"
        )
    from robots.port import Pose2D

    text = odom_file.read_text().splitlines()
    turn = (float(text[0].split()[2]), float(text[0].split()[3]))
    odom = {}
    for line in text[1:]:
        t, x, y, yaw = (float(v) for v in line.split())
        odom[round(t, 6)] = Pose2D(x, y, yaw)
    return folder, {"odom": odom, "turn": turn}


def mission_drive(
    seconds: float,
    odom_prior: bool,
    seed: int = 1,
    loop_closure: bool = True,
    planar_prior: bool = True,
    keypoint_level_fix: bool = True,
    exact_odometry: bool = False,
    compass: bool = False,
    heading: str = "imu",
    overrides: dict | None = None,
) -> dict:
    """The survey of viaduct_6 driven live in the simulator as a mission sees it: 320x240 at
    10 Hz, wheel odometry into ``track``; position and yaw error against the ground truth (the
    map frame is the start pose, no alignment) every 30 s, and the RMS over the whole drive;
    the camera's height error and the pitch error of its optical axis too (the floor is level:
    ``SlamParams.planar_prior``). ``exact_odometry``: the simulator's wheel odometry without its
    error model (separates the visual drift from what the odometry prior brings in). ``compass``:
    ``SlamParams.compass``, the walls as a yaw reference. ``heading``: where the simulated
    odometry's turn comes from (``OdometryNoise.heading``); ``overrides``: more SlamParams."""
    from sim.robot import OdometryNoise, SimParams, SimRobot
    from sim.survey import PathFollower, auto_survey_path
    from sim.world import load_world

    world = load_world("viaduct_6")
    noise = OdometryNoise.none() if exact_odometry else OdometryNoise(heading=heading)
    options = SimParams(odometry=noise)
    robot = SimRobot(world, seed=seed, width=320, height=240, options=options)
    follower = PathFollower(auto_survey_path(world, 1.0))
    slam = Slam(
        robot.intrinsics,
        SlamParams(
            ba_async=False,
            odom_prior=odom_prior,
            loop_closure=loop_closure,
            planar_prior=planar_prior,
            keypoint_level_fix=keypoint_level_fix,
            compass=compass,
            **(overrides or {}),
        ),
        T_base_cam=robot.T_base_cam,
    )
    s0 = robot.start_pose_world
    c, s = np.cos(s0.yaw), np.sin(s0.yaw)

    rows = []
    ms = []
    try:
        while robot.now() < seconds:
            frame = robot.get_frame()
            if frame is not None:
                t0 = time.perf_counter()
                r = slam.track(frame, robot.get_odometry().pose)
                ms.append(1e3 * (time.perf_counter() - t0))
                if r.T_map_cam is not None:
                    Tw = robot.last_frame_T_world_cam()
                    dx, dy = Tw[0, 3] - s0.x, Tw[1, 3] - s0.y
                    gx, gy = c * dx + s * dy, -s * dx + c * dy
                    e_xy = float(np.hypot(r.T_map_cam[0, 3] - gx, r.T_map_cam[1, 3] - gy))
                    e_yaw = camera_heading(r.T_map_cam) - (camera_heading(Tw) - s0.yaw)
                    e_yaw = float(np.degrees(np.angle(np.exp(1j * e_yaw))))
                    e_z = float(r.T_map_cam[2, 3] - Tw[2, 3])
                    pitch = np.arcsin(np.clip([r.T_map_cam[2, 2], Tw[2, 2]], -1.0, 1.0))
                    rows.append((frame.t, e_xy, e_yaw, e_z, float(np.degrees(pitch[0] - pitch[1]))))
            v, w = follower.command(robot.ground_truth_pose())
            robot.drive(v, w)
            robot.step(0.1)
    finally:
        slam.close()
        robot.close()
    E = np.array(rows)
    at = {}
    for t in range(30, int(seconds) + 1, 30):
        k = int(np.argmin(np.abs(E[:, 0] - t)))
        at[str(t)] = {
            "xy_m": float(E[k, 1]),
            "yaw_deg": float(E[k, 2]),
            "z_m": float(E[k, 3]),
            "pitch_deg": float(E[k, 4]),
        }
    return {
        "seconds": seconds,
        "odom_prior": odom_prior,
        "planar_prior": planar_prior,
        "keypoint_level_fix": keypoint_level_fix,
        "exact_odometry": exact_odometry,
        "compass": compass,
        "heading": heading,
        "overrides": overrides or {},
        "compass_fixes": slam.stats["compass_fixes"],
        "compass_corrections": slam.stats["compass_corrections"],
        "loop_closure": loop_closure,
        "loops": slam.stats["loops"],
        "loop_consistent": slam.stats["loop_consistent"],
        "tracked_share": len(E) / max(len(ms), 1),
        "rms_xy_m": float(np.sqrt(np.mean(E[:, 1] ** 2))),
        "max_abs_yaw_deg": float(np.abs(E[:, 2]).max()),
        "final_xy_m": float(E[-1, 1]),
        "final_yaw_deg": float(E[-1, 2]),
        "max_abs_z_m": float(np.abs(E[:, 3]).max()),
        "max_abs_pitch_deg": float(np.abs(E[:, 4]).max()),
        "tracking_ms_median": float(np.median(ms)),
        "at": at,
    }


def scale_bias(ground_samples: tuple[int, int], steps: int = 15) -> dict:
    """Distance tracked against the true distance, % (slope of the error over 2 cm steps).

    Each start renders a first frame at a known pose (the map is then exact) and drives
    ``steps`` x 2 cm straight ahead in rendered frames, with the true motion as odometry (so the
    prediction is right) and neither the odometry prior nor BA: what is left is what tracking
    measures. Starts: the corridor between the column rows (x = -1.5 m and 6 m, seven lateral
    offsets each) and the survey's 24 face stops (facing a face, 1-3 m off)."""
    from robots.port import Pose2D
    from sim.robot import SimParams, SimRobot
    from sim.survey import auto_survey_path

    robot = SimRobot(
        "viaduct_6",
        seed=0,
        width=320,
        height=240,
        options=SimParams(ground_samples=ground_samples),
    )
    starts = [(x, 0.25 * (k - 3), 0.0) for x in (-1.5, 6.0) for k in range(7)]
    starts += [(w.x, w.y, w.yaw) for w in auto_survey_path(robot.world) if w.yaw is not None]
    params = SlamParams(ba_window=0, odom_prior=False, loop_closure=False, ba_async=False)
    slopes = []
    try:
        for x0, y0, yaw in starts:
            slam = Slam(robot.intrinsics, params, T_base_cam=robot.T_base_cam)
            c, s = np.cos(yaw), np.sin(yaw)
            errs, dists = [], []
            for k in range(steps + 1):
                d = 0.02 * k
                pose = Pose2D(x0 + d * c, y0 + d * s, yaw)
                rgb, depth, labels = robot.render(pose)
                tr = slam.track(RgbdFrame(0.1 * k, rgb, depth, robot.intrinsics, labels), pose)
                if k == 0:
                    T0 = tr.T_map_cam
                elif tr.state == TrackingState.OK and T0 is not None:
                    errs.append((inv(T0) @ tr.T_map_cam)[2, 3] - d)  # optical axis = forward
                    dists.append(d)
            slam.close()
            e, dd = np.array(errs), np.array(dists)
            # a start that never tracked stays in place as nan: the first 14 are the corridor's
            slopes.append(100.0 * float(e @ dd / (dd @ dd)) if len(dd) else np.nan)
    finally:
        robot.close()
    sl = np.array(slopes)
    tracked = sl[np.isfinite(sl)]
    return {
        "ground_samples": list(ground_samples),
        "starts": len(sl),
        "starts_tracked": len(tracked),
        "median_pct": float(np.median(tracked)),
        "corridor_median_pct": float(np.nanmedian(sl[:14])),
        "faces_median_pct": float(np.nanmedian(sl[14:])),
        "share_short": float(np.mean(tracked < 0)),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "slam_cache")
    ap.add_argument("--frames", type=int, default=1800, help="survey frames (30 fps)")
    ap.add_argument("--low-frames", type=int, default=900, help="lowtexture_6 frames")
    ap.add_argument(
        "--part",
        default="all",
        help="all | baseline | ours | robust | lowtexture | tum | mission | compass | scale | "
        "odometry",
    )
    ap.add_argument("--mission-s", type=float, default=300.0, help="mission-like drive length")
    ap.add_argument("--json", type=Path, default=ROOT / "out" / "slam_bench.json")
    args = ap.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    parts = (
        {
            "baseline",
            "ours",
            "robust",
            "lowtexture",
            "tum",
            "mission",
            "compass",
            "scale",
            "odometry",
        }
        if args.part == "all"
        else {args.part}
    )
    t_start = time.perf_counter()
    report: dict = json.loads(args.json.read_text()) if args.json.is_file() else {}

    if parts & {"baseline", "ours", "robust"}:
        survey = ensure_sequence(args.cache, "viaduct_6", args.frames)
    if "baseline" in parts:
        base_file = args.cache / f"open3d_viaduct_6_{args.frames}_10hz.npz"
        if not base_file.is_file():
            print("Open3D compute_rgbd_odometry (hybrid), 10 Hz frames ...", flush=True)
            res = run_open3d(survey, entries(survey, args.frames, 3))
            np.savez(base_file, **{k: v for k, v in res.items()})
        z = np.load(base_file)
        res = {k: z[k] for k in z.files}
        res["wall_s"], res["ok_share"] = float(res["wall_s"]), float(res["ok_share"])
        report["open3d_10hz"] = summarise("open3d_10hz", res, survey, len(res["stamps"]))
    if "ours" in parts:
        res = run_ours(survey, entries(survey, args.frames))
        report["ours_30fps"] = summarise("ours_30fps", res, survey, args.frames)
        gt_t, gt = gt_of(survey)
        report["ours_30fps"]["map"] = map_quality("viaduct_6", res["map_xyz"], gt[0])
        res10 = run_ours(survey, entries(survey, args.frames, 3))
        report["ours_10hz"] = summarise("ours_10hz", res10, survey, len(res10["states"]))
    if "robust" in parts:
        ents = entries(survey, min(args.frames, 600))
        t_b = ents[300].t
        res = run_ours(survey, ents, blackout=(t_b, t_b + 1.0))
        back = first_ok_after(res, t_b + 1.0)
        report["blackout"] = {
            "blackout_s": [t_b, t_b + 1.0],
            "lost_frames": int(sum(s is not TrackingState.OK for s in res["states"])),
            "recovered_after_s": back,
            **{
                k: v
                for k, v in summarise("blackout", res, survey, len(ents)).items()
                if k == "ate_rmse_m"
            },
        }
        turn_dir, info = fast_turn_sequence(args.cache)
        t_ents = tum.list_folder(turn_dir)
        for label, step, odom in (
            ("30fps", 1, None),
            ("10hz", 3, None),
            ("10hz_odom", 3, info["odom"]),
        ):
            r = run_ours(turn_dir, t_ents[::step], odom=odom)
            lost_t = [t for t, s in zip(r["stamps_all"], r["states"]) if s is not TrackingState.OK]
            row = summarise(f"turn_{label}", r, turn_dir, len(r["states"]))
            report[f"turn_{label}"] = {
                "frames": len(r["states"]),
                "lost_frames": len(lost_t),
                "back_after_turn_s": first_ok_after(r, info["turn"][1]),
                "ate_rmse_m": row["ate_rmse_m"],
                "tracked_share": row["tracked_share"],
            }
    if "lowtexture" in parts:
        low = ensure_sequence(args.cache, "lowtexture_6", args.low_frames)
        res = run_ours(low, entries(low, args.low_frames))
        report["lowtexture_30fps"] = summarise("lowtexture_30fps", res, low, args.low_frames)
        gt_t, gt = gt_of(low)
        report["lowtexture_30fps"]["map"] = map_quality("lowtexture_6", res["map_xyz"], gt[0])
    if "tum" in parts:
        pair = Path(os.environ.get("BRIDGE_INSPECTOR_DATA") or ROOT / "data") / "tum_fr1_xyz_pair"
        if pair.is_dir():
            frames = list(tum.iter_frames(pair))
            gt_t, gt = gt_of(pair)
            slam = Slam(frames[0].intrinsics, SlamParams(ba_async=False))
            rs = [slam.track(f) for f in frames]
            slam.close()
            T0, T1 = rs[0].T_map_cam, rs[1].T_map_cam
            if T0 is not None and T1 is not None:
                d_t, d_r = pose_delta(inv(gt[0]) @ gt[1], inv(T0) @ T1)
                report["tum_pair"] = {
                    "rel_trans_cm": 100 * d_t,
                    "rel_rot_deg": float(np.degrees(d_r)),
                }
    if "mission" in parts:
        for prior, planar in ((True, True), (True, False), (False, False)):
            key = f"mission_320_10hz_prior_{'on' if prior else 'off'}"
            key += "" if planar else "_planar_off"
            print(f"{key} ...", flush=True)
            report[key] = mission_drive(args.mission_s, prior, planar_prior=planar)
        for fix, exact in ((False, False), (True, True), (False, True)):
            key = "mission_320_10hz_prior_on" + ("" if fix else "_keypoint_fix_off")
            key += "_exact_odometry" if exact else ""
            print(f"{key} ...", flush=True)
            report[key] = mission_drive(
                args.mission_s, True, keypoint_level_fix=fix, exact_odometry=exact
            )
    if "compass" in parts:
        # the structure compass on and off, the same drive, the simulated odometry
        for on in (True, False):
            key = "mission_320_10hz_prior_on" + ("_compass" if on else "")
            print(f"{key} ...", flush=True)
            report[key] = mission_drive(args.mission_s, True, compass=on)
    if "odometry" in parts:
        # the odometry's turn from the wheels and the SLAM weighing it as it did before the gyro,
        # against the TurtleBot3's gyro-turned odometry with today's defaults (compass on)
        wheels = dict(
            odom_sigma_rad=0.005,
            odom_sigma_yaw_turn=None,
            odom_sigma_sideways_m=None,
            ba_odometry=False,
            compass_min_correction_rad=0.005,
        )
        for seed in (1, 2):
            for name, heading, over in (("wheels", "wheels", wheels), ("imu", "imu", {})):
                key = f"odometry_{name}_seed_{seed}"
                print(f"{key} ...", flush=True)
                report[key] = mission_drive(
                    args.mission_s, True, seed=seed, compass=True, heading=heading, overrides=over
                )
    if "scale" in parts:
        for samples in ((1, 1), (1, 4)):
            key = f"scale_floor_samples_{samples[0]}x{samples[1]}"
            print(f"{key} ...", flush=True)
            report[key] = scale_bias(samples)
    report["load_average"] = os.getloadavg()
    report["bench_wall_s"] = time.perf_counter() - t_start
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2, default=float) + "\n")
    print(json.dumps(report, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
