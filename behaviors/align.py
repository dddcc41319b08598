"""Alignment at a face goal as small leaves the tree composes (``trees/align.xml``'s
``AlignToFace`` subtree): ``TurnToFace`` (look straight at the face centre), ``CorrectStandoff``
(drive straight until the depth camera measures the stand-off), ``WaitForMapSettled`` (the boxes
near the face have digested the view from here) and ``CorrectLateral`` (where the face seen in
the image is centred along it; shift the goal there and fail so the tree drives again).

Each leaf writes why it failed to its ``error_code`` port (a ``navigation.errors.NavError``):
``NO_GOAL`` (the column left the map), ``NOT_ALIGNED`` (too far from the goal, or out of time)
and ``GOAL_SHIFTED`` (the goal moved along the face: navigate to it again), so a tree branches on
the cause with ``NavErrorIs``. The geometry is in pure modules: ``perception.image_quality``
(distance to the face), ``mapping.face_offset`` (the face's centre along it). They are
``behaviors.action.ActionLeaf``s: the base writes the code to the port and stops the robot when a
leaf ends or is halted."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from behaviors.action import RUNNING, SUCCEEDED, ActionLeaf, Outcome, failed
from behaviors.base import READ, WRITE, port
from behaviors.world_model import Target, face_width, face_width_measured, wrap_angle
from mapping.face_offset import face_lateral_offset
from mapping.goals import face_tangent
from mapping.grid import OccupancyGrid
from navigation.errors import NavError
from navigation.footprint import Footprint, body_collides
from perception.image_quality import face_distance

ALIGN_LEAVES = ("TurnToFace", "CorrectStandoff", "WaitForMapSettled", "CorrectLateral")
"""Node types of the alignment (the time budget counts them as aligning or waiting)."""

_COMMON = {
    "target": port(Target, None, "face to line up with"),
    "standoff_m": port(float, -1.0, "stand-off distance; <= 0: the mission's"),
}
_ERROR = {"error_code": port(NavError, NavError.NONE, "why it failed (NONE otherwise)")}


class _AlignLeaf(ActionLeaf):
    """What the alignment leaves share: the face's goal, and failing with a code that also
    becomes the face's last error (``behaviors.action.ActionLeaf`` writes it to the port and
    stops the robot)."""

    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}
    INPUT_PORTS: dict = dict(_COMMON)
    OUTPUT_PORTS: dict = dict(_ERROR)

    def _standoff(self) -> float:
        s = float(self.inp("standoff_m"))
        return s if s > 0 else self.world.services.params.standoff_m

    def _goal(self) -> Any | None:
        """The face's goal at the pose of its viewpoint region it was reached at."""
        return self.world.viewpoint_goal(self.inp("target"), self._standoff())

    def _fail(self, error: NavError, message: str, *, face_error: bool = True) -> Outcome:
        """FAILED with ``error`` (also the face's last error unless not ``face_error``: a goal
        shift is no failure of the face)."""
        if face_error:
            self.world.faces.errors[self.inp("target").key()] = error
        return failed(error, message)

    def _fresh_frame(self) -> bool:
        per = self.world.perception
        return per.frame is not None and per.frame_tick == self.world.log.tick_index


class TurnToFace(_AlignLeaf):
    """Turn in place until the camera looks at the face centre of ``target`` within
    ``yaw_tol_rad`` (and the turn has stopped). FAILURE ``NOT_ALIGNED`` when the robot stands
    more than ``max_offset_m`` from the goal (navigate again) or after ``timeout_s``;
    ``NO_GOAL`` when the column left the map. SUCCESS at once when it already looks there."""

    INPUT_PORTS = {
        **_COMMON,
        "yaw_tol_rad": port(float, 0.04, "heading tolerance", gt=0.0),
        "max_w_radps": port(float, 0.5, "turning speed limit", gt=0.0),
        "max_offset_m": port(float, 0.3, "largest distance from the goal to accept", ge=0.0),
        "timeout_s": port(float, 20.0, "give up after this long", gt=0.0),
    }

    MIN_W_RADPS = 0.08
    """Slowest turn commanded (a slower one may not move the wheels)."""

    def start(self) -> Outcome:
        self._t0 = self.world.now()
        return RUNNING

    def step(self) -> Outcome:
        wm = self.world
        goal = self._goal()
        if goal is None:
            return self._fail(NavError.NO_GOAL, "the column left the map")
        p = wm.perception.pose
        if math.hypot(goal.x - p.x, goal.y - p.y) > self.inp("max_offset_m"):
            return self._fail(NavError.NOT_ALIGNED, "too far from the face goal")
        if wm.now() - self._t0 > self.inp("timeout_s"):
            return self._fail(NavError.NOT_ALIGNED, "turning to the face timed out")
        cx, cy = (float(c) for c in goal.face_center_xy)
        err = wrap_angle(math.atan2(cy - p.y, cx - p.x) - p.yaw)
        tol = self.inp("yaw_tol_rad")
        if abs(err) <= tol and abs(wm.perception.velocity()[1]) < 0.05:
            return SUCCEEDED
        w_max = self.inp("max_w_radps")
        w = float(np.clip(1.5 * err, -w_max, w_max))
        if abs(err) <= tol:
            w = 0.0  # within the tolerance: let the turn stop
        elif abs(w) < self.MIN_W_RADPS:
            w = math.copysign(self.MIN_W_RADPS, err)
        wm.services.robot.drive(0.0, w)
        return RUNNING


class CorrectStandoff(_AlignLeaf):
    """Drive straight until the measured distance to the face (median depth of the column
    pixels in the image centre, ``perception.image_quality.face_distance``) is the stand-off
    within ``depth_tol_m`` — at most ``max_depth_adjust_m`` (0: off): this corrects the part of
    a map or SLAM error that lies along the face normal. The wanted distance is the stand-off,
    or from a viewpoint other than the nominal one the distance from it to the face centre.
    SUCCESS when there, after the longest correction, or without depth; FAILURE
    ``NOT_ALIGNED`` after ``timeout_s``. Where depth puts the face more than ``depth_tol_m``
    off the box's, the face's goal follows the measurement (``FaceBelief.standoff_anchors``,
    at most ``max_depth_adjust_m``): the checks after this one (``TurnToFace``'s distance to
    the goal) and the drive back to the goal measure from the face depth saw, not from a box
    that lags behind it."""

    INPUT_PORTS = {
        **_COMMON,
        "depth_tol_m": port(float, 0.04, "stand-off error accepted by the depth check", gt=0.0),
        "max_depth_adjust_m": port(float, 0.4, "longest straight correction (0: none)", ge=0.0),
        "timeout_s": port(float, 20.0, "give up after this long", gt=0.0),
    }

    GAIN_PER_S = 0.8
    """Forward speed per metre of stand-off error (1/s)."""
    SPEED_MPS = (0.02, 0.06)
    """Slowest and fastest correction speed: slow enough to stop within the tolerance."""
    CHECK_AHEAD_M = 0.05
    """The correction stops where the robot's footprint this far on would touch an obstacle
    of the grid (the face's own pixels may lie beyond clutter the robot would drive into)."""

    def start(self) -> Outcome:
        wm = self.world
        self._t0 = wm.now()
        self._moved = 0.0
        self._last_odom = wm.services.robot.get_odometry().pose
        self._err: float | None = None
        self._face_xy: np.ndarray | None = None
        return RUNNING

    def _standoff_error(self, goal: Any) -> float | None:
        """Measured minus wanted camera-to-face distance on the newest frame (None: no depth);
        also keeps the point of the face the camera measured (map frame)."""
        wm = self.world
        if self._fresh_frame():
            d = face_distance(wm.perception.frame, wm.perception.labels)
            vp = wm.faces.viewpoints.get(self.inp("target").key())
            reach = self._standoff()
            if vp is not None and not vp.nominal:
                reach = float(np.hypot(*(np.asarray(goal.face_center_xy) - (goal.x, goal.y))))
            cam_ahead = float(wm.services.robot.T_base_cam[0, 3])
            expected = reach - cam_ahead
            self._err = None if not math.isfinite(d) else d - expected
            if self._err is not None:
                p = wm.perception.pose
                heading = np.array([math.cos(p.yaw), math.sin(p.yaw)])
                self._face_xy = np.array([p.x, p.y]) + (cam_ahead + d) * heading
        return self._err

    def _follow_measured_face(self) -> None:
        """Anchor the face's goal where depth measured the face, when that is more than
        ``depth_tol_m`` along the normal from the box's face; forget the anchor otherwise."""
        wm = self.world
        target: Target = self.inp("target")
        key = target.key()
        base = wm.goal_for(target, self._standoff(), shifted=False)
        if self._face_xy is None or base is None:
            return
        off = float((self._face_xy - base.face_center_xy) @ np.asarray(base.normal_xy))
        if abs(off) <= self.inp("depth_tol_m"):
            wm.faces.standoff_anchors.pop(key, None)
            return
        limit = float(self.inp("max_depth_adjust_m"))
        x, y = (float(v) for v in self._face_xy)
        wm.faces.standoff_anchors[key] = (x, y, limit)
        wm.event(
            "align",
            f"C{target.column_id} f{target.face}: depth puts the face {off:+.2f} m along its "
            "normal from the box's: goal follows it",
        )

    def step(self) -> Outcome:
        wm = self.world
        goal = self._goal()
        if goal is None:
            return self._fail(NavError.NO_GOAL, "the column left the map")
        odom = wm.services.robot.get_odometry().pose
        self._moved += math.hypot(odom.x - self._last_odom.x, odom.y - self._last_odom.y)
        self._last_odom = odom
        if wm.now() - self._t0 > self.inp("timeout_s"):
            return self._fail(NavError.NOT_ALIGNED, "stand-off correction timed out")
        limit = self.inp("max_depth_adjust_m")
        if limit <= 0:
            return SUCCEEDED
        e = self._standoff_error(goal)
        if e is None or abs(e) <= self.inp("depth_tol_m") or self._moved >= limit:
            self._follow_measured_face()
            return SUCCEEDED
        if self._blocked(math.copysign(1.0, e)):
            # the depth of the column pixels says "closer", but something the map has stands
            # in the way (clutter in front of the face, or behind the robot): stop short
            return Outcome.succeeded("stand-off correction stopped: an obstacle in the way")
        lo, hi = self.SPEED_MPS
        v = float(np.clip(self.GAIN_PER_S * e, -hi, hi))
        wm.services.robot.drive(math.copysign(max(abs(v), lo), e), 0.0)
        return RUNNING

    def _blocked(self, direction: float) -> bool:
        """Whether the navigator's footprint or its circle (the body its local planner keeps
        clear, ``navigation.footprint.body_collides``), ``CHECK_AHEAD_M`` further along the
        heading (``direction`` +1 forwards, -1 backwards), touches an occupied cell of the grid
        (False without a grid or a footprint)."""
        wm = self.world
        grid = wm.costmap.grid
        nav = wm.services.navigator
        footprint = getattr(nav, "footprint", None)
        if not isinstance(grid, OccupancyGrid) or not isinstance(footprint, Footprint):
            return False
        limits = getattr(nav, "limits", None)
        radius = float(limits.radius_m) if limits is not None else 0.0
        p = wm.perception.pose
        d = direction * self.CHECK_AHEAD_M
        ahead = np.array([p.x + d * math.cos(p.yaw), p.y + d * math.sin(p.yaw), p.yaw])
        return bool(body_collides(grid, ahead, footprint, radius)[0])


class WaitForMapSettled(_AlignLeaf):
    """Stand still until the map has digested the view from here: the column map was fed
    after this started (``PerceptionBelief.map_t``), the boxes of the target and of every column
    near it have not changed for ``settle_s``, and the box's extent along the face is a
    measurement, not the square assumption — or until ``max_settle_s``. The map digesting the
    very view the images are taken from can widen the box and move the goal along the face;
    once it is quiet there is nothing to wait for. SUCCESS (``NO_GOAL`` FAILURE when the column
    left the map); a goal the change moved is caught by the ``TurnToFace`` after it."""

    INPUT_PORTS = {
        **_COMMON,
        "settle_s": port(float, 0.5, "the map must be unchanged this long (0: no wait)", ge=0.0),
        "max_settle_s": port(float, 6.0, "longest wait for the map to settle", ge=0.0),
    }

    def start(self) -> Outcome:
        self._t0 = self.world.now()
        self._sig: tuple | None = None
        self._changed_t = self._t0
        return RUNNING

    def _signature(self, col: Any) -> tuple:
        """Boxes of the columns within reach of the target's (rounded to mm and mrad)."""
        c0 = np.asarray(col.box.center_xy, dtype=float)
        reach = float(np.hypot(*np.asarray(col.box.size, dtype=float))) / 2.0 + 1.0
        return tuple(
            (
                int(c.id),
                *np.round(np.asarray(c.box.center_xy, dtype=float), 3),
                *np.round(np.asarray(c.box.size, dtype=float), 3),
                round(float(c.box.yaw_rad), 3),
            )
            for c in self.world.services.mapper.columns()
            if float(np.hypot(*(np.asarray(c.box.center_xy, dtype=float) - c0))) <= reach
        )

    def step(self) -> Outcome:
        wm = self.world
        wm.services.robot.stop()
        target: Target = self.inp("target")
        col = wm.column(target.column_id)
        if col is None:
            return self._fail(NavError.NO_GOAL, "the column left the map")
        now = wm.now()
        sig = self._signature(col)
        if sig != self._sig:
            if self._sig is not None:
                self._changed_t = now
            self._sig = sig
        if now - self._t0 >= self.inp("max_settle_s"):
            return SUCCEEDED
        fed = wm.perception.map_t >= self._t0 or self.inp("settle_s") <= 0
        quiet = now - self._changed_t >= self.inp("settle_s")
        if fed and quiet and face_width_measured(col.box, int(target.face)):
            return SUCCEEDED
        return Outcome.running("waiting for the map to settle")


class CorrectLateral(_AlignLeaf):
    """Where the face seen in the newest image is centred along it (column pixels on the face
    plane, ``mapping.face_offset.face_lateral_offset``). More than ``lateral_tol_m`` off, the
    face's goal is shifted there (``FaceBelief.anchors``: the measured centre, so that a box
    which catches up later does not move the goal twice) and this FAILS with ``GOAL_SHIFTED``,
    so the tree drives to the shifted goal and aligns again — at most
    ``max_lateral_corrections`` times per face, each at most ``max_lateral_adjust_m`` (0: off).
    SUCCESS otherwise (also without a measurement). Images far from their true goal are off
    along the face, not along the normal: a column box widened by drift copies moves its face
    centres sideways."""

    INPUT_PORTS = {
        **_COMMON,
        "lateral_tol_m": port(float, 0.1, "face-centre offset along the face accepted", gt=0.0),
        "max_lateral_adjust_m": port(
            float, 0.5, "largest goal shift along the face (0: none)", ge=0.0
        ),
        "max_lateral_corrections": port(int, 1, "goal shifts along the face per face", ge=0),
    }

    def step(self) -> Outcome:
        wm = self.world
        goal = self._goal()
        if goal is None:
            return self._fail(NavError.NO_GOAL, "the column left the map")
        if self._shift_along_face(self.inp("target"), goal):
            return self._fail(NavError.GOAL_SHIFTED, self.feedback_message, face_error=False)
        wm.faces.errors.pop(self.inp("target").key(), None)
        return SUCCEEDED

    def _shift_along_face(self, target: Target, goal: Any) -> bool:
        """Measure where the face is centred along it; True when the goal was shifted."""
        wm = self.world
        limit = float(self.inp("max_lateral_adjust_m"))
        key = target.key()
        done = wm.faces.lateral_corrections.get(key, 0)
        if limit <= 0 or done >= int(self.inp("max_lateral_corrections")):
            return False
        if not self._fresh_frame():
            return False
        col = wm.column(target.column_id)
        if col is None:
            return False
        T_map_cam = wm.perception.pose.T() @ np.asarray(wm.services.robot.T_base_cam, dtype=float)
        off = face_lateral_offset(
            wm.perception.frame,
            wm.perception.labels,
            T_map_cam,
            goal.face_center_xy,
            goal.normal_xy,
            face_width(col.box, int(target.face)),
        )
        if off is None or abs(off) <= self.inp("lateral_tol_m"):
            return False
        base = wm.goal_for(target, self._standoff(), shifted=False)
        if base is None:
            return False
        tangent = face_tangent(goal.normal_xy)
        measured = np.asarray(goal.face_center_xy, dtype=float) + off * tangent
        total = float(np.clip((measured - base.face_center_xy) @ tangent, -limit, limit))
        wm.faces.offsets[key] = total
        centre = np.asarray(base.face_center_xy, dtype=float) + total * tangent
        wm.faces.anchors[key] = (float(centre[0]), float(centre[1]), limit)
        wm.faces.lateral_corrections[key] = done + 1
        self.feedback_message = f"face centred {off:+.2f} m along the face: goal shifted"
        wm.event("align", f"C{target.column_id} f{target.face}: {self.feedback_message}")
        return True
