"""Perception leaves: Perceive (SLAM + segmentation + votes + map update, once per tick),
IsTrackingOk, RecoverTracking (stop, turn back along wheel odometry, relocalise).

The pose estimate (SLAM gated by wheel odometry, dead reckoning in between) is
``perception.slam.odometry_gate.PoseFusion``; the grid pipeline is the ``costmap`` service
(``mapping.costmap``): Perceive feeds it each tracked frame's rays and rebuilds the grid."""

from __future__ import annotations

import enum
import math
import time
from typing import Any

import numpy as np

from behaviors.base import READ, WRITE, MissionBehaviour, Status, port
from behaviors.world_model import MissionQueries, pose_from_T, wrap_angle
from core.geometry import Pose2D
from mapping.dense import mix_ids, mix_points
from mapping.parametric_map import MapEvent
from navigation.errors import NavError
from perception.segmentation.segmenter import FrameSegmenter, SegmentationJob
from perception.slam.api import TrackOutcome
from perception.slam.types import TrackingState

OK, LOST = TrackingState.OK, TrackingState.LOST


def as_tracking_state(value: object) -> TrackingState:
    """``value`` (a TrackingState, or its name or value as text, as a test script writes it) as
    a TrackingState; ValueError naming it otherwise. For scripts only (``behaviors.testing``):
    Perceive takes the SLAM's state as the enum it is typed as."""
    if isinstance(value, TrackingState):
        return value
    text = str(value).strip()
    try:
        return TrackingState[text.upper()]
    except KeyError:
        raise ValueError(f"not a tracking state: {value!r}") from None


def perceive_step(
    wm: MissionQueries, frame_period_s: float = 0.0, concurrent_segmentation: bool = False
) -> bool:
    """One perception step: odometry, newest frame through SLAM and the segmenter, label votes
    and the parametric map, costmap evidence and the occupancy grid. Frames are taken at most
    every ``frame_period_s`` (the pose is dead-reckoned on wheel odometry in between). True when
    a frame was processed.

    ``concurrent_segmentation``: the frame is segmented on the segmentation thread while SLAM
    tracks it (``perception.segmentation.segmenter.SegmentationJob``); False (the default)
    segments after tracking, in this thread. On the idle 2-core machine the sequential step was
    the shorter one (SLAM slows by half beside the network and the BA worker:
    docs/perception.md). The labels, the track and the error handling are the same either way."""
    s, per, log = wm.services, wm.perception, wm.log
    t = wm.now()
    odom = s.robot.get_odometry()
    prev_odom = per.odom
    per.odom = odom
    prev_pose = None if prev_odom is None else prev_odom.pose
    due_frame = per.frame is None or t - float(per.frame.t) >= frame_period_s - 1e-6
    frame = s.robot.get_frame() if due_frame else None
    if frame is None:
        per.fusion.predict(prev_pose, odom.pose)  # keep the pose fresh between frames
        return False
    if _head_tilted(wm, frame):
        # the camera is tilted (the robot stands while it is): SLAM models a level camera, so
        # the frame is seen (captures check it) but not tracked; the pose holds on odometry,
        # and the frame's depth shows the structure above the columns (the faces' height)
        per.fusion.predict(prev_pose, odom.pose)
        per.frame, per.frame_tick = frame, log.tick_index
        per.labels = s.segmenter.segment(frame)
        _observe_overhead(wm, frame, per.labels)
        return True
    # the segmentation runs beside the tracking and the costmap evidence, on its own thread
    clock = _ClockedSegmenter(s.segmenter)
    seg = SegmentationJob(clock, frame, background=concurrent_segmentation)
    try:
        t0 = time.perf_counter()
        try:
            track = s.slam.track(frame, odom.pose)
        except Exception as exc:  # a bug on one frame must not strand the robot: count it, go on
            _perception_error(wm, "SLAM", exc, prev_pose, odom.pose)
            return False
        t1 = time.perf_counter()
        per.track = track
        state = track.state
        if not isinstance(state, TrackingState):
            raise TypeError(
                f"{type(s.slam).__name__}.track() returned state {state!r}: expected a "
                "perception.slam.TrackingState (perception.slam.api.TrackOutcome)"
            )
        corrected = bool(track.map_corrected)
        slam_pose = None
        if track.T_map_cam is not None:
            slam_pose = pose_from_T(np.asarray(track.T_map_cam) @ np.linalg.inv(s.robot.T_base_cam))
        if corrected and slam_pose is not None:
            # a loop closure moved the map (and the pose with it) on purpose: the odometry gate must
            # not take the jump for a tracking failure, and boxes and grid are rebuilt from the
            # corrected points below
            per.fusion.gate.reset()
            moved = math.hypot(slam_pose.x - per.pose.x, slam_pose.y - per.pose.y)
            if track.correction == "compass":
                log.count("compass_corrections")
                wm.event("slam", f"compass correction: map turned, robot moved {moved:.2f} m")
            else:
                log.count("loop_closures")
                wm.event("slam", f"loop closure: map corrected, robot moved {moved:.2f} m")
        if state is OK and slam_pose is not None:
            verdict = per.fusion.correct(t, slam_pose, odom.pose)
            if verdict.rejection:
                log.count("gate_rejections")
            if verdict.event is not None:
                wm.event("tracking", verdict.event)
            if verdict.accepted:
                if per.tracking is LOST:
                    wm.event("tracking", "tracking recovered")
                per.lost_since_s = None
            else:
                state = LOST  # SLAM says OK, but its motion contradicts the wheels: do not trust it
        if state is not OK:
            per.fusion.predict(prev_pose, odom.pose)
            if state is LOST and per.tracking is not LOST:
                per.lost_since_s = t
                wm.event("tracking", "tracking lost")
        per.tracking = state
        if state is OK:
            wm.costmap.memory.note_observed(np.asarray(track.point_ids), t)
            if s.costmap is not None and track.T_map_cam is not None and len(track.xyz):
                # the frame's rays: free space between the camera and what it tracked
                s.costmap.observe(np.asarray(track.xyz), np.asarray(track.T_map_cam)[:3, 3])
        try:
            labels = seg.result()
        except Exception as exc:
            _perception_error(wm, "segmentation", exc, None, odom.pose)
            return False
    finally:
        seg.wait()  # an early exit leaves no segmentation running behind this step
    log.stats["consecutive_errors"] = 0.0
    log.stats["slam_ms"] = (t1 - t0) * 1e3
    log.stats["seg_ms"] = clock.ms
    per.frame = frame
    per.labels = labels
    per.frame_tick = log.tick_index
    per.path.append((t, per.pose.x, per.pose.y, per.pose.yaw))

    changed = grew = False
    n = len(track.point_ids) if track.point_ids is not None else 0
    due = bool(track.is_keyframe) or t - per.map_t >= s.params.map_period_s
    if state is OK and n > 0:
        changed, grew = _update_map(wm, frame, labels, track, corrected, due, t)
    if s.on_frame is not None:
        s.on_frame(wm)
    cm = wm.costmap
    # a new column widens the grid's workspace bound: on the grid before it, its face goals can
    # lie off the grid (GOAL_OUTSIDE_MAP when the robot is sent there in the same second)
    if (
        cm.grid is None
        or corrected
        or grew
        or ((changed or due) and t - cm.grid_t >= s.params.grid_period_s)
    ):
        wm.rebuild_grid(t)
    if s.viz is not None:
        try:
            s.viz.log_frame(t, frame, labels)
            s.viz.log_pose(t, per.pose)
        except Exception as exc:  # the live view must never stop a mission
            if log.count("viz_errors") == 1:
                wm.event("viz", f"live view error: {type(exc).__name__}: {exc}")
    return True


class _ClockedSegmenter:
    """``segmenter`` that keeps the wall milliseconds of its last ``segment`` call (the
    mission's ``seg_ms``: beside SLAM, the wait for the labels is not what they cost)."""

    def __init__(self, segmenter: FrameSegmenter) -> None:
        self.segmenter = segmenter
        self.ms = 0.0

    def segment(self, frame: Any) -> np.ndarray:
        t0 = time.perf_counter()
        try:
            return self.segmenter.segment(frame)
        finally:
            self.ms = (time.perf_counter() - t0) * 1e3


def _update_map(
    wm: MissionQueries,
    frame: Any,
    labels: np.ndarray,
    track: TrackOutcome,
    corrected: bool,
    due: bool,
    t: float,
) -> tuple[bool, bool]:
    """Feed the frame's label votes (SLAM points and, with dense points, depth voxels) to the
    column map; (whether it changed, whether a column id it did not have appeared)."""
    s, per = wm.services, wm.perception
    h, w = labels.shape[:2]
    uv = np.asarray(track.pixels, dtype=np.float64)
    u = np.clip(np.round(uv[:, 0]).astype(np.int64), 0, w - 1)
    v = np.clip(np.round(uv[:, 1]).astype(np.int64), 0, h - 1)
    observed_labels = labels[v, u]
    observed_ids = np.asarray(track.point_ids, dtype=np.int64)
    map_ids, map_xyz = s.slam.map_points()
    culled = s.slam.pop_culled_ids()
    T_map_cam = np.asarray(track.T_map_cam, dtype=float)
    if s.dense is not None:  # depth voxels vote too, in their own half of the id space
        dropped = np.zeros(0, dtype=np.int64)
        if corrected:
            # the voxels move with the keyframes the correction moved, as SLAM's own points
            # do; a SLAM that does not say how its keyframes moved gets them rebuilt from
            # the next views (rebuilding at every correction would wipe the only column
            # evidence of plain faces)
            moves = track.keyframe_corrections
            if moves is None:
                dropped = s.dense.reset()
            else:
                s.dense.move(moves)
        d_ids, d_labels = s.dense.observe(
            frame.depth_m, labels, T_map_cam, frame.intrinsics, keyframe=int(track.keyframe)
        )
        observed_ids, observed_labels = mix_points(observed_ids, observed_labels, d_ids, d_labels)
        map_ids, map_xyz = mix_points(map_ids, map_xyz, *s.dense.points())
        culled = mix_ids(culled, dropped)
    if due:
        per.map_t = t
    known = {int(c.id) for c in s.mapper.columns()}
    changed = bool(
        s.mapper.update(
            observed_ids,
            observed_labels,
            map_ids,
            map_xyz,
            culled_ids=culled,
            viewpoint_xy=T_map_cam[:2, 3],  # camera position, map frame
        )
    )
    if corrected:
        changed = s.mapper.flush() or changed  # every box refitted on the moved points
    columns = s.mapper.columns()
    if changed:
        per.map_version += 1
        _map_events(wm, len(columns) > len(known))
        wm.reopen_returned_faces()
        if not corrected:  # a loop closure moved the map away from the stored capture poses
            wm.reopen_stale_faces()
    return changed, any(int(c.id) not in known for c in columns)


TILT_SETTLE_S = 0.15
"""Frames stamped up to this long after the camera tilt head was last seen off level are not
tracked either (a frame is taken a little before it is processed)."""


def _head_tilted(wm: MissionQueries, frame: Any) -> bool:
    """Whether ``frame`` may have been taken with the tilt head off level (``Robot.tilt_rad``,
    measured; 0 on a robot without a head). Never on a mast: its head turns only the inspection
    camera, the perception camera stays level (``TurtleBot3Spec.perception_on_head``)."""
    robot, stats = wm.services.robot, wm.log.stats
    head = getattr(robot.spec, "tilt_head", None)
    if head is None or not getattr(robot.spec, "perception_on_head", True):
        return False  # no head, or one that turns only the inspection camera (a mast)
    if abs(float(robot.tilt_rad())) > head.tolerance_rad:
        stats["tilt_moved_t"] = float(wm.now())
    moved = stats.get("tilt_moved_t")
    return moved is not None and float(frame.t) <= moved + TILT_SETTLE_S


def _observe_overhead(wm: MissionQueries, frame: Any, labels: np.ndarray) -> int:
    """Feed a tilted frame's depth to the depth voxels (``mapping.dense``) at the camera pose
    the robot is known to have: the pose held on odometry while it stands, composed with the
    measured tilt through the head's kinematics (``Robot.T_base_cam_at``, what the captures
    record). The voxels are positions only, for the faces' height (``mapping.face_height``):
    they cast no label votes (the pose is held, not tracked, and the segmenter was trained on
    near-level views) and stay out of the grid's live obstacle layer (a cap 3 m up is no obstacle).
    Only frames stamped ``TILT_SETTLE_S`` after the head last moved count (the measured angle
    is then the one the frame was taken at). Returns the voxels it saw."""
    s, per, stats = wm.services, wm.perception, wm.log.stats
    head = getattr(s.robot.spec, "tilt_head", None)
    depth = getattr(frame, "depth_m", None)
    if s.dense is None or head is None or depth is None:
        return 0
    tilt = float(s.robot.tilt_rad())
    last = stats.get("tilt_last_rad")
    if last is None or abs(tilt - float(last)) > head.tolerance_rad:
        stats["tilt_last_rad"], stats["tilt_changed_t"] = tilt, float(wm.now())
    if not float(frame.t) > stats["tilt_changed_t"] + TILT_SETTLE_S:
        return 0  # the head may still have been moving when the frame was taken
    T_map_cam = per.pose.T() @ s.robot.T_base_cam_at(tilt)
    keyframe = -1 if per.track is None else int(per.track.keyframe)
    ids, _ = s.dense.observe(
        depth, labels, T_map_cam, frame.intrinsics, keyframe=keyframe, live=False
    )
    wm.log.count("overhead_frames")
    return len(ids)


def _map_events(wm: MissionQueries, grew: bool) -> None:
    """Timeline lines for what the parametric map did (columns added, removed with the reason,
    merged), from its event log when the mapper has one."""
    mapper, stats = wm.services.mapper, wm.log.stats
    pmap = getattr(mapper, "map", None)
    if pmap is None or not hasattr(pmap, "events_since"):
        if grew:
            wm.event("map", f"column {len(mapper.columns())} found")
        return
    seen = int(stats.get("_map_events_seen", 0))
    for kind, cid, detail in pmap.events_since(seen):
        if kind is MapEvent.ADDED:
            wm.event("map", f"column {cid} found ({detail})")
        elif kind is MapEvent.REMOVED:
            wm.event("map", f"column {cid} removed: {detail}")
        elif kind is MapEvent.MERGED:
            wm.event("map", f"column {cid} {detail}")
    stats["_map_events_seen"] = float(pmap.n_events)


def _perception_error(
    wm: MissionQueries, what: str, exc: Exception, prev_odom: Pose2D | None, odom: Pose2D
) -> None:
    """Record a failed perception call; the frame counts as a tracking failure."""
    log, per = wm.log, wm.perception
    n = log.count("perception_errors")
    log.count("consecutive_errors")
    if n == 1 or n % 50 == 0:
        wm.event("error", f"{what} raised {type(exc).__name__}: {exc} ({int(n)} so far)")
    per.fusion.predict(prev_odom, odom)
    if per.tracking is not LOST:
        per.lost_since_s = wm.now()
        wm.event("tracking", "tracking lost")
    per.tracking = LOST


class Perceive(MissionBehaviour):
    """Runs the perception pipeline on the newest frame; at most once per tick, whatever the
    number of Perceive nodes in the tree. Always SUCCESS (tracking is judged by IsTrackingOk)."""

    INPUT_PORTS = {
        "frame_period_s": port(
            float, 0.0, "process a frame at most this often (0: every tick)", ge=0.0
        ),
        "max_errors": port(
            int,
            50,
            "FAILURE after this many frames in a row whose SLAM or segmentation raised",
            ge=1,
        ),
    }
    OUTPUT_PORTS: dict = {}
    BELIEFS = {"perception": WRITE, "costmap": WRITE, "faces": WRITE, "log": WRITE}

    def update(self) -> Status:
        wm = self.world
        if wm.log.stats.get("perceived_tick", -1.0) == wm.log.tick_index:
            return Status.SUCCESS
        wm.log.stats["perceived_tick"] = float(wm.log.tick_index)
        perceive_step(wm, self.inp("frame_period_s"))
        if wm.log.stats.get("consecutive_errors", 0.0) >= self.inp("max_errors"):
            self.feedback_message = "perception keeps failing (see the timeline)"
            wm.services.robot.stop()
            return Status.FAILURE
        return Status.SUCCESS


class IsTrackingOk(MissionBehaviour):
    """SUCCESS unless tracking has been LOST for ``grace_s`` or longer (a frame or two lost in a
    turn does not halt the mission; the pose is dead-reckoned meanwhile)."""

    INPUT_PORTS = {
        "grace_s": port(float, 1.0, "how long tracking may be lost before this fails", ge=0.0)
    }
    BT_CATEGORY = "Condition"
    OUTPUT_PORTS: dict = {}
    BELIEFS = {"perception": READ}

    def update(self) -> Status:
        wm = self.world
        per = wm.perception
        if per.tracking is not LOST:
            return Status.SUCCESS
        since = per.lost_since_s if per.lost_since_s is not None else wm.now()
        return Status.FAILURE if wm.now() - since >= self.inp("grace_s") - 1e-6 else Status.SUCCESS


class RecoveryPhase(enum.Enum):
    """Where RecoverTracking stands: each phase hands over to the next when it is done."""

    TURN = "turn"
    """Turning back to the heading at which tracking was last OK."""
    BACK = "back"
    """Reversing along the way the robot came (at most ``max_back_m``, not into an obstacle)."""
    WAIT = "wait"
    """Standing still until SLAM relocalises or ``timeout_s`` runs out."""


class RecoverTracking(MissionBehaviour):
    """Stop, turn back to the heading at which tracking was last OK (wheel odometry), back up
    along the way the robot came, then wait for SLAM to relocalise. SUCCESS as soon as tracking
    is OK; FAILURE after ``timeout_s``."""

    INPUT_PORTS = {
        "timeout_s": port(float, 20.0, "give up after this long", gt=0.0),
        "turn_speed_radps": port(float, 0.6, "turning speed", gt=0.0),
        "back_speed_mps": port(float, 0.08, "reverse speed", ge=0.0),
        "max_back_m": port(float, 0.4, "longest reverse", ge=0.0),
    }
    OUTPUT_PORTS: dict = {}
    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}

    def initialise(self) -> None:
        wm = self.world
        self._t0 = wm.now()
        self._phase = RecoveryPhase.TURN
        odom = wm.services.robot.get_odometry().pose
        ref = wm.perception.last_ok_odom or odom
        self._target_yaw = ref.yaw
        self._back_left_m = min(math.hypot(odom.x - ref.x, odom.y - ref.y), self.inp("max_back_m"))
        self._last_xy = (odom.x, odom.y)
        wm.services.robot.stop()
        wm.event("recovery", "recover tracking")
        t = wm.faces.current_target
        if t is not None and not wm.face_finished(t.column_id, t.face):
            n = wm.faces.tracking_losses[t.key()] = wm.faces.tracking_losses.get(t.key(), 0) + 1
            if n >= wm.services.params.max_tracking_losses_per_face:
                wm.skip_face(t, NavError.TRACKING_LOST.value)

    @property
    def phase(self) -> RecoveryPhase | None:
        """The current phase (None before the first tick)."""
        return getattr(self, "_phase", None)

    def update(self) -> Status:
        wm = self.world
        if wm.perception.tracking is OK:
            wm.services.robot.stop()
            return Status.SUCCESS
        if wm.now() - self._t0 > self.inp("timeout_s"):
            wm.services.robot.stop()
            self.feedback_message = "tracking not recovered"
            return Status.FAILURE
        odom = wm.services.robot.get_odometry().pose
        if self._phase is RecoveryPhase.TURN:
            err = wrap_angle(self._target_yaw - odom.yaw)
            if abs(err) > 0.05:
                w = float(np.clip(2.0 * err, -1.0, 1.0)) * self.inp("turn_speed_radps")
                wm.services.robot.drive(0.0, w)
                return Status.RUNNING
            self._phase = RecoveryPhase.BACK
            self._last_xy = (odom.x, odom.y)
        if self._phase is RecoveryPhase.BACK:
            moved = math.hypot(odom.x - self._last_xy[0], odom.y - self._last_xy[1])
            self._back_left_m -= moved
            self._last_xy = (odom.x, odom.y)
            if self._back_left_m > 0.01 and not _obstacle_behind(wm):
                wm.services.robot.drive(-self.inp("back_speed_mps"), 0.0)
                return Status.RUNNING
            self._phase = RecoveryPhase.WAIT
        wm.services.robot.stop()
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        self.stop_robot()


def _obstacle_behind(wm: MissionQueries) -> bool:
    """True when the occupancy grid says the cell 0.3 m behind the robot is not free."""
    grid = wm.costmap.grid
    if grid is None or not hasattr(grid, "is_free"):
        return False
    p = wm.perception.pose
    xy = np.array([p.x - 0.3 * math.cos(p.yaw), p.y - 0.3 * math.sin(p.yaw)])
    try:
        return not bool(grid.is_free(xy))
    except Exception:  # outside the grid: unknown space, do not reverse into it blindly
        return True
