"""Recovery motions (Nav2's spin, back-up and wait, and backing out of a dead end), bounded in
time and checked against the grid.

Each has ``start(t, pose)`` and ``step(t, pose, grid) -> (v, w, state)`` with a ``NavState``;
after a failure ``reason`` says why (``timeout``, ``collision_ahead``). ``RecoveryMotions`` is the
mission's factory (``navigation.api.RecoveryFactory``): a leaf's request in, the motion out, with
the mission's limits and footprint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.geometry import wrap_angle
from mapping.grid import OccupancyGrid
from navigation.api import BackOutRequest, BackUpRequest, RecoveryRequest, SpinRequest, WaitRequest
from navigation.errors import NavState
from navigation.footprint import Footprint, can_turn_around, footprint_collides, turn_collides
from navigation.limits import KinematicLimits

RUNNING, SUCCEEDED, FAILED = NavState.RUNNING, NavState.SUCCEEDED, NavState.FAILED

Pose = tuple[float, float, float]


def rotate_command(
    err_rad: float, w_now: float, limits: KinematicLimits, dt_s: float, max_w: float | None = None
) -> float:
    """Yaw rate that turns by ``err_rad`` and stops on it: capped by the braking distance
    (sqrt(2 a |e|)), a proportional term near the target, and the acceleration limit."""
    w_cap = limits.max_w if max_w is None else min(max_w, limits.max_w)
    mag = min(w_cap, math.sqrt(2.0 * limits.acc_w * abs(err_rad) * 0.8), 2.0 * abs(err_rad))
    target = math.copysign(max(mag, 0.1 if abs(err_rad) > 1e-3 else 0.0), err_rad)
    dw = limits.acc_w * max(dt_s, 1e-3)
    return float(np.clip(target, w_now - dw, w_now + dw))


def _check(
    name: str, value: float, *, positive: bool = False, minimum: float | None = None
) -> float:
    """``value`` as a float, or a ValueError naming it when it is not finite or out of range
    (a NaN allowance or speed would make a recovery run forever)."""
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value}")
    if positive and not v > 0:
        raise ValueError(f"{name} must be > 0, got {value}")
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return v


class _Recovery:
    def __init__(self, limits: KinematicLimits, time_allowance_s: float) -> None:
        time_allowance_s = _check("time_allowance_s", time_allowance_s, minimum=0.0)
        self.limits = limits
        self.time_allowance_s = time_allowance_s
        self.reason = ""
        self.state = RUNNING
        self._t0 = 0.0
        self._t_last = 0.0
        self._w = 0.0
        self._v = 0.0

    def start(self, t: float, pose: Pose) -> None:
        self._t0 = self._t_last = t
        self.state, self.reason = RUNNING, ""
        self._v = self._w = 0.0

    def _finish(self, state: NavState, reason: str = "") -> tuple[float, float, NavState]:
        self.state, self.reason = state, reason
        self._v = self._w = 0.0
        return 0.0, 0.0, state

    def _dt(self, t: float) -> float:
        dt = t - self._t_last
        self._t_last = t
        return dt if dt > 0 else 0.1

    def _clearance(self, grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
        return grid.clearance_at(xy)


class Spin(_Recovery):
    """Turn in place by ``angle_rad`` (positive: counter-clockwise)."""

    def __init__(
        self,
        angle_rad: float,
        limits: KinematicLimits | None = None,
        max_w: float = 1.0,
        time_allowance_s: float | None = None,
        tolerance_rad: float = 0.03,
        footprint: Footprint | None = None,
    ) -> None:
        """``footprint``: the robot's polygon, whose sweep is checked ahead of the turn (a
        rectangle off the wheel axis sweeps more than its cell); None: the circle."""
        lim = limits or KinematicLimits()
        self.footprint = footprint
        angle_rad = _check("Spin.angle_rad", angle_rad)
        max_w = _check("Spin.max_w", max_w, positive=True)
        tolerance_rad = _check("Spin.tolerance_rad", tolerance_rad, minimum=0.0)
        allowance = (
            time_allowance_s if time_allowance_s is not None else abs(angle_rad) / (0.5 * max_w) + 5
        )
        super().__init__(lim, allowance)
        self.angle_rad, self.max_w, self.tolerance_rad = angle_rad, max_w, tolerance_rad
        self._turned = 0.0
        self._yaw = 0.0

    def start(self, t: float, pose: Pose) -> None:
        super().start(t, pose)
        self._turned, self._yaw = 0.0, float(pose[2])

    def step(self, t: float, pose: Pose, grid: OccupancyGrid) -> tuple[float, float, NavState]:
        if self.state != RUNNING:
            return 0.0, 0.0, self.state
        dt = self._dt(t)
        self._turned += wrap_angle(pose[2] - self._yaw)
        self._yaw = float(pose[2])
        remaining = self.angle_rad - self._turned
        if abs(remaining) <= self.tolerance_rad:
            return self._finish(SUCCEEDED)
        if t - self._t0 > self.time_allowance_s:
            return self._finish(FAILED, "timeout")
        if self.footprint is not None:
            # the polygon's sweep over the next stretch of the turn (up to 0.3 rad)
            ahead = float(pose[2]) + math.copysign(min(abs(remaining), 0.3), remaining)
            if turn_collides(grid, np.asarray(pose, dtype=float), ahead, self.footprint):
                return self._finish(FAILED, "collision_ahead")
        # a circular footprint sweeps nothing new when turning in place: only its cell matters
        elif float(self._clearance(grid, np.asarray(pose[:2]))) < self.limits.radius_m * 0.5:
            return self._finish(FAILED, "collision_ahead")
        self._w = rotate_command(remaining, self._w, self.limits, dt, self.max_w)
        return 0.0, self._w, RUNNING


class BackUp(_Recovery):
    """Drive straight backwards ``distance_m`` at ``speed_mps`` (Nav2 BackUp)."""

    def __init__(
        self,
        distance_m: float = 0.15,
        speed_mps: float = 0.05,
        limits: KinematicLimits | None = None,
        time_allowance_s: float | None = None,
        simulate_ahead_s: float = 2.0,
    ) -> None:
        lim = limits or KinematicLimits()
        distance_m = _check("BackUp.distance_m", distance_m)
        speed_mps = _check("BackUp.speed_mps", abs(speed_mps), positive=True)
        simulate_ahead_s = _check("BackUp.simulate_ahead_s", simulate_ahead_s, minimum=0.0)
        allowance = (
            time_allowance_s if time_allowance_s is not None else abs(distance_m) / speed_mps + 5
        )
        super().__init__(lim, allowance)
        self.distance_m, self.speed_mps = abs(distance_m), abs(speed_mps)
        self.simulate_ahead_s = simulate_ahead_s
        self._xy0 = np.zeros(2)

    def start(self, t: float, pose: Pose) -> None:
        super().start(t, pose)
        self._xy0 = np.asarray(pose[:2], dtype=float)

    def step(self, t: float, pose: Pose, grid: OccupancyGrid) -> tuple[float, float, NavState]:
        if self.state != RUNNING:
            return 0.0, 0.0, self.state
        dt = self._dt(t)
        xy = np.asarray(pose[:2], dtype=float)
        travelled = float(np.hypot(*(xy - self._xy0)))
        if travelled >= self.distance_m:
            return self._finish(SUCCEEDED)
        if t - self._t0 > self.time_allowance_s:
            return self._finish(FAILED, "timeout")
        # Nav2 checks the footprint along the motion it will make in the next simulate_ahead_s
        speed = min(self.speed_mps, self.limits.max_v)
        # ... plus the braking distance (the robot does not stop dead when the distance is done)
        # and 1 cm, so that a distance ending exactly on the grid's edge does not round off it
        braking = abs(self._v) ** 2 / (2.0 * max(self.limits.acc_v, 1e-6))
        ahead = min(speed * self.simulate_ahead_s, self.distance_m - travelled) + braking + 0.01
        s = np.linspace(0.0, ahead, max(int(min(ahead, 40.0) / 0.02) + 2, 2))
        back = -np.stack([np.cos(pose[2]), np.sin(pose[2])])
        pts = xy[None, :] + s[:, None] * back[None, :]
        clear = self._clearance(grid, pts)
        if (clear[1:] < self.limits.radius_m).any() and clear[1:].min() < clear[0]:
            return self._finish(FAILED, "collision_ahead")
        self._v = max(-speed, self._v - self.limits.acc_v * dt)
        return self._v, 0.0, RUNNING


class BackOut(_Recovery):
    """Back out of a dead end the way the robot came, until it can turn around.

    Nav2's BackUp drives straight back a fixed distance: in a narrow pocket that is too short
    to leave it, and in a bent one it drives into the side. BackOut reverses along ``trail``
    (the positions the robot passed, oldest first, map frame) with a reverse pure pursuit, and
    succeeds where the footprint's full turn in place is free
    (``navigation.footprint.can_turn_around``); it fails with ``no_room_to_turn`` after
    ``max_distance_m`` without such a place, ``collision_ahead`` when the footprint would touch
    an obstacle within ``simulate_ahead_s``, or ``timeout``.
    """

    def __init__(
        self,
        trail: np.ndarray,
        footprint: Footprint,
        max_distance_m: float = 2.0,
        speed_mps: float = 0.08,
        limits: KinematicLimits | None = None,
        time_allowance_s: float | None = None,
        lookahead_m: float = 0.2,
        simulate_ahead_s: float = 1.0,
    ) -> None:
        lim = limits or KinematicLimits()
        max_distance_m = _check("BackOut.max_distance_m", max_distance_m, positive=True)
        speed_mps = _check("BackOut.speed_mps", abs(speed_mps), positive=True)
        lookahead_m = _check("BackOut.lookahead_m", lookahead_m, positive=True)
        simulate_ahead_s = _check("BackOut.simulate_ahead_s", simulate_ahead_s, minimum=0.0)
        allowance = (
            time_allowance_s if time_allowance_s is not None else max_distance_m / speed_mps * 2 + 5
        )
        super().__init__(lim, allowance)
        t = np.asarray(trail, dtype=float).reshape(-1, 2)
        self.trail = t[np.all(np.isfinite(t), axis=1)]
        self.footprint = footprint
        self.max_distance_m, self.speed_mps = max_distance_m, speed_mps
        self.lookahead_m, self.simulate_ahead_s = lookahead_m, simulate_ahead_s
        self._travelled = 0.0
        self._xy = np.zeros(2)
        self._index = 0

    def start(self, t: float, pose: Pose) -> None:
        super().start(t, pose)
        self._xy = np.asarray(pose[:2], dtype=float)
        self._travelled = 0.0
        # follow the trail back from its point nearest the robot
        if len(self.trail):
            self._index = int(np.argmin(np.hypot(*(self.trail - self._xy).T)))

    def _carrot(self, xy: np.ndarray, yaw: float) -> np.ndarray:
        """The trail point ``lookahead_m`` away, walking the trail towards its oldest end; past
        its end, straight back."""
        i = self._index
        while i > 0 and float(np.hypot(*(self.trail[i] - xy))) < self.lookahead_m:
            i -= 1
        self._index = i
        if len(self.trail) and float(np.hypot(*(self.trail[i] - xy))) >= 0.5 * self.lookahead_m:
            return self.trail[i]
        return xy - self.lookahead_m * np.array([math.cos(yaw), math.sin(yaw)])

    def step(self, t: float, pose: Pose, grid: OccupancyGrid) -> tuple[float, float, NavState]:
        if self.state != RUNNING:
            return 0.0, 0.0, self.state
        dt = self._dt(t)
        xy = np.asarray(pose[:2], dtype=float)
        self._travelled += float(np.hypot(*(xy - self._xy)))
        self._xy = xy
        if self._travelled > 0.02 and can_turn_around(grid, xy, self.footprint):
            return self._finish(SUCCEEDED)
        if self._travelled >= self.max_distance_m:
            return self._finish(FAILED, "no_room_to_turn")
        if t - self._t0 > self.time_allowance_s:
            return self._finish(FAILED, "timeout")
        yaw = float(pose[2])
        carrot = self._carrot(xy, yaw)
        # pure pursuit in the frame of the robot's rear (heading yaw + pi), driven forwards
        rear = yaw + math.pi
        d = carrot - xy
        lateral = -math.sin(rear) * d[0] + math.cos(rear) * d[1]
        dist2 = max(float(d @ d), 1e-6)
        speed = min(self.speed_mps, self.limits.max_v)
        w = float(np.clip(speed * 2.0 * lateral / dist2, -self.limits.max_w, self.limits.max_w))
        # the footprint along the arc it will drive in the next simulate_ahead_s
        n = max(int(self.simulate_ahead_s / 0.1), 1)
        ts = np.arange(1, n + 1) * (self.simulate_ahead_s / n)
        ahead_yaw = yaw + w * ts
        if abs(w) > 1e-6:
            r = -speed / w
            ax = xy[0] + r * (np.sin(ahead_yaw) - math.sin(yaw))
            ay = xy[1] - r * (np.cos(ahead_yaw) - math.cos(yaw))
        else:
            ax, ay = xy[0] - speed * ts * math.cos(yaw), xy[1] - speed * ts * math.sin(yaw)
        poses = np.column_stack([ax, ay, ahead_yaw])
        if footprint_collides(grid, poses, self.footprint).any():
            return self._finish(FAILED, "collision_ahead")
        dv = self.limits.acc_v * dt
        self._v = max(-speed, self._v - dv)
        self._w = w
        return self._v, self._w, RUNNING


class Wait(_Recovery):
    """Stand still for ``duration_s``."""

    def __init__(self, duration_s: float = 5.0, limits: KinematicLimits | None = None) -> None:
        duration_s = _check("Wait.duration_s", duration_s)
        super().__init__(limits or KinematicLimits(), max(duration_s, 0.0))
        self.duration_s = duration_s

    def step(self, t: float, pose: Pose, grid: OccupancyGrid) -> tuple[float, float, NavState]:
        if self.state != RUNNING:
            return 0.0, 0.0, self.state
        if t - self._t0 >= self.duration_s:
            return self._finish(SUCCEEDED)
        return 0.0, 0.0, RUNNING


@dataclass(frozen=True)
class RecoveryMotions:
    """The mission's recovery factory: each ``RecoveryRequest`` as its motion, with the
    navigator's ``limits`` and the robot's ``footprint``. A Spin checks the polygon's sweep
    when ``spin_checks_polygon`` (the navigator plans with the polygon; a Waffle Pi's back
    sweeps 0.257 m, and a spin beside a post would hit it), else the circle; a BackOut always
    needs the polygon, to know where the robot can turn in place."""

    limits: KinematicLimits
    footprint: Footprint
    spin_checks_polygon: bool = True

    def __call__(self, request: RecoveryRequest) -> Spin | BackUp | Wait | BackOut:
        lim = self.limits
        match request:
            case SpinRequest(angle_rad=angle):
                polygon = self.footprint if self.spin_checks_polygon else None
                return Spin(angle, limits=lim, max_w=lim.max_w, footprint=polygon)
            case BackUpRequest(distance_m=distance, speed_mps=speed):
                return BackUp(distance, speed, limits=lim)
            case WaitRequest(duration_s=duration):
                return Wait(duration, limits=lim)
            case BackOutRequest(trail=trail, max_distance_m=distance, speed_mps=speed):
                return BackOut(trail, self.footprint, distance, speed, limits=lim)
        raise TypeError(f"not a recovery request: {request!r}")
