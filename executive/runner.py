"""The mission runner: builds the robot, perception, mapping and navigation, loads the tree, ticks
it at 10 Hz on the robot's clock (``robot.step(0.1)`` per tick) and writes the mission outputs
(DESIGN.md): ``images/``, ``captures.jsonl``, ``summary.json``, ``map.json``, ``ticks.jsonl`` and
``report.html``. SIGINT/SIGTERM stop the robot and end the mission with outcome ``interrupted``.

Ground truth (sim only) is read here for the records alone (``pose_world``, ``start_pose_world``,
``map_to_world``, the segmentation confusion); the tree never sees it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import py_trees
from py_trees.common import Status

from behaviors.world_model import Target, WorldModel, install
from executive.captures import CaptureStore, CaptureStoreError, write_json_atomic
from executive.config import MissionConfig, write_config
from perception.labels import NUM_CLASSES
from robots.port import Pose2D, Robot

EXIT_CODES = {
    "completed": 0,
    "failed": 1,
    "timeout": 1,
    "disk_full": 3,
    "error": 4,
    "interrupted": 130,
}


class _Interrupt:
    """SIGINT/SIGTERM set a flag; the loop stops the robot and ends cleanly."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Interrupt:
        import threading

        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signal is not None:  # second Ctrl-C: stop at once
            raise KeyboardInterrupt
        self.signal = signum

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


class TickLog:
    """``ticks.jsonl``: per-node status changes, the pose (map and, in sim, world) and timings.
    A line is written when a status changed, and at least once per ``period_s`` of robot time."""

    def __init__(self, path: Path, period_s: float = 1.0) -> None:
        self.path = path
        self._f = open(path, "a", encoding="utf-8")
        self._last: dict[str, str] = {}
        self._t_last = -math.inf
        self.period_s = period_s
        self.lines = 0

    def log(
        self, tick: int, t: float, root: py_trees.behaviour.Behaviour, extra: dict[str, Any]
    ) -> None:
        changes = {}
        for node in root.iterate():
            st = node.status.name
            if self._last.get(node.name) != st:
                changes[node.name] = st
                self._last[node.name] = st
        if not changes and t - self._t_last < self.period_s:
            return
        self._t_last = t
        rec = {"tick": tick, "t": round(t, 3), "status": changes, **extra}
        self._f.write(json.dumps(rec, separators=(",", ":")) + "\n")
        self.lines += 1
        if self.lines % 20 == 0:
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()


# --- building the parts ----------------------------------------------------------------------------
def make_robot(cfg: MissionConfig) -> tuple[Robot, Any]:
    """The robot (``cfg.robot``) and, in sim, its world."""
    if cfg.robot.kind == "ros2":
        from robots.ros2.driver import Ros2Robot  # lazy: rclpy only when asked for

        return Ros2Robot(), None
    from sim.robot import SimRobot
    from sim.world import load_world

    world = load_world(cfg.world)
    if cfg.robot.model is not None:  # the world file's start pose with another TurtleBot3
        world = dataclasses.replace(
            world, robot=dataclasses.replace(world.robot, model=cfg.robot.model)
        )
    spec = None
    if cfg.robot.faults or getattr(world, "faults", None):
        from sim.faults import apply_to_world, resolve_faults

        spec = resolve_faults(world, cfg.robot.faults)
        world = apply_to_world(world, spec)
    robot: Robot = SimRobot(
        world,
        seed=cfg.seed,
        width=cfg.robot.width,
        height=cfg.robot.height,
        options=cfg.robot.sim,
    )
    if spec is not None:
        from sim.faults import wrap_with_faults

        robot = wrap_with_faults(robot, spec, seed=cfg.seed)
    return robot, world


def make_world_model(cfg: MissionConfig, robot: Robot) -> WorldModel:
    """Real perception, mapping and navigation behind the WorldModel, each from its section
    of ``cfg``."""
    from mapping import ColumnMapper
    from mapping.dense import DepthPoints
    from mapping.grid import GridBuilder, workspace_bounds
    from navigation import recovery
    from navigation.limits import KinematicLimits
    from navigation.navigator import Navigator
    from perception.segmentation import make_segmenter
    from perception.slam import Slam

    limits = KinematicLimits.from_spec(robot.spec)
    # the navigator's yaw-rate cap holds for the recoveries too
    limits = dataclasses.replace(limits, max_w=min(limits.max_w, cfg.navigation.max_w_radps))
    slam = Slam(robot.intrinsics, cfg.slam, T_base_cam=robot.T_base_cam)
    seg = cfg.segmentation
    segmenter = (
        make_segmenter("model", model_path=seg.model_path, threads=seg.threads)
        if seg.kind == "model"
        else make_segmenter(seg.kind)
    )
    grid_builder = GridBuilder(cfg.grid, robot_radius_m=robot.spec.footprint_radius_m)

    def build_grid(wm: WorldModel) -> Any:
        ids, xyz = wm.slam.map_points()
        keep = np.ones(len(ids), dtype=bool)
        if np.isfinite(wm.params.grid_memory_s):
            keep = wm.recently_seen(ids, wm.now() - wm.params.grid_memory_s)
        if wm.grid_clears:
            keep &= ~wm.cleared(ids, xyz)
        xyz = xyz[keep]
        boxes = [c.box for c in wm.mapper.columns()]
        free = np.array([[p[1], p[2]] for p in wm.path[-2000:]]) if wm.path else None
        goal = wm.navigator.goal
        anchors = [] if goal is None else [(float(goal[0]), float(goal[1]))]
        keep_in = workspace_bounds(
            boxes, anchors, wm.params.workspace_margin_m, robot_xy=(wm.pose.x, wm.pose.y)
        )
        live = None
        if cfg.dense.live_obstacles and wm.dense is not None and len(wm.dense.last_xyz):
            live = wm.dense.last_xyz
            near = np.hypot(live[:, 0] - wm.pose.x, live[:, 1] - wm.pose.y)
            live = live[near <= wm.params.live_obstacle_range_m]
            # the columns are in the grid as boxes already: only what the map does not explain
            # (their faces seen live from a pose that drifted a little would fatten them)
            margin = wm.params.live_box_margin_m
            for b in boxes:
                if len(live) == 0:
                    break
                live = live[b.distance_xy(live[:, :2]) > margin]
        return grid_builder.build(
            xyz,
            boxes,
            free_xy=free,
            free_radius_m=robot.spec.footprint_radius_m,
            keep_in=keep_in,
            live_xyz=live,
        )

    def recovery_factory(kind: str, **params: float) -> Any:
        if kind == "Spin":
            return recovery.Spin(params["angle_rad"], limits=limits, max_w=limits.max_w)
        if kind == "BackUp":
            return recovery.BackUp(params["distance_m"], params["speed_mps"], limits=limits)
        if kind == "Wait":
            return recovery.Wait(params["duration_s"], limits=limits)
        raise ValueError(f"unknown recovery {kind!r}")

    wm = WorldModel(
        robot=robot,
        slam=slam,
        segmenter=segmenter,
        mapper=ColumnMapper(cfg.mapping),
        navigator=Navigator(limits, cfg.navigation),
        params=dataclasses.replace(cfg.mission),  # a copy: the mission's state is its own
        grid_builder=build_grid,
        recovery_factory=recovery_factory,
        dense=DepthPoints(cfg.dense.sampling) if cfg.dense.enabled else None,
    )
    wm.stats["_grid_builder"] = 0.0
    wm._grid_builder_obj = grid_builder  # type: ignore[attr-defined]
    return wm


# --- the mission ----------------------------------------------------------------------------------
class MissionRecorder:
    """Evaluation-side records gathered per processed frame (sim ground truth stays here)."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.confusion = np.zeros((NUM_CLASSES, NUM_CLASSES), dtype=np.int64)
        self.gt_stamps: list[float] = []
        self.gt_poses: list[np.ndarray] = []
        self.frames = 0
        self.seg_ms: list[float] = []
        self.slam_ms: list[float] = []

    def on_frame(self, wm: WorldModel) -> None:
        self.frames += 1
        self.seg_ms.append(wm.stats.get("seg_ms", 0.0))
        self.slam_ms.append(wm.stats.get("slam_ms", 0.0))
        builder = getattr(wm, "_grid_builder_obj", None)
        track = wm.track
        if builder is not None and track is not None and wm.tracking == "OK" and len(track.xyz):
            cam = np.asarray(track.T_map_cam)[:3, 3]
            builder.observe(np.asarray(track.xyz), cam)
        frame = wm.frame
        if frame is not None and frame.gt_labels is not None and wm.labels is not None:
            gt = frame.gt_labels[::4, ::4].astype(np.int64).ravel()
            pr = np.asarray(wm.labels)[::4, ::4].astype(np.int64).ravel()
            ok = (gt < NUM_CLASSES) & (pr < NUM_CLASSES)
            self.confusion += np.bincount(
                gt[ok] * NUM_CLASSES + pr[ok], minlength=NUM_CLASSES**2
            ).reshape(NUM_CLASSES, NUM_CLASSES)
        T_wc = getattr(self.robot, "last_frame_T_world_cam", None)
        if callable(T_wc):
            self.gt_stamps.append(float(frame.t) if frame is not None else wm.now())
            self.gt_poses.append(np.asarray(T_wc()))


def _pose_list(p: Pose2D | None) -> list[float] | None:
    return None if p is None else [round(float(v), 4) for v in p.as_list()]


def _resume_faces(
    wm: WorldModel, done: list[dict[str, Any]], tol_m: float = 0.5
) -> Callable[[], None]:
    """Mark faces of the map done when a previous run finished a face with a goal within
    ``tol_m`` (the map frame of a restarted sim mission is the same start pose)."""
    goals = [np.asarray(d["goal"][:2], dtype=float) for d in done if d.get("goal")]

    def apply() -> None:
        if not goals:
            return
        for col in wm.mapper.columns():
            for g in wm.face_goals(int(col.id)):
                key = (int(col.id), int(g.face))
                if key in wm.faces_done:
                    continue
                near = [q for q in goals if np.hypot(*(np.array([g.x, g.y]) - q)) < tol_m]
                if near:
                    wm.mark_done(Target(*key))
                    if key in wm.captured_at:  # taken from the earlier run's goal, not from here
                        width = wm.captured_at[key][2]
                        wm.captured_at[key] = (float(near[0][0]), float(near[0][1]), width)

    return apply


def run_mission(
    cfg: MissionConfig,
    stream: TextIO | None = None,
    robot_factory: Callable[[MissionConfig], tuple[Robot, Any]] | None = None,
    world_model_factory: Callable[[MissionConfig, Robot], WorldModel] | None = None,
) -> dict[str, Any]:
    """Run one mission; returns the summary (also written to ``cfg.out/summary.json``).
    The factories replace the real robot / perception stack (tests use ``behaviors.testing``)."""
    from executive.report import write_report
    from trees.loader import load_tree

    out = sys.stdout if stream is None else stream
    py_trees.blackboard.Blackboard.clear()  # no state from an earlier mission in this process
    tree = load_tree(cfg.tree)  # bad input fails before anything starts or is written
    CaptureStore.check_folder(cfg.out, resume=cfg.resume)
    if robot_factory is None and cfg.robot.kind == "sim":
        from sim.world import load_world

        load_world(cfg.world)
    robot, world = (robot_factory or make_robot)(cfg)
    try:
        robot.setup()
        wm_ready = (world_model_factory or make_world_model)(cfg, robot)  # loads the models
    except BaseException:
        robot.close()
        raise
    store = CaptureStore(cfg.out, resume=cfg.resume)
    write_config(cfg.out, cfg)  # the full resolved configuration; --resume reads it
    wall0 = time.monotonic()
    summary: dict[str, Any] = {
        "world": getattr(world, "name", cfg.world) if cfg.robot.kind == "sim" else None,
        "world_file": str(getattr(world, "path", cfg.world)) if world is not None else None,
        "tree": str(tree.path),
        "seed": cfg.seed,
        "standoff_m": cfg.mission.standoff_m,
        "robot": cfg.robot.kind,
        "segmenter": cfg.segmentation.kind,
        "faults": cfg.robot.faults,
        "outcome": "error",
    }
    viz = None
    viz_active = False
    ticks: TickLog | None = None
    wm: WorldModel | None = None
    recorder = MissionRecorder(robot)
    message = ""
    try:
        start_world = robot.ground_truth_pose()
        summary["start_pose_world"] = _pose_list(start_world)
        summary["map_to_world"] = _pose_list(start_world)
        wm = wm_ready
        wm.on_frame = recorder.on_frame
        from executive.viz import MissionViz

        viz = MissionViz.create(
            cfg.viz.mode, cfg.viz.rrd_path, tree_display=cfg.viz.tree_display, params=cfg.viz.log
        )
        # the base class is the no-op view: with it, nothing is computed for logging at all
        viz_active = type(viz) is not MissionViz
        wm.viz = viz
        if world is not None and start_world is not None:
            viz.log_world_truth(world, start_world.as_list())

        def sink(target: Target, frame: Any, labels: Any, meta: dict[str, Any]) -> dict[str, Any]:
            meta = dict(meta)
            meta["pose_world"] = _pose_list(robot.ground_truth_pose())
            return store.save(frame.rgb, meta).record

        wm.capture_sink = sink
        install(wm)
        resume_apply = (
            _resume_faces(wm, store.done_faces(cfg.images_per_face)) if cfg.resume else None
        )
        if cfg.resume:
            summary["resumed_faces"] = len(store.done_faces(cfg.images_per_face))
        tree.root.setup_with_descendants()
        ticks = TickLog(cfg.out / "ticks.jsonl")
        outcome = None
        next_progress = 0.0
        with _Interrupt() as intr:
            while outcome is None:
                if intr.signal is not None:
                    outcome = "interrupted"
                    message = f"signal {signal.Signals(intr.signal).name}"
                    break
                t = robot.now()
                if t >= cfg.max_sim_time_s - 1e-9:
                    outcome = "timeout"
                    break
                tick_t0 = time.perf_counter()
                wm.tick_index += 1
                if resume_apply is not None:
                    resume_apply()
                try:
                    tree.root.tick_once()
                except CaptureStoreError:
                    raise
                except Exception as exc:
                    node = tree.root.tip() or tree.root
                    raise RuntimeError(f"{tree.where(node)}: {type(exc).__name__}: {exc}") from exc
                tick_ms = (time.perf_counter() - tick_t0) * 1e3
                extra: dict[str, Any] = {
                    "pose": _pose_list(wm.pose),
                    "pose_world": _pose_list(robot.ground_truth_pose()),
                    "tracking": wm.tracking,
                    "tick_ms": round(tick_ms, 2),
                }
                if wm.frame_tick == wm.tick_index:
                    extra["seg_ms"] = round(wm.stats.get("seg_ms", 0.0), 2)
                    extra["slam_ms"] = round(wm.stats.get("slam_ms", 0.0), 2)
                ticks.log(wm.tick_index, t, tree.root, extra)
                if tree.root.status == Status.SUCCESS:
                    outcome = "completed"
                elif tree.root.status == Status.FAILURE:
                    outcome = "failed"
                    tip = tree.root.tip()
                    message = tip.feedback_message if tip is not None else ""
                if cfg.progress and t >= next_progress:
                    next_progress = t + cfg.progress_period_s
                    print(_progress_line(wm, t, wall0), file=out, flush=True)
                if viz is not None and viz_active:
                    # the tree every tick (the view shows it only when it changed), the map at 1 Hz
                    _log_viz(viz, wm, tree.root, with_map=wm.tick_index % 10 == 0)
                if outcome is None:
                    robot.step(cfg.tick_s)
    except CaptureStoreError as exc:
        summary["outcome"] = "disk_full" if getattr(exc, "errno", None) == 28 else "error"
        message = str(exc)
        outcome = summary["outcome"]
    except KeyboardInterrupt:
        outcome = "interrupted"
        message = "second interrupt"
    except BaseException as exc:
        summary["outcome"] = "error"
        summary["message"] = f"{type(exc).__name__}: {exc}"
        _finish(cfg, robot, wm, tree, store, ticks, viz, recorder, summary, wall0)
        raise
    summary["outcome"] = outcome
    if message:
        summary["message"] = message
    _finish(cfg, robot, wm, tree, store, ticks, viz, recorder, summary, wall0)
    try:
        report = write_report(cfg.out)
        summary["report"] = str(report)
    except Exception as exc:  # the report is a view; the data is already safe on disk
        summary["report_error"] = f"{type(exc).__name__}: {exc}"
    if cfg.progress:
        print(_progress_line(wm, robot.now(), wall0) if wm is not None else "", file=out)
        print(f"mission {summary['outcome']}" + (f" ({message})" if message else ""), file=out)
        print(f"report: {cfg.out / 'report.html'}", file=out, flush=True)
    return summary


def _progress_line(wm: WorldModel, t: float, wall0: float) -> str:
    cols = len(wm.mapper.columns())
    faces = len(wm.faces_done)
    return (
        f"[t={t:7.1f} s  wall={time.monotonic() - wall0:6.1f} s]  columns mapped {cols}  "
        f"faces done {faces}  skipped {len(wm.faces_skipped)}  tracking {wm.tracking}"
    )


def _log_viz(
    viz: Any, wm: WorldModel, root: py_trees.behaviour.Behaviour, with_map: bool = True
) -> None:
    from executive.viz import tree_snapshot

    t = wm.now()
    text, statuses = tree_snapshot(root)
    viz.log_tree(t, text, statuses)
    if not with_map:
        return
    try:
        _, xyz = wm.slam.map_points()
        goals = [g for c in wm.mapper.columns() for g in wm.face_goals(int(c.id))]
        viz.log_map(t, xyz, None, wm.mapper.columns(), goals)
    except Exception:  # the live view must never stop a mission
        pass


def _finish(
    cfg: MissionConfig,
    robot: Robot,
    wm: WorldModel | None,
    tree: Any,
    store: CaptureStore,
    ticks: TickLog | None,
    viz: Any,
    recorder: MissionRecorder,
    summary: dict[str, Any],
    wall0: float,
) -> None:
    """Stop the robot and flush every output, whatever ended the mission."""
    try:
        robot.stop()
    except Exception:
        pass
    try:
        if tree is not None and tree.root.status == Status.RUNNING:
            tree.root.stop(Status.INVALID)
    except Exception:
        pass
    summary["sim_time_s"] = round(float(robot.now()), 2)
    summary["wall_time_s"] = round(time.monotonic() - wall0, 2)
    summary["collisions"] = int(robot.collisions())
    robot_stats = getattr(robot, "stats", None)
    if callable(robot_stats):
        try:
            summary["robot_stats"] = robot_stats()
        except Exception as exc:
            summary["robot_stats"] = {"error": f"{type(exc).__name__}: {exc}"}
    records = list(store.all_records())
    faces = sorted({(int(r["column"]), int(r["face"])) for r in records})
    summary["images"] = len(records)
    if wm is not None:
        summary["columns_mapped"] = len(wm.mapper.columns())
        summary["faces_captured"] = len(wm.faces_done)
        summary["faces_skipped"] = [list(k) for k in sorted(wm.faces_skipped)]
        summary["faces_done"] = [list(k) for k in sorted(wm.faces_done)]
        summary["faces_reopened"] = [list(k) for k in sorted(wm.reopens)]
        summary["faces_with_images"] = [list(k) for k in faces]
        summary["nav_failures"] = wm.nav_failures
        summary["perception_errors"] = int(wm.stats.get("perception_errors", 0))
        slam_stats = getattr(wm.slam, "stats", None)
        if isinstance(slam_stats, dict):  # frames, lost, relocalised, BA runs, loop closures ...
            summary["slam"] = {str(k): int(v) for k, v in slam_stats.items()}
        summary["ticks"] = wm.tick_index
        summary["timeline"] = [asdict(e) for e in wm.timeline]
        summary["path"] = [
            [round(v, 3) for v in p] for p in wm.path[:: max(1, len(wm.path) // 3000)]
        ]
        summary["columns"] = [_column_record(wm, c) for c in wm.mapper.columns()]
        try:
            write_json_atomic(cfg.out / "map.json", wm.mapper.to_json())
        except Exception as exc:
            summary["map_error"] = f"{type(exc).__name__}: {exc}"
        try:
            ids, xyz = wm.slam.map_points()
            np.save(cfg.out / "map_points.npy", np.asarray(xyz, dtype=np.float32))
            stamps, poses = wm.slam.trajectory()
            if len(stamps):
                from executive.tum import write_trajectory

                write_trajectory(
                    cfg.out / "slam_trajectory.txt", np.asarray(stamps), np.asarray(poses)
                )
            if recorder.gt_poses:
                from executive.tum import write_trajectory

                T_wm = (
                    Pose2D(*summary["map_to_world"]).T()
                    if summary.get("map_to_world")
                    else np.eye(4)
                )
                gt = np.linalg.inv(T_wm) @ np.asarray(recorder.gt_poses)
                write_trajectory(cfg.out / "groundtruth.txt", np.asarray(recorder.gt_stamps), gt)
        except Exception as exc:
            summary["trajectory_error"] = f"{type(exc).__name__}: {exc}"
    else:
        summary.setdefault("columns_mapped", 0)
        summary.setdefault("faces_captured", 0)
    summary["segmentation"] = {"confusion": recorder.confusion.tolist(), "frames": recorder.frames}
    if recorder.frames:
        summary["timing_ms"] = {
            "segmentation_ms": float(np.mean(recorder.seg_ms)),
            "slam_ms": float(np.mean(recorder.slam_ms)),
        }
    world = getattr(robot, "world", None)
    if world is not None:
        summary["true_columns"] = [
            {
                "id": c.id,
                "x": c.x,
                "y": c.y,
                "width": c.width,
                "depth": c.depth,
                "yaw_rad": c.yaw_rad,
            }
            for c in world.columns
        ]
    if ticks is not None:
        ticks.close()
    store.close()
    try:
        write_json_atomic(cfg.out / "summary.json", summary)
    finally:
        if viz is not None:
            try:
                viz.close()
            except Exception:
                pass
        try:
            robot.close()
        except Exception:
            pass


def _column_record(wm: WorldModel, col: Any) -> dict[str, Any]:
    box = col.box
    return {
        "id": int(col.id),
        "center_xy": [float(v) for v in np.asarray(box.center_xy)],
        "size": [float(v) for v in np.asarray(box.size)],
        "yaw_rad": float(box.yaw_rad),
        "n_points": int(col.n_points),
        "goals": [
            [int(g.face), float(g.x), float(g.y), float(g.yaw), bool(getattr(g, "valid", True))]
            for g in wm.face_goals(int(col.id))
        ],
    }


def exit_code(summary: dict[str, Any]) -> int:
    return EXIT_CODES.get(str(summary.get("outcome")), 1)
