"""Perception leaves: Perceive (SLAM + segmentation + votes + map update, once per tick),
IsTrackingOk, RecoverTracking (stop, turn back along wheel odometry, relocalise)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from behaviors.base import MissionBehaviour, Status, port
from behaviors.world_model import (
    WorldModel,
    compose,
    pose_from_T,
    relative,
    wrap_angle,
)
from mapping.dense import mix_ids, mix_points
from navigation.errors import NavError
from perception.slam.types import TrackingState
from robots.port import Pose2D

OK, LOST = TrackingState.OK, TrackingState.LOST


def as_tracking_state(value: object) -> TrackingState:
    """``value`` (a TrackingState, or its name or value as text, as scripted fakes give it) as
    a TrackingState; ValueError naming it otherwise."""
    if isinstance(value, TrackingState):
        return value
    text = str(value).strip()
    try:
        return TrackingState[text.upper()]
    except KeyError:
        raise ValueError(f"not a tracking state: {value!r}") from None


def perceive_step(wm: WorldModel, frame_period_s: float = 0.0) -> bool:
    """One perception step: odometry, newest frame through SLAM and the segmenter, label votes
    and the parametric map, occupancy grid. Frames are taken at most every ``frame_period_s``
    (the pose is dead-reckoned on wheel odometry in between). True when a frame was processed."""
    t = wm.now()
    odom = wm.robot.get_odometry()
    prev_odom = wm.odom
    wm.odom = odom
    due_frame = wm.frame is None or t - float(wm.frame.t) >= frame_period_s - 1e-6
    frame = wm.robot.get_frame() if due_frame else None
    if frame is None:
        # keep the pose fresh between frames by dead reckoning on wheel odometry
        if prev_odom is not None:
            wm.pose = compose(wm.pose, relative(prev_odom.pose, odom.pose))
        return False
    if _head_tilted(wm, frame):
        # the camera is tilted (the robot stands while it is): SLAM models a level camera, so
        # the frame is seen (captures check it) but not tracked; the pose holds on odometry
        if prev_odom is not None:
            wm.pose = compose(wm.pose, relative(prev_odom.pose, odom.pose))
        wm.frame, wm.frame_tick = frame, wm.tick_index
        wm.labels = wm.segmenter.segment(frame)
        return True
    t0 = time.perf_counter()
    try:
        track = wm.slam.track(frame, odom.pose)
    except Exception as exc:  # a bug on one frame must not strand the robot: count it, go on
        _perception_error(wm, "SLAM", exc, prev_odom, odom)
        return False
    t1 = time.perf_counter()
    wm.track = track
    state = as_tracking_state(track.state)
    corrected = bool(getattr(track, "map_corrected", False))
    slam_pose = None
    if track.T_map_cam is not None:
        slam_pose = pose_from_T(np.asarray(track.T_map_cam) @ np.linalg.inv(wm.robot.T_base_cam))
    if corrected and slam_pose is not None:
        # a loop closure moved the map (and the pose with it) on purpose: the odometry gate must
        # not take the jump for a tracking failure, and boxes and grid are rebuilt from the
        # corrected points below
        wm.gate_history.clear()
        wm.gate_anchor = None
        moved = math.hypot(slam_pose.x - wm.pose.x, slam_pose.y - wm.pose.y)
        if getattr(track, "correction", "loop") == "compass":
            wm.stats["compass_corrections"] = wm.stats.get("compass_corrections", 0.0) + 1
            wm.event("slam", f"compass correction: map turned, robot moved {moved:.2f} m")
        else:
            wm.stats["loop_closures"] = wm.stats.get("loop_closures", 0.0) + 1
            wm.event("slam", f"loop closure: map corrected, robot moved {moved:.2f} m")
    if state is OK and slam_pose is not None:
        if odometry_agrees(wm, slam_pose, odom.pose, t):
            wm.pose = slam_pose
            wm.last_ok_pose = wm.pose
            wm.last_ok_odom = odom.pose
            if wm.tracking is LOST:
                wm.event("tracking", "tracking recovered")
            wm.lost_since_s = None
        else:
            state = LOST  # SLAM says OK, but its motion contradicts the wheels: do not trust it
    if state is not OK:
        if prev_odom is not None:
            wm.pose = compose(wm.pose, relative(prev_odom.pose, odom.pose))
        if state is LOST and wm.tracking is not LOST:
            wm.lost_since_s = t
            wm.event("tracking", "tracking lost")
    wm.tracking = state
    if state is OK:
        wm.note_observed(np.asarray(track.point_ids), t)
    t2 = time.perf_counter()
    try:
        labels = wm.segmenter.segment(frame)
    except Exception as exc:
        _perception_error(wm, "segmentation", exc, None, odom)
        return False
    wm.stats["consecutive_errors"] = 0.0
    wm.stats["slam_ms"] = (t1 - t0) * 1e3
    wm.stats["seg_ms"] = (time.perf_counter() - t2) * 1e3
    wm.frame = frame
    wm.labels = labels
    wm.frame_tick = wm.tick_index
    wm.path.append((t, wm.pose.x, wm.pose.y, wm.pose.yaw))

    changed = False
    n = len(track.point_ids) if track.point_ids is not None else 0
    due = bool(track.is_keyframe) or t - wm.map_t >= wm.params.map_period_s
    if state is OK and n > 0:
        h, w = labels.shape[:2]
        uv = np.asarray(track.pixels, dtype=np.float64)
        u = np.clip(np.round(uv[:, 0]).astype(np.int64), 0, w - 1)
        v = np.clip(np.round(uv[:, 1]).astype(np.int64), 0, h - 1)
        observed_labels = labels[v, u]
        observed_ids = np.asarray(track.point_ids, dtype=np.int64)
        map_ids, map_xyz = wm.slam.map_points()
        culled = wm.slam.pop_culled_ids()
        if wm.dense is not None:  # depth voxels vote too, in their own half of the id space
            dropped = np.zeros(0, dtype=np.int64)
            if corrected:
                # the voxels move with the keyframes the correction moved, as SLAM's own points
                # do; a SLAM that does not say how its keyframes moved gets them rebuilt from
                # the next views (rebuilding at every correction would wipe the only column
                # evidence of plain faces)
                moves = getattr(track, "keyframe_corrections", None)
                if moves is None:
                    dropped = wm.dense.reset()
                else:
                    wm.dense.move(moves)
            d_ids, d_labels = wm.dense.observe(
                frame.depth_m,
                labels,
                np.asarray(track.T_map_cam),
                frame.intrinsics,
                keyframe=int(getattr(track, "keyframe", -1)),
            )
            observed_ids, observed_labels = mix_points(
                observed_ids, observed_labels, d_ids, d_labels
            )
            map_ids, map_xyz = mix_points(map_ids, map_xyz, *wm.dense.points())
            culled = mix_ids(culled, dropped)
        if due:
            wm.map_t = t
        n_before = len(wm.mapper.columns())
        viewpoint = np.asarray(track.T_map_cam, dtype=float)[:2, 3]  # camera position, map frame
        changed = bool(
            wm.mapper.update(
                observed_ids,
                observed_labels,
                map_ids,
                map_xyz,
                culled_ids=culled,
                viewpoint_xy=viewpoint,
            )
        )
        if corrected:
            changed = wm.mapper.flush() or changed  # every box refitted on the moved points
        if changed:
            wm.map_version += 1
            _map_events(wm, len(wm.mapper.columns()) > n_before)
            if not corrected:  # a loop closure moved the map away from the stored capture poses
                wm.reopen_stale_faces()
    if wm.on_frame is not None:
        wm.on_frame(wm)
    if (
        wm.grid is None
        or corrected
        or ((changed or due) and t - wm.grid_t >= wm.params.grid_period_s)
    ):
        wm.rebuild_grid(t)
    if wm.viz is not None:
        try:
            wm.viz.log_frame(t, frame, labels)
            wm.viz.log_pose(t, wm.pose)
        except Exception as exc:  # the live view must never stop a mission
            wm.stats["viz_errors"] = wm.stats.get("viz_errors", 0.0) + 1
            if wm.stats["viz_errors"] == 1:
                wm.event("viz", f"live view error: {type(exc).__name__}: {exc}")
    return True


TILT_SETTLE_S = 0.15
"""Frames stamped up to this long after the camera tilt head was last seen off level are not
tracked either (a frame is taken a little before it is processed)."""


def _head_tilted(wm: WorldModel, frame: Any) -> bool:
    """Whether ``frame`` may have been taken with the tilt head off level (``Robot.tilt_rad``,
    measured; 0 on a robot without a head)."""
    head = getattr(wm.robot.spec, "tilt_head", None)
    if head is None:
        return False
    if abs(float(wm.robot.tilt_rad())) > head.tolerance_rad:
        wm.stats["tilt_moved_t"] = float(wm.now())
    moved = wm.stats.get("tilt_moved_t")
    return moved is not None and float(frame.t) <= moved + TILT_SETTLE_S


GATE_XY_M = 0.12
"""SLAM may differ this much (plus GATE_XY_PER_M per metre driven) from the odometry prediction."""
GATE_XY_PER_M = 0.10
GATE_YAW_RAD = 0.12
GATE_YAW_PER_RAD = 0.10
GATE_WINDOW_S = 2.0
"""The prediction starts from the trusted pose this long ago, so slow drift is caught too."""
GATE_REACCEPT_S = 15.0
"""An overruled SLAM is believed again once it has moved like the wheels for this long (the
wheels can be wrong too: slip, a kidnapped robot); a SLAM that keeps jumping never is."""


def _agree(a_from: Pose2D, a_to: Pose2D, b_from: Pose2D, b_to: Pose2D, scale: Pose2D) -> bool:
    """Does the motion a_from -> a_to match b_from -> b_to (b's motion applied at a_from)?"""
    predicted = compose(a_from, relative(b_from, b_to))
    dist = math.hypot(scale.x, scale.y)
    ok_xy = (
        math.hypot(a_to.x - predicted.x, a_to.y - predicted.y) <= GATE_XY_M + GATE_XY_PER_M * dist
    )
    ok_yaw = abs(wrap_angle(a_to.yaw - predicted.yaw)) <= GATE_YAW_RAD + GATE_YAW_PER_RAD * abs(
        scale.yaw
    )
    return ok_xy and ok_yaw


def _map_events(wm: WorldModel, grew: bool) -> None:
    """Timeline lines for what the parametric map did (columns added, removed with the reason,
    merged), from its event log when the mapper has one."""
    pmap = getattr(wm.mapper, "map", None)
    if pmap is None or not hasattr(pmap, "events_since"):
        if grew:
            wm.event("map", f"column {len(wm.mapper.columns())} found")
        return
    seen = int(wm.stats.get("_map_events_seen", 0))
    for kind, cid, detail in pmap.events_since(seen):
        if kind == "added":
            wm.event("map", f"column {cid} found ({detail})")
        elif kind == "removed":
            wm.event("map", f"column {cid} removed: {detail}")
        elif kind == "merged":
            wm.event("map", f"column {cid} {detail}")
    wm.stats["_map_events_seen"] = float(pmap.n_events)


def odometry_agrees(wm: WorldModel, slam_pose: Pose2D, odom_pose: Pose2D, t: float) -> bool:
    """Innovation gate: does the SLAM pose agree with a trusted pose of up to
    ``GATE_WINDOW_S`` ago moved by wheel odometry? A SLAM that jumps, drifts fast or runs
    backwards while the wheels roll forwards fails it (and counts as tracking loss)."""
    hist = wm.gate_history
    if not hist:
        hist.append((t, slam_pose, odom_pose))
        return True
    while len(hist) > 1 and t - hist[1][0] >= GATE_WINDOW_S:
        hist.pop(0)
    _, base_pose, base_odom = hist[0]
    if _agree(base_pose, slam_pose, base_odom, odom_pose, relative(base_odom, odom_pose)):
        if wm.gate_anchor is not None:
            wm.event("tracking", "SLAM agrees with wheel odometry again")
        wm.gate_anchor = None
        hist.append((t, slam_pose, odom_pose))
        return True
    anchor = wm.gate_anchor
    if anchor is None:
        wm.stats["gate_rejections"] = wm.stats.get("gate_rejections", 0.0) + 1
        wm.event("tracking", "SLAM pose disagrees with wheel odometry")
        wm.gate_anchor = (t, slam_pose, odom_pose)
        return False
    t_a, slam_a, odom_a = anchor
    if not _agree(slam_a, slam_pose, odom_a, odom_pose, relative(odom_a, odom_pose)):
        wm.gate_anchor = (t, slam_pose, odom_pose)  # still jumping: start over
        return False
    if t - t_a >= GATE_REACCEPT_S - 1e-6:
        wm.gate_anchor = None
        wm.gate_history[:] = [(t, slam_pose, odom_pose)]
        wm.event("tracking", "SLAM believed again: it moved like the wheels for 15 s")
        return True
    return False


def _perception_error(wm: WorldModel, what: str, exc: Exception, prev_odom: Any, odom: Any) -> None:
    """Record a failed perception call; the frame counts as a tracking failure."""
    n = wm.stats.get("perception_errors", 0.0) + 1
    wm.stats["perception_errors"] = n
    wm.stats["consecutive_errors"] = wm.stats.get("consecutive_errors", 0.0) + 1
    if n == 1 or n % 50 == 0:
        wm.event("error", f"{what} raised {type(exc).__name__}: {exc} ({int(n)} so far)")
    if prev_odom is not None:
        wm.pose = compose(wm.pose, relative(prev_odom.pose, odom.pose))
    if wm.tracking is not LOST:
        wm.lost_since_s = wm.now()
        wm.event("tracking", "tracking lost")
    wm.tracking = LOST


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

    def __init__(self, name: str = "", **kwargs: object) -> None:
        super().__init__(name=name, **kwargs)
        self._last_tick = -1

    def update(self) -> Status:
        wm = self.wm
        if wm.stats.get("perceived_tick", -1.0) == wm.tick_index:
            return Status.SUCCESS
        wm.stats["perceived_tick"] = float(wm.tick_index)
        perceive_step(wm, self.inp("frame_period_s"))
        if wm.stats.get("consecutive_errors", 0.0) >= self.inp("max_errors"):
            self.feedback_message = "perception keeps failing (see the timeline)"
            wm.robot.stop()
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

    def update(self) -> Status:
        wm = self.wm
        if wm.tracking is not LOST:
            return Status.SUCCESS
        since = wm.lost_since_s if wm.lost_since_s is not None else wm.now()
        return Status.FAILURE if wm.now() - since >= self.inp("grace_s") - 1e-6 else Status.SUCCESS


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

    def initialise(self) -> None:
        wm = self.wm
        self._t0 = wm.now()
        self._phase = "turn"
        odom = wm.robot.get_odometry().pose
        ref = wm.last_ok_odom or odom
        self._target_yaw = ref.yaw
        self._back_left_m = min(math.hypot(odom.x - ref.x, odom.y - ref.y), self.inp("max_back_m"))
        self._last_xy = (odom.x, odom.y)
        wm.robot.stop()
        wm.event("recovery", "recover tracking")
        t = wm.current_target
        if t is not None and not wm.face_finished(t.column_id, t.face):
            n = wm.tracking_losses[t.key()] = wm.tracking_losses.get(t.key(), 0) + 1
            if n >= wm.params.max_tracking_losses_per_face:
                wm.skip_face(t, NavError.TRACKING_LOST.value)

    def update(self) -> Status:
        wm = self.wm
        if wm.tracking is OK:
            wm.robot.stop()
            return Status.SUCCESS
        if wm.now() - self._t0 > self.inp("timeout_s"):
            wm.robot.stop()
            self.feedback_message = "tracking not recovered"
            return Status.FAILURE
        odom = wm.robot.get_odometry().pose
        if self._phase == "turn":
            err = wrap_angle(self._target_yaw - odom.yaw)
            if abs(err) > 0.05:
                w = float(np.clip(2.0 * err, -1.0, 1.0)) * self.inp("turn_speed_radps")
                wm.robot.drive(0.0, w)
                return Status.RUNNING
            self._phase = "back"
            self._last_xy = (odom.x, odom.y)
        if self._phase == "back":
            moved = math.hypot(odom.x - self._last_xy[0], odom.y - self._last_xy[1])
            self._back_left_m -= moved
            self._last_xy = (odom.x, odom.y)
            if self._back_left_m > 0.01 and not _obstacle_behind(wm):
                wm.robot.drive(-self.inp("back_speed_mps"), 0.0)
                return Status.RUNNING
            self._phase = "wait"
        wm.robot.stop()
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        self.stop_robot()


def _obstacle_behind(wm: WorldModel) -> bool:
    """True when the occupancy grid says the cell 0.3 m behind the robot is not free."""
    grid = wm.grid
    if grid is None or not hasattr(grid, "is_free"):
        return False
    p = wm.pose
    xy = np.array([p.x - 0.3 * math.cos(p.yaw), p.y - 0.3 * math.sin(p.yaw)])
    try:
        return not bool(grid.is_free(xy))
    except Exception:  # outside the grid: unknown space, do not reverse into it blindly
        return True
