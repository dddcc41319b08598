"""Navigator: global plan + DWA + progress and oscillation checks + final rotation to the goal.

Call ``update`` once per control tick with the robot's pose and velocity and the current grid;
it returns the command to send and the navigation state. A failure is sticky (the robot stops)
until the next ``set_goal``, and carries a ``NavError`` so a behaviour tree can pick a recovery:
``PROGRESS_TIMEOUT`` (progress checker), ``DEADLOCK`` (oscillation), ``NO_PATH``,
``BLOCKED_BY_UNMAPPED`` (a new grid blocked the path and no way round is left), ``DETOUR`` (a
path far longer than the way there: see ``NavParams.max_detour_factor``),
``GOAL_IN_COLLISION``, ``GOAL_OUTSIDE_MAP``, and ``NO_GOAL`` / ``CANCELLED`` without a goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mapping.grid import INSCRIBED_COST, OccupancyGrid
from navigation.api import NavPhase
from navigation.dwa import DwaParams, DwaPlanner
from navigation.errors import NavError, NavState
from navigation.footprint import Footprint, free_turn_direction
from navigation.limits import KinematicLimits
from navigation.planner import GlobalPlanner, PlannerParams, path_blocked
from navigation.progress import OscillationDetector, OscillationParams, ProgressChecker
from navigation.recovery import rotate_command, wrap_angle

RUNNING, SUCCEEDED, FAILED = NavState.RUNNING, NavState.SUCCEEDED, NavState.FAILED


@dataclass(frozen=True)
class NavParams:
    """Navigator settings."""

    planner: PlannerParams = field(default_factory=PlannerParams)
    dwa: DwaParams = field(default_factory=DwaParams)
    oscillation: OscillationParams = field(default_factory=OscillationParams)
    required_movement_m: float = 0.1
    """Progress checker: movement needed within ``time_allowance_s`` (TurtleBot3 Nav2)."""
    time_allowance_s: float = 10.0
    replan_period_s: float = 1.0
    """A new grid triggers a replan at most this often (sooner when the path is blocked)."""
    use_global_planner: bool = True
    """False: DWA follows the straight line to the goal (the paper's far-goal set-up)."""
    xy_latch_fraction: float = 0.5
    """The robot stops translating once within this fraction of the xy tolerance, then turns;
    it keeps the latch while it stays within the tolerance (Nav2's stateful goal checker)."""
    yaw_settle_fraction: float = 0.5
    """The final turn aims at this fraction of the yaw tolerance."""
    rotate_shim_rad: float = 1.0
    """Turn in place first when the path leaves at more than this angle (Nav2 RotationShim)."""
    shim_lookahead_m: float = 0.4
    standstill_recovery: bool = True
    """When the DWA's best choice far from the goal is to stand still, turn onto the path and
    drive the best arc that keeps the margin (below); False: stand, as DWB does, until the
    progress checker fires (the baseline)."""
    standstill_shim_rad: float = 0.15
    """When the DWA's best choice does not drive (every forward arc is refused, or standing is
    its best score) and the path leaves at more than this angle, turn in place onto the path
    instead: beside a column face, inside the corner of its rasterised outline, only arcs that
    already head away from it keep the margin, and the critics' pull towards the goal round
    the corner would otherwise hold the robot there until the progress checker fires."""
    standstill_lookahead_m: float = 0.15
    """How far along the path the heading of that turn is taken (the path's first leg: the
    shim's look-ahead can reach past the bend that leads away from the face)."""
    """How far along the path the shim's heading is taken."""
    max_w_radps: float = 1.0
    """Yaw-rate cap for everything the navigator commands, below the robot's own limit (Nav2's
    TurtleBot3 DWB ``max_vel_theta``): fast turns cost visual SLAM its tracking."""
    rotate_max_w: float = 1.0
    """Yaw rate cap of the in-place turns (shim and final), rad/s (at most ``max_w_radps``)."""
    slow_radius_m: float = 0.6
    """Within this distance of the goal, speed is capped to approach it gently."""
    brake_to_goal: bool = True
    """Drive at the robot's speed up to the goal and brake only within the braking distance
    (at ``brake_fraction`` of the acceleration limit) or where the arc into the goal needs more
    yaw rate than the cap allows; the DWA scores rollouts by when they arrive
    (``DwaParams.arrival_time``). False: the baseline, 0.8 m/s per metre of distance left
    within ``slow_radius_m`` and DWB's end-point goal critic."""
    brake_fraction: float = 0.5
    """Share of the acceleration limits the goal approach and the turns in place brake at."""
    fast_turns: bool = True
    """Turns in place (shim, final) run at the yaw-rate cap until the braking angle, then on a
    one-tick-ahead proportional tail (``KinematicLimits.turn_rate``); False: the baseline's
    2 rad/s per radian tail (``navigation.recovery.rotate_command``), half a second of time
    constant at the end of every turn."""
    control_period_s: float = 0.1
    """Assumed tick when two updates share a timestamp."""
    max_detour_factor: float = 3.0
    """A global path longer than this many times the straight distance to the goal, and longer
    than that distance plus ``max_detour_extra_m``, fails as ``detour``: on a robot's own map a
    path that goes round the world is a map that is wrong (stray points walling the goal in),
    and following it leads away into unknown space where visual SLAM drifts. 0: no limit."""
    max_detour_extra_m: float = 6.0
    path_slack_m: float = 0.05
    """The global path keeps this much more clearance than the local planner needs (robot
    radius plus the DWA's safety margin) wherever the map leaves room: a path that runs right
    along the DWA's limit round a column corner cannot be followed by any arc (each one cuts
    inside and is refused), and the robot stands there until the progress checker fires.
    Where no such path exists, the path keeps the bare limit. 0: the bare limit only."""
    use_footprint: bool = True
    """Check the robot's real polygon (when the Navigator is given one) along the DWA's
    rollouts and in turns in place; False: the circle of the robot radius only (Nav2's
    TurtleBot3 set-up, the baseline)."""


@dataclass(frozen=True, eq=False)
class NavStatus:
    """What ``Navigator.update`` decided this tick."""

    state: NavState
    error: NavError
    """Why it failed; ``NONE`` unless ``state`` is FAILED."""
    v: float
    """Linear velocity command (m/s)."""
    w: float
    """Yaw-rate command (rad/s)."""
    path: np.ndarray | None = None
    """(M, 2) current global path in the grid's frame."""
    phase: NavPhase = NavPhase.NONE
    """While running: ``APPROACH``, ``BLOCKED`` (no collision-free DWA trajectory), ``SHIM`` or
    ``ROTATE``; ``NONE`` otherwise."""

    @property
    def reason(self) -> str:
        """Readable text: the error's value when failed, else the phase's."""
        return self.error.value if self.state is NavState.FAILED else self.phase.value


class Navigator:
    """Drives to one goal pose at a time."""

    def __init__(
        self,
        limits: KinematicLimits | None = None,
        params: NavParams | None = None,
        footprint: Footprint | None = None,
    ):
        """``footprint``: the robot's real polygon; with it the DWA checks the polygon along
        every rollout and a turn in place goes the way round its sweep is free (None: the
        circle of ``limits.radius_m`` only)."""
        self.limits = limits or KinematicLimits()
        self.params = params or NavParams()
        self.footprint = footprint if self.params.use_footprint else None
        local_limits = replace(self.limits, max_w=min(self.limits.max_w, self.params.max_w_radps))
        self._rotate_w = min(self.params.rotate_max_w, local_limits.max_w)
        planner_params = self.params.planner
        if planner_params.min_clearance_m <= 0:
            need = self.limits.radius_m + self.params.dwa.safety_margin_m
            planner_params = replace(planner_params, min_clearance_m=need)
        levels = [planner_params.min_clearance_m]
        if self.params.path_slack_m > 0:
            levels.insert(0, planner_params.min_clearance_m + self.params.path_slack_m)
        self._planners = [GlobalPlanner(replace(planner_params, min_clearance_m=c)) for c in levels]
        self.planner = self._planners[0]
        """The first planner asked (the widest clearance); the others are the fallbacks."""
        self.dwa = DwaPlanner(local_limits, self.params.dwa, self.footprint)
        self.progress = ProgressChecker(
            self.params.required_movement_m, self.params.time_allowance_s
        )
        self.oscillation = OscillationDetector(self.params.oscillation)
        self._goal: np.ndarray | None = None
        self._xy_tol = 0.1
        self._yaw_tol = math.radians(5.0)
        self.cancel()

    # -- goal handling -------------------------------------------------------------------------
    def set_goal(
        self,
        goal: tuple[float, float, float],
        xy_tol_m: float = 0.1,
        yaw_tol_rad: float = math.radians(5.0),
    ) -> None:
        """Start navigating to ``goal`` = (x, y, yaw); resets the checkers and the path."""
        self._goal = np.asarray(goal, dtype=float)
        self._xy_tol, self._yaw_tol = float(xy_tol_m), float(yaw_tol_rad)
        self._cancelled = False
        self._reset_run()

    def cancel(self) -> None:
        """Drop the goal; the next ``update`` commands zero velocity (and reports CANCELLED
        when there was a goal)."""
        self._cancelled = getattr(self, "_goal", None) is not None
        self._goal = None
        self._reset_run()

    def _reset_run(self) -> None:
        self._path: np.ndarray | None = None
        self._grid: OccupancyGrid | None = None
        self._t_plan = -math.inf
        self._t_last: float | None = None
        self._latched = False
        self._t_latched = 0.0
        self._failure: NavError | None = None
        self._w_cmd = 0.0
        self._turn: tuple[str, int] | None = None
        self.progress.reset()
        self.oscillation.reset()
        self.dwa.reset()

    @property
    def planner_levels(self) -> list[PlannerParams]:
        """The settings of the planners ``update`` asks, in order (the widest clearance first;
        each falls back to full resolution itself; then all of them again through the escape
        zone of a start too close to something): what ``choose_viewpoint`` judges a pose's way
        there by, so that it calls reachable what this navigator can reach."""
        return [pl.params for pl in self._planners]

    @property
    def goal(self) -> np.ndarray | None:
        return None if self._goal is None else self._goal.copy()

    @property
    def path(self) -> np.ndarray | None:
        return self._path

    # -- the tick ------------------------------------------------------------------------------
    def update(
        self,
        t: float,
        pose: tuple[float, float, float],
        vel: tuple[float, float],
        grid: OccupancyGrid,
    ) -> NavStatus:
        """One control step: returns the command (v, w) and the state."""
        p = self.params
        if self._goal is None:
            why = NavError.CANCELLED if self._cancelled else NavError.NO_GOAL
            return NavStatus(FAILED, why, 0.0, 0.0, None)
        if self._failure is not None:
            return NavStatus(FAILED, self._failure, 0.0, 0.0, self._path)
        dt = p.control_period_s if self._t_last is None else max(t - self._t_last, 1e-3)
        self._t_last = t
        x, y, yaw = (float(c) for c in pose)
        gx, gy, gyaw = (float(c) for c in self._goal)
        d_goal = math.hypot(gx - x, gy - y)

        # final phase: within tolerance, turn to face the goal's yaw
        if d_goal <= self._xy_tol * p.xy_latch_fraction:
            if not self._latched:
                self._t_latched = t
            self._latched = True
        elif d_goal > self._xy_tol:
            self._latched = False
        if self._latched:
            err = wrap_angle(gyaw - yaw)
            self.progress.reset(t, (x, y))
            if t - self._t_latched > p.time_allowance_s:  # the final turn is bounded too
                return self._fail(NavError.PROGRESS_TIMEOUT)
            if abs(err) <= self._yaw_tol * p.yaw_settle_fraction or (
                abs(err) <= self._yaw_tol and abs(vel[1]) < 0.05
            ):
                self._w_cmd = 0.0
                return NavStatus(SUCCEEDED, NavError.NONE, 0.0, 0.0, self._path)
            way = self._turn_way("final", grid, pose, gyaw)
            w = self._turn_rate(_the_way(err, way), float(vel[1]), dt)
            return self._running(NavPhase.ROTATE, t, pose, 0.0, w)

        if not bool(grid.in_bounds(grid.world_to_cell(self._goal[:2]))):
            return self._fail(NavError.GOAL_OUTSIDE_MAP)
        if grid.cost_at(self._goal[:2]) >= INSCRIBED_COST:
            return self._fail(NavError.GOAL_IN_COLLISION)

        # global plan: on the first tick, on a new grid at most once per replan period, and at
        # once when a new grid blocks the current path
        if not self.progress.check(t, (x, y, yaw)):
            return self._fail(NavError.PROGRESS_TIMEOUT)
        fresh_grid = grid is not self._grid
        blocked = fresh_grid and self._path is not None and path_blocked(grid, self._path)
        if self._path is None or blocked or (fresh_grid and t - self._t_plan >= p.replan_period_s):
            path = self._plan(grid, (x, y))
            if path is None:
                # a path this goal had is blocked now: something the map did not have before
                return self._fail(NavError.BLOCKED_BY_UNMAPPED if blocked else NavError.NO_PATH)
            if self._detour(path, d_goal):
                return self._fail(NavError.DETOUR)
            self._path, self._grid, self._t_plan = path, grid, t
        assert self._path is not None

        # rotation shim: face the path before driving along it
        ahead = _point_along(self._path, np.array([x, y]), p.shim_lookahead_m)
        head_err = wrap_angle(math.atan2(ahead[1] - y, ahead[0] - x) - yaw)
        if d_goal > p.shim_lookahead_m and abs(head_err) > p.rotate_shim_rad:
            way = self._turn_way("shim", grid, pose, yaw + head_err)
            if way != 0:  # neither way round is free: the DWA's polygon-checked arcs take over
                err = _the_way(head_err, way)
                w = self._turn_rate(err, float(vel[1]), dt)
                return self._running(NavPhase.SHIM, t, pose, 0.0, w)
        elif self._turn is not None and self._turn[0] == "shim":
            self._turn = None

        arrive_m, v_cap = 0.0, None
        if p.brake_to_goal:
            arrive_m = self._xy_tol * p.xy_latch_fraction
            v_cap = self._approach_cap(d_goal, math.atan2(gy - y, gx - x) - yaw)
        r = self.dwa.plan(
            (x, y, yaw), (float(vel[0]), float(vel[1])), self._path, (gx, gy, gyaw), grid,
            arrive_radius_m=arrive_m, max_v=v_cap,
        )  # fmt: skip
        standing = p.standstill_recovery and abs(r.v) < 1e-6 and d_goal > p.shim_lookahead_m
        near_err = self._heading_error(pose, p.standstill_lookahead_m) if standing else 0.0
        if standing and abs(near_err) > p.standstill_shim_rad:
            way = self._turn_way("standstill", grid, pose, yaw + near_err)
            if way != 0:
                err = _the_way(near_err, way)
                w = self._turn_rate(err, float(vel[1]), dt)
                return self._running(NavPhase.SHIM, t, pose, 0.0, w)
        elif self._turn is not None and self._turn[0] == "standstill":
            self._turn = None
        if standing and abs(near_err) <= p.standstill_shim_rad:
            # facing the path and still standing: the critics' pull to the goal round the
            # corner beats every arc that keeps the margin; drive the best of those instead
            moving = self.dwa.plan(
                (x, y, yaw), (float(vel[0]), float(vel[1])), self._path, (gx, gy, gyaw), grid,
                require_motion=True, arrive_radius_m=arrive_m, max_v=v_cap,
            )  # fmt: skip
            if moving.valid:
                r = moving
        v, w = r.v, r.w
        if v_cap is not None:
            v = min(v, v_cap)
        elif d_goal < p.slow_radius_m:  # approach gently: brake to reach the goal at rest
            v = min(v, math.sqrt(2.0 * 0.5 * self.limits.acc_v * d_goal), 0.8 * d_goal + 0.02)
        if self.oscillation.update(t, (x, y, yaw), w):
            return self._fail(NavError.DEADLOCK)
        phase = NavPhase.APPROACH if r.valid else NavPhase.BLOCKED
        return self._running(phase, t, pose, v, w, osc=False)

    def _running(
        self,
        phase: NavPhase,
        t: float,
        pose: tuple[float, float, float],
        v: float,
        w: float,
        osc: bool = True,
    ) -> NavStatus:
        if osc and self.oscillation.update(t, pose, w):
            return self._fail(NavError.DEADLOCK)
        self._w_cmd = w
        return NavStatus(RUNNING, NavError.NONE, float(v), float(w), self._path, phase)

    def _approach_cap(self, d_goal: float, bearing_rad: float) -> float:
        """Top speed (m/s) ``d_goal`` metres from the goal seen ``bearing_rad`` off the heading:
        the speed that still stops on the goal braking at ``brake_fraction`` of the limit, and
        the speed at which the arc into the goal (curvature 2 sin(bearing) / distance; a goal
        behind counts as 90 degrees off) stays within the local planner's yaw-rate cap."""
        lim, p = self.limits, self.params
        v = math.sqrt(2.0 * p.brake_fraction * lim.acc_v * d_goal)
        s = abs(math.sin(bearing_rad)) if math.cos(bearing_rad) > 0.0 else 1.0
        if s > 1e-6:
            v = min(v, self.dwa.limits.max_w * d_goal / (2.0 * s))
        return min(v, lim.max_v)

    def _turn_rate(self, err_rad: float, w_now: float, dt_s: float) -> float:
        """Yaw rate of a turn in place by ``err_rad`` (see ``NavParams.fast_turns``)."""
        if self.params.fast_turns:
            return self.limits.turn_rate(
                err_rad, w_now, dt_s, self._rotate_w, self.params.brake_fraction
            )
        return rotate_command(err_rad, w_now, self.limits, dt_s, self._rotate_w)

    def _heading_error(self, pose: tuple[float, float, float], lookahead_m: float) -> float:
        """Angle (rad) from the robot's heading to the path point ``lookahead_m`` ahead."""
        assert self._path is not None
        x, y, yaw = pose
        ahead = _point_along(self._path, np.array([x, y]), lookahead_m)
        return float(wrap_angle(math.atan2(ahead[1] - y, ahead[0] - x) - yaw))

    def _turn_way(
        self, kind: str, grid: OccupancyGrid, pose: tuple[float, float, float], yaw_to: float
    ) -> int:
        """Which way a turn in place onto ``yaw_to`` goes (+1, -1; 0: neither way is free),
        decided when the turn starts and kept while it lasts (else the short way, which flips
        past half a turn, would undo the long one); "neither" is asked again each tick, as the
        robot moves. Without a footprint: the short way."""
        if self._turn is not None and self._turn[0] == kind and self._turn[1] != 0:
            return self._turn[1]
        if self.footprint is None:
            way = 1 if wrap_angle(yaw_to - pose[2]) >= 0 else -1
        else:
            way = free_turn_direction(grid, np.asarray(pose, dtype=float), yaw_to, self.footprint)
            if way == 0 and kind == "final":
                # at the goal there is nowhere else to turn: the short way, as without one
                way = 1 if wrap_angle(yaw_to - pose[2]) >= 0 else -1
        self._turn = (kind, way)
        return way

    def _fail(self, error: NavError) -> NavStatus:
        self._failure = error
        self._w_cmd = 0.0
        return NavStatus(FAILED, error, 0.0, 0.0, self._path)

    def _detour(self, path: np.ndarray, straight_m: float) -> bool:
        p = self.params
        if p.max_detour_factor <= 0 or len(path) < 2:
            return False
        length = float(np.hypot(*np.diff(path, axis=0).T).sum())
        return length > max(p.max_detour_factor * straight_m, straight_m + p.max_detour_extra_m)

    def _plan(self, grid: OccupancyGrid, start_xy: tuple[float, float]) -> np.ndarray | None:
        assert self._goal is not None
        if not self.params.use_global_planner:
            a, b = np.asarray(start_xy), self._goal[:2]
            n = max(int(np.hypot(*(b - a)) / 0.05), 1) + 1
            return a + (b - a) * np.linspace(0, 1, n)[:, None]
        # every planner first; then, for a start too close to something, the same through its
        # escape zone (the plain searches keep the clearance wherever they find a way)
        for escape in (False, True):
            for planner in self._planners:
                path = planner.plan(grid, start_xy, self._goal[:2], escape=escape)
                if path is not None:
                    return path
        return None


def _the_way(err_rad: float, way: int, deadband_rad: float = 0.3) -> float:
    """The turn ``err_rad`` (wrapped) taken the way ``way`` says (+1 counter-clockwise, -1
    clockwise): the long way round when it disagrees with the sign of the short one, unless it
    is within ``deadband_rad`` (an overshoot at the end of a turn is corrected back, not by
    another full turn)."""
    if abs(err_rad) < deadband_rad:
        return err_rad
    if way > 0 and err_rad < 0:
        return err_rad + 2.0 * math.pi
    if way < 0 and err_rad > 0:
        return err_rad - 2.0 * math.pi
    return err_rad


def _point_along(path: np.ndarray, xy: np.ndarray, dist_m: float) -> np.ndarray:
    """The path point ``dist_m`` further along than the point nearest ``xy``."""
    i0 = int(np.argmin(np.hypot(*(path - xy).T)))
    rest = path[i0:]
    if len(rest) == 1:
        return rest[0]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))])
    j = min(int(np.searchsorted(s, dist_m)), len(rest) - 1)
    return rest[j]
