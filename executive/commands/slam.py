"""``bridge-inspect slam DIR --out traj.txt``: run the RGB-D SLAM over a TUM folder."""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "slam", help="run the RGB-D SLAM on a TUM folder and write the trajectory"
    )
    p.add_argument(
        "folder",
        type=Path,
        help="TUM RGB-D folder (rgb.txt, depth.txt, ...), or a rosbag2 recording (FILE.mcap, a "
        "bag folder; docs/record-replay.md)",
    )
    p.add_argument("--out", required=True, type=Path, help="trajectory to write (TUM format)")
    p.add_argument("--stats", type=Path, default=None, help="JSON file for run statistics")
    p.add_argument(
        "--intrinsics",
        default=None,
        help="fx,fy,cx,cy in pixels when the folder has no camera.yaml",
    )
    p.add_argument(
        "--depth-scale",
        type=float,
        default=None,
        help="raw depth units per metre (default: camera.yaml's, else 5000)",
    )
    p.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    p.add_argument(
        "--sensor",
        choices=SENSORS,
        default="generic",
        help="SLAM settings for a camera: generic (synchronised, global shutter), kinect_v1 "
        "(its rolling shutter and depth noise; the TUM RGB-D fr1/fr2 sequences)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="slam.KEY=VALUE",
        help="override a SLAM parameter (repeatable; bridge-inspect run --list-keys lists them)",
    )
    p.add_argument(
        "--async-ba",
        action="store_true",
        help="run local BA in a worker process as a live mission does; the trajectory then "
        "depends on timing (default: inline, the same input gives the same trajectory)",
    )
    p.add_argument(
        "--passes",
        type=int,
        default=2,
        help="tracking passes over the recording: the second takes each frame's velocity from "
        "the first's poses on both sides of it, for the depth-time and rolling-shutter "
        "compensation (only run where that applies; default 2)",
    )
    p.add_argument(
        "--no-refine",
        dest="refine",
        action="store_false",
        help="keep each frame's pose as tracked (default: every frame that is not a keyframe "
        "is solved again against the final map, docs/slam.md)",
    )
    p.set_defaults(func=_run)


SENSORS = ("generic", "kinect_v1")


def slam_params(sensor: str, sets: list[str], async_ba: bool = False) -> Any:
    """SlamParams for offline input: inline BA (reproducible), the sensor's settings, then the
    ``--set slam.KEY=VALUE`` overrides; ValueError (ConfigError) naming a bad key or value."""
    from dataclasses import replace

    from executive import config
    from perception.slam import SlamParams

    base = SlamParams.kinect_v1() if sensor == "kinect_v1" else SlamParams()
    params = replace(base, ba_async=async_ba)
    changes = {}
    for key, value in config.parse_set(sets).items():
        if not key.startswith("slam."):
            raise config.ConfigError(f"--set {key}: the slam command takes slam.* keys only")
        changes[key.removeprefix("slam.")] = value
    return replace(params, **changes)


def parse_intrinsics(text: str, width: int, height: int, depth_scale: float) -> Any:
    """``fx,fy,cx,cy`` to CameraIntrinsics; ValueError naming the flag on bad input."""
    from core.camera import CameraIntrinsics

    parts = text.replace(" ", "").split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        raise ValueError(f"--intrinsics {text!r}: expected four numbers fx,fy,cx,cy") from None
    if len(vals) != 4 or vals[0] <= 0 or vals[1] <= 0:
        raise ValueError(f"--intrinsics {text!r}: expected fx,fy,cx,cy with fx, fy > 0")
    return CameraIntrinsics(vals[0], vals[1], vals[2], vals[3], width, height, depth_scale)


def _camera(args: argparse.Namespace, entries: list) -> Any:
    import cv2

    from executive.io import tum

    K = tum.read_camera_yaml(args.folder)
    if K is None:
        if args.intrinsics is None:
            raise FileNotFoundError(
                f"{args.folder / 'camera.yaml'}: missing; pass --intrinsics fx,fy,cx,cy"
            )
        img = cv2.imread(str(entries[0].rgb_path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise tum.DatasetError(f"{entries[0].rgb_path}: missing or not an image")
        scale = args.depth_scale if args.depth_scale is not None else 5000.0
        K = parse_intrinsics(args.intrinsics, img.shape[1], img.shape[0], scale)
    elif args.intrinsics is not None:
        from dataclasses import replace as _replace

        given = parse_intrinsics(args.intrinsics, K.width, K.height, K.depth_scale)
        K = _replace(K, fx=given.fx, fy=given.fy, cx=given.cx, cy=given.cy)  # distortion kept
    if args.depth_scale is not None:
        if args.depth_scale <= 0:
            raise ValueError(f"--depth-scale must be > 0, got {args.depth_scale}")
        from dataclasses import replace

        K = replace(K, depth_scale=args.depth_scale)
    return K


def _track_pass(entries: list, K: Any, params: Any, twists: dict[float, Any]) -> dict[str, Any]:
    """One tracking pass over the folder's entries (``twists``: known velocities by stamp);
    frames that cannot be used are skipped and counted."""
    import numpy as np

    from executive.io import tum
    from perception.slam import Slam, TrackingState

    slam = Slam(K, params)
    skipped: dict[str, int] = {}
    examples: list[str] = []
    times_ms: list[float] = []
    states = {s: 0 for s in TrackingState}
    used: list[float] = []
    used_entries: list = []
    last_t = -np.inf
    timed = bool(params.rolling_shutter_s)

    def skip(reason: str, detail: str) -> None:
        skipped[reason] = skipped.get(reason, 0) + 1
        if len(examples) < 5:
            examples.append(detail)

    try:
        for entry in entries:
            if entry.t <= last_t:
                skip("out_of_order", f"{entry.rgb_path}: timestamp {entry.t:.6f} not increasing")
                continue
            try:
                frame = tum.read_frame(entry, K)
            except tum.DatasetError as exc:
                skip("unreadable", str(exc))
                continue
            if not np.any(frame.depth_m > 0):
                skip("zero_depth", f"{entry.depth_path}: no valid depth")
                continue
            last_t = entry.t
            timed |= frame.depth_t is not None and frame.depth_t != frame.t
            used.append(entry.t)
            used_entries.append(entry)
            t0 = time.perf_counter()
            res = slam.track(frame, twist=twists.get(entry.t))
            times_ms.append((time.perf_counter() - t0) * 1e3)
            states[res.state] += 1
        slam.finish()
        stamps, poses = slam.trajectory()
    finally:
        slam.close()
    return {
        "slam": slam, "states": states, "times_ms": times_ms, "skipped": skipped,
        "examples": examples, "used": used, "timed": timed, "stamps": stamps, "poses": poses,
        "used_entries": used_entries,
    }  # fmt: skip


def _run(args: argparse.Namespace) -> int:
    from executive.mission.bag import is_bag

    if is_bag(args.folder):  # a rosbag2 recording, with its odometry (executive/mission/bag.py)
        from executive.mission.bag import slam_command

        return slam_command(
            args.folder, args.out, args.stats, args.max_frames, args.set, args.async_ba
        )
    import numpy as np

    from executive.io import tum
    from perception.slam import TrackingState
    from perception.slam.metrics import associate, ate
    from perception.slam.offline import central_twists

    entries = tum.list_folder(args.folder)
    if args.max_frames is not None:
        entries = entries[: max(args.max_frames, 0)]
    K = _camera(args, entries)
    params = slam_params(args.sensor, args.set, args.async_ba)
    t_start = time.perf_counter()
    twists: dict[float, Any] = {}
    passes = 0
    while True:
        run = _track_pass(entries, K, params, twists)
        passes += 1
        stamps, poses = run["stamps"], run["poses"]
        if passes >= args.passes or not (run["timed"] and params.motion_compensation):
            break  # nothing a better velocity would change
        if not len(stamps):
            break
        # again, with each frame's velocity from the poses on both sides of it
        twists = dict(zip(run["used"], central_twists(stamps, poses, np.array(run["used"]))))
    slam, states, times_ms = run["slam"], run["states"], run["times_ms"]
    refined = 0
    if args.refine and len(stamps):
        from perception.slam.offline import refine_trajectory

        used_entries = run["used_entries"]
        known = None
        if run["timed"] and params.motion_compensation:
            known = central_twists(stamps, poses, np.array([e.t for e in used_entries]))
        frames = (tum.read_frame(e, K) for e in used_entries)
        poses, refined = refine_trajectory(slam, frames, stamps, poses, known)
    skipped, examples = run["skipped"], run["examples"]
    wall_s = time.perf_counter() - t_start
    if not times_ms:
        raise tum.DatasetError(f"{args.folder}: no usable frame ({', '.join(examples[:2])})")

    stats: dict[str, Any] = {}
    gt_path = args.folder / "groundtruth.txt"
    if gt_path.is_file() and len(stamps):
        try:
            gt_t, gt_T = tum.read_trajectory(gt_path)
        except tum.DatasetError as exc:
            # the trajectory is the result; a ground truth that cannot be read only costs the ATE
            stats["ate_error"] = str(exc)
        else:
            ie, ig = associate(stamps[:1], gt_t)
            if len(ie):
                # the map frame is the first tracked camera: express it in the ground truth's frame
                poses = gt_T[ig[0]] @ poses
            if len(stamps) >= 3 and len(gt_t) >= 3:
                try:
                    a = ate(stamps, poses, gt_t, gt_T)
                    stats["ate_rmse_m"] = a.rmse
                    stats["ate_median_m"] = a.median
                    stats["ate_n"] = a.n
                except ValueError as exc:
                    stats["ate_error"] = f"{gt_path}: {exc}"
    tum.write_trajectory(args.out, stamps, poses)

    n = len(entries)
    tracked = states[TrackingState.OK]
    stats = {
        "frames": n,
        "frames_tracked_input": len(times_ms),
        "tracked": tracked,
        "tracked_share": tracked / n if n else 0.0,
        "lost": states[TrackingState.LOST],
        "initialising": states[TrackingState.INITIALISING],
        "skipped": skipped,
        "skipped_examples": examples,
        "ms_per_frame_median": float(np.median(times_ms)),
        "ms_per_frame_p95": float(np.percentile(times_ms, 95)),
        "wall_s": wall_s,
        "passes": passes,
        "refined": refined,
        "keyframes": len(slam.keyframes),
        "map_points": int(len(slam.map_points()[0])),
        "relocalised": slam.stats["relocalised"],
        **stats,
    }
    if args.stats is not None:
        tum.write_text_atomic(args.stats, json.dumps(stats, indent=2) + "\n")
    print(
        f"tracked {tracked}/{n} frames ({100.0 * stats['tracked_share']:.1f} %), "
        f"{stats['ms_per_frame_median']:.1f} ms/frame median, {stats['keyframes']} keyframes, "
        f"{stats['map_points']} map points"
        + (f", ATE {100 * stats['ate_rmse_m']:.2f} cm" if "ate_rmse_m" in stats else "")
        + (f", skipped {sum(skipped.values())}" if skipped else "")
        + f" -> {args.out}"
    )
    if "ate_error" in stats:
        logging.getLogger(__name__).warning("no ATE: %s", stats["ate_error"])
    return 0
