"""Perception speed: the mission's per-frame pipeline (SLAM, segmentation, votes and map) per
640x480 frame, against an earlier commit in the same run.

    .venv/bin/python -m benchmarks.perception_speed [--frames 300] [--compare REV] [--repeats 2]
        [--variant "LABEL;KEY=VALUE;...;sequential|concurrent"] [--profile FILE]

The frames are a viaduct_6 survey driven once in the simulator at the mission's tick (10 Hz),
with its wheel odometry, and cached under ``out/perception_speed/`` (gitignored). Each run
replays them through ``behaviors.perception.perceive_step`` on a world model made by
``executive.mission.runner.make_world_model`` from the default mission configuration, as a
mission would (asynchronous local BA, segmentation network, dense depth voxels, geometric
cue), with wall and CPU time per stage. Runs are separate processes; ``--compare REV`` runs
the same replay on ``git archive REV`` (unpacked under the cache), the two alternating, so
the load the machine is under falls on both alike; ``--variant`` adds this tree under other
``--set`` values (``sequential``: segmentation after tracking, in the step's thread, instead of
beside it). Results: ``docs/results/perception_speed``.

CPU: a stage's is the CPU time of the thread that made the call (SLAM in the step's thread,
the segmentation on its own thread when it runs beside SLAM), so the two never count each
other's; the helper threads of onnxruntime (its intra-op threads past the first) and of OpenCV
are in the step's CPU (the whole process) only.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("slam", "seg", "costmap", "dense", "mapper", "grid")
"""Timed calls inside ``perceive_step`` (``costmap``: the tracked points' free-space rays);
``perception`` is the step less ``grid`` (the occupancy grid rebuild is the navigation's, at
its own rate)."""


# --- the frames ---------------------------------------------------------------------------------
def record_frames(
    folder: Path,
    world: str,
    frames: int,
    width: int,
    height: int,
    seed: int,
    tick_s: float,
    sensor_realism: bool,
) -> Path:
    """Drive the survey path of ``world`` and keep one frame and the odometry per tick:
    ``rgb.npy`` (N, H, W, 3) uint8, ``depth.npy`` (N, H, W) float32 metres, ``meta.json`` (stamps,
    odometry, ground-truth camera poses, intrinsics, the camera's rolling-shutter readout).
    ``sensor_realism``: the simulator's realistic sensor (``sim.sensor``) on or off. Reused when
    it holds ``frames`` already."""
    meta_file = folder / "meta.json"
    if meta_file.is_file():
        meta = json.loads(meta_file.read_text())
        if (
            meta["frames"] >= frames
            and (meta["width"], meta["height"]) == (width, height)
            and "camera_readout_s" in meta
        ):
            return folder
    from sim.robot import SimParams, SimRobot
    from sim.survey import PathFollower, auto_survey_path
    from sim.world import load_world

    print(f"recording {frames} frames of {world} at {width}x{height} ...", flush=True)
    w = load_world(world)
    options = SimParams()
    if hasattr(options, "sensor_realism"):
        options = dataclasses.replace(options, sensor_realism=sensor_realism)
    robot = SimRobot(w, seed=seed, width=width, height=height, options=options)
    follower = PathFollower(auto_survey_path(w))
    folder.mkdir(parents=True, exist_ok=True)
    rgb = np.lib.format.open_memmap(
        folder / "rgb.tmp.npy", "w+", np.uint8, (frames, height, width, 3)
    )
    depth = np.lib.format.open_memmap(
        folder / "depth.tmp.npy", "w+", np.float32, (frames, height, width)
    )
    stamps, depth_t, odom, gt = [], [], [], []
    try:
        k = 0
        while k < frames:
            frame = robot.get_frame()
            o = robot.get_odometry()
            if frame is not None:
                rgb[k], depth[k] = frame.rgb, frame.depth_m
                stamps.append(float(frame.t))
                depth_t.append(None if frame.depth_t is None else float(frame.depth_t))
                odom.append([o.t, o.pose.x, o.pose.y, o.pose.yaw, o.v_mps, o.w_radps])
                gt.append(np.asarray(robot.last_frame_T_world_cam()).reshape(-1).tolist())
                k += 1
            v, wz = follower.command(robot.ground_truth_pose())
            robot.drive(v, wz)
            robot.step(tick_s)
        K = robot.intrinsics
        T_base_cam = np.asarray(robot.T_base_cam).reshape(-1).tolist()
        readout_s = float(robot.camera_readout_s)
    finally:
        robot.close()
    rgb.flush()
    depth.flush()
    del rgb, depth
    os.replace(folder / "rgb.tmp.npy", folder / "rgb.npy")
    os.replace(folder / "depth.tmp.npy", folder / "depth.npy")
    meta = {
        "world": world,
        "seed": seed,
        "frames": frames,
        "width": width,
        "height": height,
        "tick_s": tick_s,
        "sensor_realism": bool(getattr(options, "sensor_realism", False)),
        "intrinsics": [K.fx, K.fy, K.cx, K.cy, K.width, K.height],
        "distortion": list(getattr(K, "distortion", ()) or ()),
        "T_base_cam": T_base_cam,
        "camera_readout_s": readout_s,
        "stamps": stamps,
        "depth_t": depth_t,
        "odom": odom,
        "T_world_cam": gt,
    }
    meta_file.write_text(json.dumps(meta) + "\n")
    return folder


# --- one replay (runs in the tree under test) ---------------------------------------------------
class _Playback:
    """The Robot port over cached frames: ``load`` the next one, ``perceive_step`` reads it as a
    live robot's; nothing is driven."""

    def __init__(
        self, spec: Any, intrinsics: Any, T_base_cam: np.ndarray, camera_readout_s: float
    ) -> None:
        self.spec = spec
        self.intrinsics = intrinsics
        self.T_base_cam = T_base_cam
        self.camera_readout_s = camera_readout_s
        """The recorded camera's rolling-shutter readout (the mission's SLAM takes it)."""
        self._frame: Any = None
        self._odom: Any = None
        self._fresh = False

    def load(self, frame: Any, odom: Any) -> None:
        self._frame, self._odom, self._fresh = frame, odom, True

    def now(self) -> float:
        return float(self._frame.t) if self._frame is not None else 0.0

    def get_frame(self) -> Any:
        fresh, self._fresh = self._fresh, False
        return self._frame if fresh else None

    def get_odometry(self) -> Any:
        return self._odom

    def tilt_rad(self) -> float:
        return 0.0

    def drive(self, v_mps: float, w_radps: float) -> None:
        pass

    def stop(self) -> None:
        pass

    def step(self, dt_s: float) -> None:
        pass

    def close(self) -> None:
        pass

    def collisions(self) -> int:
        return 0

    def ground_truth_pose(self) -> None:
        return None


def _timed(record: dict[str, list[float]], name: str, fn: Any) -> Any:
    """``fn`` wrapped to add its wall and its thread's CPU milliseconds to ``record[name]``."""

    def call(*args: Any, **kwargs: Any) -> Any:
        w0, c0 = time.perf_counter(), time.thread_time()
        try:
            return fn(*args, **kwargs)
        finally:
            record[name][0] += (time.perf_counter() - w0) * 1e3
            record[name][1] += (time.thread_time() - c0) * 1e3

    return call


def replay(
    folder: Path,
    frames: int,
    sets: list[str],
    sequential: bool = False,
    profile: Path | None = None,
    concurrent: bool = False,
) -> dict[str, Any]:
    """Every cached frame through the mission's perception step; per frame and stage the wall and
    CPU milliseconds, the SLAM's stats and its ATE against the simulator's camera poses.
    ``sequential`` / ``concurrent``: the segmentation after tracking, in the step's thread, or
    beside it on the segmentation thread; neither: the mission's default (a tree whose
    ``perceive_step`` has no such choice always runs its own way); ``profile``: cProfile stats
    of the step's thread over the frames (its CPU time), written there."""
    from behaviors.perception import perceive_step
    from core.camera import CameraIntrinsics, RgbdFrame
    from executive import config as C
    from executive.mission.runner import make_world_model
    from perception.slam.metrics import ate
    from robots.port import Odometry, Pose2D
    from robots.spec import TurtleBot3Spec

    meta = json.loads((folder / "meta.json").read_text())
    rgb = np.load(folder / "rgb.npy", mmap_mode="r")
    depth = np.load(folder / "depth.npy", mmap_mode="r")
    fx, fy, cx, cy, w, h = meta["intrinsics"]
    K = CameraIntrinsics(fx, fy, cx, cy, int(w), int(h), distortion=tuple(meta["distortion"]))
    cfg = (
        C.apply(C.MissionConfig(), dict(C.parse_set(sets)), "--set") if sets else C.MissionConfig()
    )
    robot: Any = _Playback(
        TurtleBot3Spec.burger(),
        K,
        np.asarray(meta["T_base_cam"], dtype=float).reshape(4, 4),
        float(meta["camera_readout_s"]),
    )
    n = min(frames, int(meta["frames"]))
    robot.load(
        RgbdFrame(meta["stamps"][0], np.array(rgb[0]), np.array(depth[0]), K),
        Odometry(meta["odom"][0][0], Pose2D(*meta["odom"][0][1:4]), *meta["odom"][0][4:6]),
    )
    wm: Any = make_world_model(cfg, robot)
    svc = getattr(wm, "services", wm)  # where the world model keeps slam, segmenter, mapper
    per_frame: dict[str, list[list[float]]] = {s: [] for s in (*STAGES, "step")}
    cur: dict[str, list[float]] = {}
    svc.slam.track = _timed(cur, "slam", svc.slam.track)
    svc.segmenter.segment = _timed(cur, "seg", svc.segmenter.segment)
    if getattr(svc, "costmap", None) is not None:
        svc.costmap.observe = _timed(cur, "costmap", svc.costmap.observe)
    if getattr(svc, "dense", None) is not None:
        svc.dense.observe = _timed(cur, "dense", svc.dense.observe)
    svc.mapper.update = _timed(cur, "mapper", svc.mapper.update)
    wm.rebuild_grid = _timed(cur, "grid", wm.rebuild_grid)
    kw: dict[str, Any] = {}
    if "concurrent_segmentation" in inspect.signature(perceive_step).parameters:
        if sequential or concurrent:
            kw["concurrent_segmentation"] = concurrent
    prof = None
    if profile is not None:
        import cProfile

        prof = cProfile.Profile(time.thread_time)  # CPU: on a loaded machine wall is waiting
    load0 = os.getloadavg()
    t_run = time.perf_counter()
    for k in range(n):
        o = meta["odom"][k]
        frame = RgbdFrame(
            meta["stamps"][k], np.array(rgb[k]), np.array(depth[k]), K, None, meta["depth_t"][k]
        )
        robot.load(frame, Odometry(o[0], Pose2D(*o[1:4]), o[4], o[5]))
        for s in STAGES:
            cur[s] = [0.0, 0.0]
        log = getattr(wm, "log", wm)
        log.tick_index += 1
        w0, c0 = time.perf_counter(), time.process_time()
        if prof is not None:
            prof.enable()
        perceive_step(wm, **kw)
        if prof is not None:
            prof.disable()
        step = [(time.perf_counter() - w0) * 1e3, (time.process_time() - c0) * 1e3]
        for s in STAGES:
            per_frame[s].append(list(cur[s]))
        per_frame["step"].append(step)
    run_s = time.perf_counter() - t_run
    if prof is not None and profile is not None:
        prof.dump_stats(str(profile))
    stamps, poses = svc.slam.trajectory()
    stats = dict(svc.slam.stats)
    svc.slam.close()  # the BA worker exits: its CPU time is in RUSAGE_CHILDREN from here
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    gt_t = np.asarray(meta["stamps"][:n])
    gt_T = np.asarray(meta["T_world_cam"][:n]).reshape(-1, 4, 4)
    err = ate(np.asarray(stamps), np.asarray(poses), gt_t, gt_T).rmse if len(stamps) >= 3 else None
    import behaviors.perception as bp
    import perception.slam.tracker as tr

    return {
        "frames": n,
        "per_frame_ms": {s: np.asarray(v).tolist() for s, v in per_frame.items()},
        "run_s": run_s,
        "worker_cpu_s": children.ru_utime + children.ru_stime,
        "load_average": [load0, os.getloadavg()],
        "slam_stats": stats,
        "tracked": int(stats.get("tracked", 0)),
        "ate_m": err,
        "columns": len(svc.mapper.columns()),
        "code": [str(Path(bp.__file__).parent.parent), str(Path(tr.__file__))],
        "concurrent_segmentation": kw.get("concurrent_segmentation", False),
    }


# --- the comparison -----------------------------------------------------------------------------
def unpack(rev: str, cache: Path, paths: list[str]) -> Path:
    """The code to compare against, under ``cache``: ``git archive REV`` or, with ``paths``,
    a copy of this working tree with the files under those paths as they are at REV (files
    REV does not have stay: what a change to the others alone costs or saves, whatever else
    the tree holds). Rebuilt on every run."""
    sha = subprocess.run(
        ["git", "rev-parse", "--short=10", rev], cwd=ROOT, capture_output=True, text=True
    )
    if sha.returncode != 0:
        raise SystemExit(f"--compare {rev}: not a commit ({sha.stderr.strip()})")
    dest = cache / f"rev_{sha.stdout.strip()}{'_paths' if paths else ''}"
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    if paths:
        files = subprocess.run(
            ["git", "ls-files", "-co", "--exclude-standard", "-z"],
            cwd=ROOT, capture_output=True, check=True,
        ).stdout  # fmt: skip
        tar = subprocess.run(
            ["tar", "-c", "--null", "-T", "-", "--ignore-failed-read"],
            cwd=ROOT, input=files, capture_output=True, check=True,
        ).stdout  # fmt: skip
        subprocess.run(["tar", "-x", "-C", str(dest)], input=tar, check=True)
    arch = subprocess.run(
        ["git", "archive", rev, "--", *paths], cwd=ROOT, capture_output=True, check=True
    )
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch.stdout, check=True)
    return dest


@dataclasses.dataclass(frozen=True)
class Side:
    """One measured configuration: the code under ``root``, with ``sets`` and, ``sequential``,
    the segmentation after tracking instead of beside it."""

    root: Path
    sets: tuple[str, ...] = ()
    sequential: bool = False
    concurrent: bool = False


def parse_variant(text: str, sets: list[str]) -> tuple[str, Side]:
    """``LABEL;KEY=VALUE;...;sequential`` (``--variant``) as a side of this tree, on top of the
    run's ``--set`` values; ValueError naming what is wrong."""
    label, *items = [p.strip() for p in text.split(";")]
    if not label or "=" in label:
        raise ValueError(f"--variant {text!r}: expected LABEL;KEY=VALUE;...[;sequential]")
    extra = [i for i in items if i and i not in ("sequential", "concurrent")]
    for item in extra:
        if "=" not in item:
            raise ValueError(
                f"--variant {text!r}: {item!r} is neither KEY=VALUE nor sequential nor concurrent"
            )
    if "sequential" in items and "concurrent" in items:
        raise ValueError(f"--variant {text!r}: sequential and concurrent exclude each other")
    return label, Side(ROOT, (*sets, *extra), "sequential" in items, "concurrent" in items)


def run_side(side: Side, folder: Path, frames: int, profile: Path | None = None) -> dict[str, Any]:
    """One replay in a fresh process whose imports come from ``side.root``."""
    code_root = side.root
    with tempfile.NamedTemporaryFile("r", suffix=".json") as out:
        env = dict(os.environ, PYTHONPATH=str(code_root))
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(folder)]
        cmd += ["--frames", str(frames), "--worker-out", out.name]
        for s in side.sets:
            cmd += ["--set", s]
        if side.sequential:
            cmd += ["--sequential"]
        if side.concurrent:
            cmd += ["--concurrent"]
        if profile is not None:
            cmd += ["--profile", str(profile)]
        subprocess.run(cmd, cwd=code_root, env=env, check=True)
        return json.loads(Path(out.name).read_text())


def summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Median and p95 per stage over every frame of ``runs`` (the first 5 frames of each left out:
    start-up), wall and CPU ms, and ``perception`` = the step less the grid rebuild."""
    out: dict[str, Any] = {}
    cols = {
        s: np.concatenate([np.asarray(r["per_frame_ms"][s])[5:] for r in runs])
        for s in (*STAGES, "step")
    }
    cols["perception"] = cols["step"] - cols["grid"]
    for s, a in cols.items():
        out[s] = {
            "wall_median": float(np.median(a[:, 0])),
            "wall_p95": float(np.percentile(a[:, 0], 95)),
            "wall_mean": float(a[:, 0].mean()),
            "cpu_median": float(np.median(a[:, 1])),
            "cpu_p95": float(np.percentile(a[:, 1], 95)),
            "cpu_mean": float(a[:, 1].mean()),
        }
    n = sum(r["frames"] for r in runs)
    out["ba_worker_cpu_ms_per_frame"] = 1e3 * sum(r["worker_cpu_s"] for r in runs) / max(n, 1)
    out["ate_cm"] = [None if r["ate_m"] is None else 100 * r["ate_m"] for r in runs]
    out["tracked"] = [r["tracked"] for r in runs]
    out["frames"] = [r["frames"] for r in runs]
    out["columns"] = [r["columns"] for r in runs]
    out["load_average"] = [r["load_average"] for r in runs]
    out["concurrent_segmentation"] = [bool(r.get("concurrent_segmentation")) for r in runs]
    return out


def ratios(sides: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """The first side's perception figures over each other side's (below 1: the first is
    quicker): wall median, wall p95 and CPU median."""
    names = list(sides)
    first = sides[names[0]]["perception"]
    return {
        n: {
            k: first[k] / sides[n]["perception"][k]
            if sides[n]["perception"][k] > 0
            else float("nan")
            for k in ("wall_median", "wall_p95", "cpu_median")
        }
        for n in names[1:]
    }


def table(sides: dict[str, dict[str, Any]]) -> str:
    names = list(sides)
    head = "| stage | " + " | ".join(f"{n}: wall median / p95 | {n}: CPU median" for n in names)
    lines = [head + " |", "|---|" + "---|---|" * len(names)]
    for s in ("slam", "seg", "costmap", "dense", "mapper", "perception", "grid", "step"):
        row = [s if s != "perception" else "**perception** (step - grid)"]
        for n in names:
            v = sides[n][s]
            row.append(f"{v['wall_median']:.1f} / {v['wall_p95']:.1f}")
            row.append(f"{v['cpu_median']:.1f}")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "perception_speed")
    ap.add_argument("--world", default="viaduct_6")
    ap.add_argument("--frames", type=int, default=300, help="frames replayed (10 Hz)")
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--clean-sensor",
        action="store_true",
        help="render without the simulator's realistic sensor (lens, blur, D435 depth, ...)",
    )
    ap.add_argument("--compare", default=None, help="a git revision re-measured in the same run")
    ap.add_argument(
        "--compare-paths",
        nargs="*",
        default=[],
        help="with --compare: only these paths from REV, the rest as in this tree",
    )
    ap.add_argument(
        "--variant",
        action="append",
        default=[],
        help="'LABEL;KEY=VALUE;...[;sequential]': this tree again, with these --set values "
        "(sequential: segmentation after tracking, not beside it)",
    )
    ap.add_argument(
        "--profile",
        type=Path,
        default=None,
        help="cProfile stats of this tree's step thread (first run) written to this file",
    )
    ap.add_argument("--repeats", type=int, default=2, help="runs of each side, alternating")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="KEY=VALUE config")
    ap.add_argument(
        "--results", type=Path, default=None, help="write docs/results/perception_speed"
    )
    ap.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--worker-out", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--sequential", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--concurrent", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        res = replay(
            args.worker, args.frames, args.sets, args.sequential, args.profile, args.concurrent
        )
        args.worker_out.write_text(json.dumps(res) + "\n")
        return 0
    try:
        width, height = (int(x) for x in args.resolution.lower().split("x"))
    except ValueError:
        print(f"--resolution {args.resolution!r}: expected WIDTHxHEIGHT", file=sys.stderr)
        return 2
    if args.frames < 10 or args.repeats < 1:
        print("--frames must be >= 10 and --repeats >= 1", file=sys.stderr)
        return 2
    roots: dict[str, Side] = {"this tree": Side(ROOT, tuple(args.sets))}
    for text in args.variant:
        try:
            label, side = parse_variant(text, args.sets)
        except ValueError as exc:
            print(exc, file=sys.stderr)
            return 2
        if label in roots:
            print(f"--variant {text!r}: label {label!r} used twice", file=sys.stderr)
            return 2
        roots[label] = side
    sensor = "clean" if args.clean_sensor else "sensor"
    folder = record_frames(
        args.cache / f"{args.world}_{width}x{height}_seed{args.seed}_{sensor}",
        args.world, args.frames, width, height, args.seed, 0.1, not args.clean_sensor,
    )  # fmt: skip
    if args.compare:
        label = f"{args.compare}" + (
            " (" + ", ".join(args.compare_paths) + ")" if args.compare_paths else ""
        )
        roots[label] = Side(unpack(args.compare, args.cache, args.compare_paths), tuple(args.sets))
    runs: dict[str, list[dict[str, Any]]] = {n: [] for n in roots}
    for rep in range(args.repeats):
        for name, root in roots.items() if rep % 2 == 0 else reversed(list(roots.items())):
            print(f"run {rep + 1}/{args.repeats}: {name} ...", flush=True)
            prof = args.profile if rep == 0 and name == "this tree" else None
            r = run_side(root, folder, args.frames, prof)
            runs[name].append(r)
            p = np.asarray(r["per_frame_ms"]["step"])[5:, 0]
            print(f"  step median {np.median(p):.1f} ms, ATE {r['ate_m']}, code {r['code'][0]}")
    sides = {n: summary(rs) for n, rs in runs.items()}
    for n, side in roots.items():
        sides[n]["sets"] = list(side.sets)
    body = _page(args, sides, folder)
    print(body)
    if args.results is not None:
        from executive.io.provenance import provenance, write_result

        data = {
            "provenance": provenance(),
            "frames_folder": str(folder.relative_to(ROOT))
            if folder.is_relative_to(ROOT)
            else folder.name,
            "sides": sides,
            "ratios": ratios(sides),
        }
        write_result(
            "perception_speed", data, "Perception speed per 640x480 frame", body, args.results
        )
    return 0


def _page(args: argparse.Namespace, sides: dict[str, dict[str, Any]], folder: Path) -> str:
    first = next(iter(sides.values()))
    parts = [
        f"{args.world} survey, {args.resolution}, {args.frames} frames at 10 Hz with wheel "
        f"odometry, rendered with the simulator's realistic sensor "
        f"{'off' if args.clean_sensor else 'on'}, replayed through the mission's `perceive_step` (default configuration: "
        f"asynchronous local BA, segmentation network, dense voxels); {args.repeats} run(s) "
        "per side, alternating; medians and p95 over every frame but each run's first 5. "
        "Wall time depends on what else the machine runs (1-min load averages below). A "
        "stage's CPU is its calling thread's (the segmentation runs on its own thread beside "
        "SLAM where the side says so); the step's is the whole process's, helper threads of "
        "onnxruntime and OpenCV included.",
        "",
        table(sides),
        "",
    ]
    lead = next(iter(sides.keys()))
    for n, r in ratios(sides).items():
        parts.append(
            f"- perception, {lead} / {n}: wall median {r['wall_median']:.2f}, wall p95 "
            f"{r['wall_p95']:.2f}, CPU median {r['cpu_median']:.2f}."
        )
    for n, s in sides.items():
        load = ", ".join(f"{a[0][0]:.1f}-{a[1][0]:.1f}" for a in s["load_average"])
        ate_s = ", ".join("-" if a is None else f"{a:.2f}" for a in s["ate_cm"])
        how = "beside SLAM" if all(s["concurrent_segmentation"]) else "after SLAM"
        sets = ", ".join(s.get("sets", [])) or "no --set"
        parts.append(
            f"- {n} ({sets}; segmentation {how}): ATE {ate_s} cm, tracked {s['tracked']} of "
            f"{s['frames']}, columns "
            f"{s['columns']}, BA worker {s['ba_worker_cpu_ms_per_frame']:.1f} CPU ms per frame "
            f"(another process, off the frame's path), 1-min load average {load}."
        )
    del first
    return "\n".join(parts)


if __name__ == "__main__":
    sys.exit(main())
