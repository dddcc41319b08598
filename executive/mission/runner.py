"""The mission runner: builds the robot, perception, mapping and navigation, loads the tree, ticks
it at 10 Hz on the robot's clock (``robot.step(0.1)`` per tick) and writes the mission outputs
(DESIGN.md): ``images/``, ``captures.jsonl``, ``summary.json``, ``map.json``, ``ticks.jsonl`` and
``report.html``. SIGINT/SIGTERM stop the robot and end the mission with outcome ``interrupted``.

Ground truth (sim only) is read here for the records alone (``pose_world``, ``start_pose_world``,
``map_to_world``, the segmentation confusion, the collision events); the tree never sees it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal, TextIO

import numpy as np
import py_trees
from py_trees.common import Status

from behaviors.base import setup_tree
from behaviors.services import CaptureSink, LiveView, MissionServices
from behaviors.world_model import MissionQueries, Target, World
from core.geometry import relative
from core.labels import NUM_CLASSES
from executive.config import MissionConfig, write_config
from executive.io.atomic import (
    AppendLog,
    StorageError,
    repair_tail,
    save_npy_atomic,
    write_text_atomic,
)
from executive.io.summary import (
    ColumnRecord,
    MissionSummary,
    Outcome,
    StorageErrorRecord,
    SummaryError,
)
from executive.mission.captures import CaptureStore, read_jsonl, write_json_atomic
from executive.mission.run_folder import RunFolder
from executive.mission.time_budget import TimeBudget
from robots.port import Pose2D, Robot

_ErrorKey = Literal[
    "map_error", "export_error", "trajectory_error", "ticks_error", "captures_error"
]
"""The summary fields that say why a final output other than a file write failed."""


class MissionError(RuntimeError):
    """A mission ended by an unexpected exception (outcome ``error``, exit code 4), raised after
    its outputs and summary were written and the robot closed; the exception is ``__cause__``."""

    def __init__(self, message: str, summary_path: Path | None = None) -> None:
        super().__init__(message)
        self.summary_path = summary_path
        """Where the summary was written (None: it could not be)."""


class _TickError(RuntimeError):
    """An exception out of a tree tick, its message prefixed with the node's file and line."""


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
    A line is written when a status changed, and at least once per ``period_s`` of robot time;
    each is appended whole and handed to the OS at once, so a kill loses none already written.

    A resumed segment first cuts the torn last line a kill left (``cut_bytes``) and writes a
    marker ``{"segment": n, "t": ..., "resumed": true, "cut_bytes": ...}``: its lines never glue
    onto the killed segment's, and readers see where the robot clock restarted."""

    def __init__(
        self, path: Path, period_s: float = 1.0, resume: bool = False, t_s: float = 0.0
    ) -> None:
        self.path = path
        self.cut_bytes = repair_tail(path) if resume else 0
        self.segment = 1
        """1 for a fresh mission, one more than the last marker's for a resumed one."""
        if resume:
            marks = [r["segment"] for r in read_jsonl(path) if isinstance(r.get("segment"), int)]
            self.segment = max([1, *marks]) + 1
        self._f = AppendLog(path)
        self._last: dict[str, str] = {}
        self._t_last = -math.inf
        self.period_s = period_s
        self.lines = 0
        if resume:
            marker = {
                "segment": self.segment,
                "t": round(float(t_s), 3),
                "resumed": True,
                "cut_bytes": self.cut_bytes,
            }
            self._f.append(json.dumps(marker, separators=(",", ":")))

    def log(
        self,
        tick: int,
        t: float,
        root: py_trees.behaviour.Behaviour,
        extra: dict[str, Any],
        force: bool = False,
    ) -> None:
        """Append the tick's line if a status changed, ``period_s`` passed or ``force``."""
        changes = {}
        for node in root.iterate():
            st = node.status.name
            if self._last.get(node.name) != st:
                changes[node.name] = st
                self._last[node.name] = st
        if not changes and not force and t - self._t_last < self.period_s:
            return
        self._t_last = t
        rec = {"tick": tick, "t": round(t, 3), "status": changes, **extra}
        self._f.append(json.dumps(rec, separators=(",", ":")))
        self.lines += 1

    def close(self) -> None:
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


def with_robot_camera(cfg: MissionConfig, robot: Robot) -> MissionConfig:
    """``cfg`` with what it leaves to the robot filled in from it: the colour camera's
    rolling-shutter readout (``slam.rolling_shutter_s`` unset: ``Robot.camera_readout_s``)."""
    if cfg.slam.rolling_shutter_s is not None:
        return cfg
    slam = dataclasses.replace(cfg.slam, rolling_shutter_s=float(robot.camera_readout_s))
    return dataclasses.replace(cfg, slam=slam)


def make_world_model(cfg: MissionConfig, robot: Robot) -> World:
    """The mission's services (real perception, mapping, costmap and navigation, each from its
    section of ``cfg``) with fresh beliefs."""
    from mapping import ColumnMapper
    from mapping.costmap import CostmapParams, MissionCostmap
    from mapping.dense import DepthPoints
    from navigation import recovery
    from navigation.footprint import Footprint
    from navigation.limits import KinematicLimits
    from navigation.navigator import Navigator
    from perception.segmentation import make_segmenter
    from perception.slam import Slam

    limits = KinematicLimits.from_spec(robot.spec)
    # the navigator's yaw-rate cap holds for the recoveries too
    limits = dataclasses.replace(limits, max_w=min(limits.max_w, cfg.navigation.max_w_radps))
    slam = Slam(robot.intrinsics, with_robot_camera(cfg, robot).slam, T_base_cam=robot.T_base_cam)
    seg = cfg.segmentation
    segmenter = (
        make_segmenter("model", model_path=seg.model_path, threads=seg.threads)
        if seg.kind == "model"
        else make_segmenter(seg.kind)
    )
    params = dataclasses.replace(cfg.mission)  # a copy: the mission's settings are its own
    costmap = MissionCostmap(
        cfg.grid,
        robot_radius_m=robot.spec.footprint_radius_m,
        params=CostmapParams(
            memory_s=params.grid_memory_s,
            workspace_margin_m=params.workspace_margin_m,
            live_obstacles=cfg.dense.live_obstacles,
            live_range_m=params.live_obstacle_range_m,
            live_box_margin_m=params.live_box_margin_m,
        ),
    )

    navigator = Navigator(limits, cfg.navigation, Footprint.by_model(robot.spec.model))

    recovery_factory = recovery.RecoveryMotions(
        limits,
        Footprint.by_model(robot.spec.model),
        spin_checks_polygon=navigator.footprint is not None,
    )

    services = MissionServices(
        robot=robot,
        slam=slam,
        segmenter=segmenter,
        mapper=ColumnMapper(cfg.mapping),
        navigator=navigator,
        params=params,
        costmap=costmap,
        recovery_factory=recovery_factory,
        dense=DepthPoints(cfg.dense.sampling) if cfg.dense.enabled else None,
    )
    return World(services)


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
        self.budget = TimeBudget()
        """Robot time per activity and face (``summary.json`` ``time_budget``)."""

    def on_tick(self, wm: World, root: py_trees.behaviour.Behaviour, dt_s: float) -> None:
        """Put the coming ``dt_s`` of robot time in the running leaf's activity."""
        tip = root.tip()
        odom = wm.perception.odom
        target = wm.faces.current_target
        self.budget.add(
            dt_s,
            type(tip).__name__ if tip is not None else None,
            float(odom.v_mps) if odom is not None else 0.0,
            float(odom.w_radps) if odom is not None else 0.0,
            (int(target.column_id), int(target.face)) if target is not None else None,
        )

    def on_frame(self, wm: MissionQueries) -> None:
        self.frames += 1
        self.seg_ms.append(wm.log.stats.get("seg_ms", 0.0))
        self.slam_ms.append(wm.log.stats.get("slam_ms", 0.0))
        frame = wm.perception.frame
        if frame is not None and frame.gt_labels is not None and wm.perception.labels is not None:
            gt = frame.gt_labels[::4, ::4].astype(np.int64).ravel()
            pr = np.asarray(wm.perception.labels)[::4, ::4].astype(np.int64).ravel()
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


def _matrix_list(T: Any) -> list[float] | None:
    """A 4x4 pose as 16 row-major numbers (captures.jsonl), or None."""
    if T is None:
        return None
    M = np.asarray(T, dtype=float)
    if M.shape != (4, 4) or not np.isfinite(M).all():
        return None
    return [round(float(v), 6) for v in M.ravel()]


def _collision_records(
    robot: Robot, wm: World, root: py_trees.behaviour.Behaviour, since: int, start: Pose2D | None
) -> list[dict[str, Any]]:
    """The robot's contact onsets from the ``since``-th on (sim: ``SimRobot.collision_events``;
    none on a robot without them), each with what the mission was doing when it drove there:
    the tick, the running leaf (``node`` its name, ``leaf`` its type), the tracking state, the
    believed pose and the cost the mission's grid held at the contact point (map frame; null
    without a grid), the ``ticks.jsonl`` / ``summary.json`` record of a collision."""
    events = getattr(robot, "collision_events", None)
    new = events(since) if callable(events) else []
    if not new:  # the usual tick: no tree walk for the running leaf
        return []
    tip = root.tip()
    grid = wm.costmap.grid
    out = []
    for ev in new:
        cost = None
        if hasattr(grid, "cost_at") and start is not None:
            c = relative(start, Pose2D(ev.contact_xy[0], ev.contact_xy[1], 0.0))
            cost = int(grid.cost_at(np.array([c.x, c.y])))
        out.append(
            {
                "t": round(float(ev.t_s), 3),
                "tick": wm.log.tick_index,
                "body": ev.body,
                "pose_world": _pose_list(ev.pose),
                "contact_xy": [round(float(v), 4) for v in ev.contact_xy],
                "depth_m": round(float(ev.depth_m), 4),
                "cmd": [round(float(v), 4) for v in ev.cmd],
                "velocity": [round(float(v), 4) for v in ev.velocity],
                "node": tip.name if tip is not None else None,
                "leaf": type(tip).__name__ if tip is not None else None,
                "tracking": wm.perception.tracking.name,
                "pose": _pose_list(wm.perception.pose),
                "grid_cost": cost,
            }
        )
    return out


def _camera_record(robot: Robot, wm: World, frame: Any) -> dict[str, Any]:
    """The camera of one capture (captures.jsonl): ``T_world_cam`` (sim ground truth, else
    null), ``T_map_cam`` (the SLAM's pose of that frame), ``intrinsics``, ``tilt_rad`` (the
    camera's upward tilt from the mount; 0 without a tilt head) and, on a robot with a camera
    lift, ``lift_m`` (its measured position)."""
    T_wc = getattr(robot, "last_frame_T_world_cam", None)
    track = wm.perception.track
    K = getattr(frame, "intrinsics", None) or robot.intrinsics
    tilt = getattr(robot, "tilt_rad", None)
    return {
        "T_world_cam": _matrix_list(T_wc()) if callable(T_wc) else None,
        "T_map_cam": _matrix_list(getattr(track, "T_map_cam", None)),
        "intrinsics": {
            "fx": round(float(K.fx), 4),
            "fy": round(float(K.fy), 4),
            "cx": round(float(K.cx), 4),
            "cy": round(float(K.cy), 4),
            "width": int(K.width),
            "height": int(K.height),
        },
        "tilt_rad": round(float(tilt() if callable(tilt) else (tilt or 0.0)), 5),
        **({"lift_m": round(float(robot.lift_m()), 4)} if robot.spec.lift is not None else {}),
    }


def _resume_faces(wm: World, done: list[dict[str, Any]], tol_m: float = 0.5) -> Callable[[], None]:
    """Mark faces of the map done when a previous run finished a face with a goal within
    ``tol_m`` (the map frame of a restarted sim mission is the same start pose)."""
    goals = [np.asarray(d["goal"][:2], dtype=float) for d in done if d.get("goal")]

    def apply() -> None:
        if not goals:
            return
        for col in wm.services.mapper.columns():
            for g in wm.face_goals(int(col.id)):
                key = (int(col.id), int(g.face))
                if key in wm.faces.done:
                    continue
                near = [q for q in goals if np.hypot(*(np.array([g.x, g.y]) - q)) < tol_m]
                if near:
                    wm.mark_done(Target(*key))
                    if (
                        key in wm.faces.captured_at
                    ):  # taken from the earlier run's goal, not from here
                        width = wm.faces.captured_at[key][2]
                        wm.faces.captured_at[key] = (float(near[0][0]), float(near[0][1]), width)

    return apply


def run_mission(
    cfg: MissionConfig,
    stream: TextIO | None = None,
    robot_factory: Callable[[MissionConfig], tuple[Robot, Any]] | None = None,
    world_model_factory: Callable[[MissionConfig, Robot], World] | None = None,
) -> MissionSummary:
    """Run one mission; returns the summary (also written to ``cfg.out/summary.json``).
    The factories replace the real robot / perception stack (tests use ``behaviors.testing``).

    Whatever ends the mission, the robot is stopped and closed and the outputs and summary are
    written first. A failed write of the run folder then raises its StorageError (outcome
    ``storage_error``, exit 3), any other exception MissionError (outcome ``error``, exit 4);
    an unwritable ``cfg.out`` raises StorageError before the robot is made."""
    from executive.report.page import write_report
    from trees.loader import load_tree

    out = sys.stderr if stream is None else stream  # progress lines: stdout stays for output
    py_trees.blackboard.Blackboard.clear()  # no state from an earlier mission in this process
    tree = load_tree(cfg.tree)  # bad input fails before anything starts or is written
    CaptureStore.check_folder(cfg.out, resume=cfg.resume)
    if robot_factory is None and cfg.robot.kind == "sim":
        from sim.world import load_world

        load_world(cfg.world)
    folder = RunFolder.prepare(cfg.out, resume=cfg.resume)  # unwritable: fails before the robot
    try:
        robot, world = (robot_factory or make_robot)(cfg)
        cfg = with_robot_camera(cfg, robot)  # what config.yaml and the bag record
        if cfg.bag is not None:  # record what the mission sees and does (executive/mission/bag.py)
            from executive.mission.bag import RecordingRobot

            robot = RecordingRobot.open(robot, cfg, events=lambda: wm.log.timeline if wm else [])
    except BaseException:
        folder.abandon()
        raise
    wall0 = time.monotonic()
    summary = MissionSummary(
        world=getattr(world, "name", cfg.world) if cfg.robot.kind == "sim" else None,
        world_file=str(getattr(world, "path", cfg.world)) if world is not None else None,
        tree=str(tree.path),
        seed=cfg.seed,
        standoff_m=cfg.mission.standoff_m,
        robot=cfg.robot.kind,
        segmenter=cfg.segmentation.kind,
        faults=cfg.robot.faults,
        outcome=Outcome.ERROR,
    )
    viz = None
    viz_active = False
    ticks: TickLog | None = None
    store: CaptureStore | None = None
    wm: World | None = None
    recorder = MissionRecorder(robot)
    message = ""
    outcome: Outcome | None = None
    failure: BaseException | None = None
    try:
        robot.setup()
        if cfg.resume:
            folder.archive_segment()  # the last segment's summary, map and trajectories
            summary.previous_segments = folder.previous_segments()
        ticks = TickLog(cfg.out / "ticks.jsonl", resume=cfg.resume, t_s=float(robot.now()))
        summary.segment = ticks.segment
        wm_ready = (world_model_factory or make_world_model)(cfg, robot)  # loads the models
        store = CaptureStore(cfg.out, resume=cfg.resume)
        write_config(cfg.out, cfg)  # the full resolved configuration; --resume reads it
        if cfg.resume:
            summary.resume_repairs = {
                "captures_cut_bytes": store.repairs["captures_cut_bytes"],
                "orphan_images": store.repairs["orphan_images"],
                "tmp_files": store.repairs["tmp_files"] + folder.tmp_removed,
                "ticks_cut_bytes": ticks.cut_bytes,
            }
        start_world = robot.ground_truth_pose()
        summary.start_pose_world = _pose_list(start_world)
        summary.map_to_world = _pose_list(start_world)
        wm = wm_ready
        wm.use(on_frame=recorder.on_frame)
        from executive.viz import MissionViz

        viz = MissionViz.create(
            cfg.viz.mode, cfg.viz.rrd_path, tree_display=cfg.viz.tree_display, params=cfg.viz.log
        )
        # the base class is the no-op view: with it, nothing is computed for logging at all
        viz_active = type(viz) is not MissionViz
        live_view: LiveView = viz  # mypy checks the view against the tree's Protocol
        wm.use(viz=live_view)
        viz.set_cameras(robot.T_base_cam, robot.capture_intrinsics())
        if world is not None and start_world is not None:
            viz.log_world_truth(world, start_world.as_list())
        capture_store = store

        def sink(target: Target, frame: Any, labels: Any, meta: dict[str, Any]) -> dict[str, Any]:
            meta = dict(meta)
            meta["pose_world"] = _pose_list(robot.ground_truth_pose())
            camera = _camera_record(robot, wm_ready, frame)
            if meta.get("stream") == "inspection":  # the truth of the inspection image's camera
                T_cap = getattr(robot, "last_capture_T_world_cam", None)
                camera["T_world_cam"] = _matrix_list(T_cap()) if callable(T_cap) else None
            # what the capture measured itself (its camera pose at the measured tilt) stands
            meta.update({k: v for k, v in camera.items() if k not in meta})
            return capture_store.save(frame.rgb, meta).record

        capture_sink: CaptureSink = sink
        wm.use(capture_sink=capture_sink)
        wm.install()
        resume_apply = (
            _resume_faces(wm, store.done_faces(cfg.images_per_face)) if cfg.resume else None
        )
        if cfg.resume:
            summary.resumed_faces = len(store.done_faces(cfg.images_per_face))
        setup_tree(tree.root, wm.services)  # as py_trees_ros hands node=
        next_progress = 0.0
        # contact onsets so far (summary.json); those since the last tick line go on the next
        collisions: list[dict[str, Any]] = []
        logged = 0
        if callable(getattr(robot, "collision_events", None)):
            summary.collision_events = collisions
        with _Interrupt() as intr:
            while outcome is None:
                if intr.signal is not None:
                    outcome = Outcome.INTERRUPTED
                    message = f"signal {signal.Signals(intr.signal).name}"
                    break
                t = robot.now()
                if t >= cfg.max_sim_time_s - 1e-9:
                    outcome = Outcome.TIMEOUT
                    break
                tick_t0 = time.perf_counter()
                wm.log.tick_index += 1
                if resume_apply is not None:
                    resume_apply()
                try:
                    tree.root.tick_once()
                except StorageError:
                    raise
                except Exception as exc:
                    node = tree.root.tip() or tree.root
                    raise _TickError(f"{tree.where(node)}: {type(exc).__name__}: {exc}") from exc
                tick_ms = (time.perf_counter() - tick_t0) * 1e3
                extra: dict[str, Any] = {
                    "pose": _pose_list(wm.perception.pose),
                    "pose_world": _pose_list(robot.ground_truth_pose()),
                    "tracking": wm.perception.tracking.name,
                    "tick_ms": round(tick_ms, 2),
                }
                if (
                    wm.log.last_nav_error is not None
                    and wm.log.last_nav_error[0] == wm.log.tick_index
                ):
                    extra["nav_error"] = wm.log.last_nav_error[1].value
                if wm.perception.frame_tick == wm.log.tick_index:
                    extra["seg_ms"] = round(wm.log.stats.get("seg_ms", 0.0), 2)
                    extra["slam_ms"] = round(wm.log.stats.get("slam_ms", 0.0), 2)
                if logged < len(collisions):  # the onsets of the step since the last tick
                    extra["collisions"] = collisions[logged:]
                    logged = len(collisions)
                ticks.log(wm.log.tick_index, t, tree.root, extra, force="collisions" in extra)
                if tree.root.status == Status.SUCCESS:
                    outcome = Outcome.COMPLETED
                elif tree.root.status == Status.FAILURE:
                    outcome = Outcome.FAILED
                    tip = tree.root.tip()
                    message = tip.feedback_message if tip is not None else ""
                if cfg.progress and t >= next_progress:
                    next_progress = t + cfg.progress_period_s
                    print(_progress_line(wm, t, wall0), file=out, flush=True)
                if viz is not None and viz_active:
                    # the tree every tick (the view shows it only when it changed), the map at 1 Hz
                    _log_viz(viz, wm, tree.root, with_map=wm.log.tick_index % 10 == 0)
                if outcome is None:
                    recorder.on_tick(wm, tree.root, cfg.tick_s)
                    robot.step(cfg.tick_s)
                    collisions += _collision_records(
                        robot, wm, tree.root, len(collisions), start_world
                    )
            if logged < len(collisions):  # the last step's, when the loop ended before a tick
                ticks.log(
                    wm.log.tick_index,
                    robot.now(),
                    tree.root,
                    {"collisions": collisions[logged:]},
                    force=True,
                )
    except KeyboardInterrupt:
        outcome = Outcome.INTERRUPTED
        message = "second interrupt"
    except BaseException as exc:
        failure = _storage_error_in(exc, cfg.out) or exc
        if isinstance(failure, StorageError):
            outcome, message = Outcome.STORAGE_ERROR, str(failure)
        else:
            outcome = Outcome.ERROR
            message = str(exc) if isinstance(exc, _TickError) else f"{type(exc).__name__}: {exc}"
    summary.outcome = outcome
    if message:
        summary.message = " ".join(message.split())  # one line
    if isinstance(failure, StorageError):
        summary.storage_error = _storage_record(failure, cfg.out)
    written, late = _finish(
        cfg, folder, robot, wm, tree, store, ticks, viz, recorder, summary, wall0
    )
    if written is not None:  # the report is built from the summary on disk
        try:
            report = write_report(cfg.out)
            summary.report = str(report)
        except StorageError as exc:
            late = late or exc
            if summary.outcome not in (Outcome.STORAGE_ERROR, Outcome.ERROR):
                _mark_storage_error(summary, exc, cfg.out)
                written = _write_summary(folder, summary)
        except Exception as exc:  # the report is a view; the data is already safe on disk
            summary.report_error = f"{type(exc).__name__}: {exc}"
    if failure is None and late is not None and summary.outcome == Outcome.STORAGE_ERROR:
        failure = late
    if cfg.progress:
        print(_progress_line(wm, robot.now(), wall0) if wm is not None else "", file=out)
        ok = failure is None
        print(f"mission {summary.outcome}" + (f" ({message})" if message and ok else ""), file=out)
        if summary.report is not None:
            print(f"report: {cfg.out / 'report.html'}", file=out, flush=True)
    if isinstance(failure, StorageError):
        failure.summary_path = written
        raise failure
    if failure is not None:
        if not isinstance(failure, Exception):
            raise failure  # SystemExit and the like: outputs are written, let it go on
        raise MissionError(summary.message or "", written) from failure
    return summary


def _storage_error_in(exc: BaseException, out: Path) -> StorageError | None:
    """``exc`` as a StorageError when it is one, or an OSError on a file inside ``out``."""
    if isinstance(exc, StorageError):
        return exc
    if isinstance(exc, OSError) and exc.filename is not None:
        try:
            inside = Path(os.fspath(exc.filename)).resolve().is_relative_to(out.resolve())
        except (OSError, TypeError, ValueError):
            inside = False
        if inside:
            return StorageError.from_os(exc, os.fspath(exc.filename))
    return None


def _storage_record(exc: StorageError, out: Path) -> StorageErrorRecord:
    """What ``summary.json`` says about a storage error: errno, its name, the file (relative to
    the run folder when inside it) and the one-line message."""
    name = str(exc.filename) if exc.filename is not None else None
    if name is not None:
        try:
            name = str(Path(name).resolve().relative_to(out.resolve()))
        except (OSError, ValueError):
            pass
    return {"errno": exc.errno, "code": exc.code, "file": name, "message": str(exc)}


def _mark_storage_error(summary: MissionSummary, exc: StorageError, out: Path) -> None:
    summary.outcome = Outcome.STORAGE_ERROR
    summary.message = str(exc)
    summary.storage_error = _storage_record(exc, out)


def _progress_line(wm: World, t: float, wall0: float) -> str:
    cols = len(wm.services.mapper.columns())
    faces = len(wm.faces.done)
    return (
        f"[t={t:7.1f} s  wall={time.monotonic() - wall0:6.1f} s]  columns mapped {cols}  "
        f"faces done {faces}  skipped {len(wm.faces.skipped)}  tracking {wm.perception.tracking.name}"
    )


def _log_viz(
    viz: Any, wm: World, root: py_trees.behaviour.Behaviour, with_map: bool = True
) -> None:
    from executive.viz import tree_snapshot

    t = wm.now()
    text, statuses = tree_snapshot(root)
    viz.log_tree(t, text, statuses)
    if not with_map:
        return
    try:
        _, xyz = wm.services.slam.map_points()
        goals = [g for c in wm.services.mapper.columns() for g in wm.face_goals(int(c.id))]
        viz.log_map(t, xyz, None, wm.services.mapper.columns(), goals)
    except Exception:  # the live view must never stop a mission
        pass


def _finish(
    cfg: MissionConfig,
    folder: RunFolder,
    robot: Robot,
    wm: World | None,
    tree: Any,
    store: CaptureStore | None,
    ticks: TickLog | None,
    viz: Any,
    recorder: MissionRecorder,
    summary: MissionSummary,
    wall0: float,
) -> tuple[Path | None, StorageError | None]:
    """Stop the robot and flush every output, whatever ended the mission, then close the robot.
    A final output that cannot be written is listed in ``not_written`` and (unless the mission
    ended in an error already) makes the outcome ``storage_error``. Returns where the summary was
    written (None: it could not be) and the first storage error of these writes."""
    try:
        robot.stop()
    except Exception:
        pass
    try:
        if tree is not None and tree.root.status == Status.RUNNING:
            tree.root.stop(Status.INVALID)
    except Exception:
        pass
    failed: list[StorageError] = []
    not_written: list[str] = []

    def attempt(name: str, error_key: _ErrorKey, write: Callable[[], None]) -> None:
        try:
            write()
        except StorageError as exc:
            failed.append(exc)
            not_written.append(name)
        except Exception as exc:
            setattr(summary, error_key, f"{type(exc).__name__}: {exc}")

    try:
        try:
            summary.sim_time_s = round(float(robot.now()), 2)
            summary.collisions = int(robot.collisions())
        except Exception as exc:
            summary.robot_error = f"{type(exc).__name__}: {exc}"
        summary.wall_time_s = round(time.monotonic() - wall0, 2)
        robot_stats = getattr(robot, "stats", None)
        if callable(robot_stats):
            try:
                summary.robot_stats = robot_stats()
            except Exception as exc:
                summary.robot_stats = {"error": f"{type(exc).__name__}: {exc}"}
        records = list(store.all_records()) if store is not None else []
        faces = sorted({(int(r["column"]), int(r["face"])) for r in records})
        summary.images = len(records)
        if store is not None:
            summary.images_this_segment = len(store.records)
        if wm is not None:
            summary.columns_mapped = len(wm.services.mapper.columns())
            summary.faces_captured = len(wm.faces.done)
            summary.faces_skipped = sorted(wm.faces.skipped)
            summary.faces_done = sorted(wm.faces.done)
            summary.faces_reopened = sorted(wm.faces.reopens)
            summary.faces_with_images = faces
            summary.nav_failures = wm.log.nav_failures
            summary.nav_failures_by_kind = dict(sorted(wm.log.nav_failures_by_kind.items()))
            summary.faces_skipped_reasons = [
                {
                    "column": k[0],
                    "face": k[1],
                    "reason": wm.faces.skip_reasons.get(k, "unspecified"),
                }
                for k in sorted(wm.faces.skipped)
            ]
            if wm.faces.view_plans:  # what each face's view plan promised and could not reach
                summary.view_plans = [wm.faces.view_plans[k] for k in sorted(wm.faces.view_plans)]
            summary.perception_errors = int(wm.log.stats.get("perception_errors", 0))
            slam_stats = getattr(wm.services.slam, "stats", None)
            if isinstance(slam_stats, dict):  # frames, lost, relocalised, BA runs, loop closures
                summary.slam = {str(k): int(v) for k, v in slam_stats.items()}
            summary.ticks = wm.log.tick_index
            summary.timeline = [asdict(e) for e in wm.log.timeline]
            summary.path = [
                [round(v, 3) for v in p]
                for p in wm.perception.path[:: max(1, len(wm.perception.path) // 3000)]
            ]
            summary.columns = [_column_record(wm, c) for c in wm.services.mapper.columns()]
            mapper, slam = wm.services.mapper, wm.services.slam
            attempt(
                "map.json",
                "map_error",
                lambda: write_json_atomic(cfg.out / "map.json", mapper.to_json()),
            )
            from executive.io.exports import write_exports  # PLY, Nav2 map (docs/map-schema.md)

            def exports() -> None:
                summary.exports = write_exports(cfg.out, wm)

            attempt("map_points.ply", "export_error", exports)
            attempt(
                "map_points.npy",
                "trajectory_error",
                lambda: save_npy_atomic(
                    cfg.out / "map_points.npy", np.asarray(slam.map_points()[1], dtype=np.float32)
                ),
            )
            attempt(
                "slam_trajectory.txt", "trajectory_error", lambda: _write_slam_trajectory(cfg, slam)
            )
            if recorder.gt_poses:
                attempt(
                    "groundtruth.txt",
                    "trajectory_error",
                    lambda: _write_groundtruth(cfg, recorder, summary),
                )
        else:
            summary.columns_mapped = summary.columns_mapped or 0
            summary.faces_captured = summary.faces_captured or 0
        summary.time_budget = recorder.budget.as_dict()
        summary.segmentation = {
            "confusion": recorder.confusion.tolist(),
            "frames": recorder.frames,
        }
        if recorder.frames:
            summary.timing_ms = {
                "segmentation_ms": float(np.mean(recorder.seg_ms)),
                "slam_ms": float(np.mean(recorder.slam_ms)),
            }
        world = getattr(robot, "world", None)
        if world is not None:
            summary.true_columns = [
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
            attempt("ticks.jsonl", "ticks_error", ticks.close)
        if store is not None:
            attempt("captures.jsonl", "captures_error", store.close)
        if not_written:
            summary.not_written = not_written
        if failed and summary.outcome not in (Outcome.STORAGE_ERROR, Outcome.ERROR):
            _mark_storage_error(summary, failed[0], cfg.out)
        return _write_summary(folder, summary), (failed[0] if failed else None)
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


def _write_slam_trajectory(cfg: MissionConfig, slam: Any) -> None:
    from executive.io.tum import format_trajectory

    stamps, poses = slam.trajectory()
    if len(stamps):
        text = format_trajectory(np.asarray(stamps), np.asarray(poses))
        write_text_atomic(cfg.out / "slam_trajectory.txt", text)


def _write_groundtruth(
    cfg: MissionConfig, recorder: MissionRecorder, summary: MissionSummary
) -> None:
    from executive.io.tum import format_trajectory

    T_wm = Pose2D(*summary.map_to_world).T() if summary.map_to_world else np.eye(4)
    gt = np.linalg.inv(T_wm) @ np.asarray(recorder.gt_poses)
    text = format_trajectory(np.asarray(recorder.gt_stamps), gt)
    write_text_atomic(cfg.out / "groundtruth.txt", text)


def _write_summary(folder: RunFolder, summary: MissionSummary) -> Path | None:
    """Write ``summary.json`` if at all possible: the space reserve is freed first, and when the
    full summary still does not fit, a minimal one (``summary.MINIMAL_KEYS``) is tried. Returns
    its path, or None when neither could be written."""
    path = folder.path / "summary.json"
    folder.release_reserve()
    try:
        summary.write(path)
        return path
    except StorageError as exc:
        if summary.outcome not in (Outcome.STORAGE_ERROR, Outcome.ERROR):
            _mark_storage_error(summary, exc, folder.path)
        summary.not_written = [*(summary.not_written or []), "summary.json (full)"]
    try:
        summary.write(path, minimal=True)
        return path
    except StorageError:
        return None


def _column_record(wm: World, col: Any) -> ColumnRecord:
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


def exit_code(summary: MissionSummary | dict[str, Any]) -> int:
    """``bridge-inspect run``'s exit code for a summary (or its JSON object; an old outcome such
    as ``disk_full`` counts as the one it became)."""
    if isinstance(summary, dict):
        try:
            summary = MissionSummary.from_json({"outcome": summary.get("outcome")})
        except SummaryError:
            return 1
    return summary.exit_code()
