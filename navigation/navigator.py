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
from navigation.dwa import DwaParams, DwaPlanner
from navigation.errors import NavError, NavState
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
    """How far along the path the shim's heading is taken."""
    max_w_radps: float = 1.0
    """Yaw-rate cap for everything the navigator commands, below the robot's own limit (Nav2's
    TurtleBot3 DWB ``max_vel_theta``): fast turns cost visual SLAM its tracking."""
    rotate_max_w: float = 1.0
    """Yaw rate cap of the in-place turns (shim and final), rad/s (at most ``max_w_radps``)."""
    slow_radius_m: float = 0.6
    """Within this distance of the goal, speed is capped to approach it gently."""
    control_period_s: float = 0.1
    """Assumed tick when two updates share a timestamp."""
    max_detour_factor: float = 3.0
    """A global path longer than this many times the straight distance to the goal, and longer
    than that distance plus ``max_detour_extra_m``, fails as ``detour``: on a robot's own map a
    path that goes round the world is a map that is wrong (stray points walling the goal in),
    and following it leads away into unknown space where visual SLAM drifts. 0: no limit."""
    max_detour_extra_m: float = 6.0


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
    phase: str = ""
    """While running: ``approach``, ``blocked`` (no collision-free DWA trajectory), ``shim`` or
    ``rotate``; empty otherwise."""

    @property
    def reason(self) -> str:
        """Readable text: the error's value when failed, else the phase."""
        return self.error.value if self.state is NavState.FAILED else self.phase


class Navigator:
    """Drives to one goal pose at a time."""

    def __init__(self, limits: KinematicLimits | None = None, params: NavParams | None = None):
        self.limits = limits or KinematicLimits()
        self.params = params or NavParams()
        local_limits = replace(self.limits, max_w=min(self.limits.max_w, self.params.max_w_radps))
        self._rotate_w = min(self.params.rotate_max_w, local_limits.max_w)
        planner_params = self.params.planner
        if planner_params.min_clearance_m <= 0:
            need = self.limits.radius_m + self.params.dwa.safety_margin_m
            planner_params = replace(planner_params, min_clearance_m=need)
        self.planner = GlobalPlanner(planner_params)
        self.dwa = DwaPlanner(local_limits, self.params.dwa)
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
        self.progress.reset()
        self.oscillation.reset()
        self.dwa.reset()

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
            w = rotate_command(err, float(vel[1]), self.limits, dt, self._rotate_w)
            return self._running("rotate", t, pose, 0.0, w)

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
            w = rotate_command(head_err, float(vel[1]), self.limits, dt, self._rotate_w)
            return self._running("shim", t, pose, 0.0, w)

        r = self.dwa.plan(
            (x, y, yaw), (float(vel[0]), float(vel[1])), self._path, (gx, gy, gyaw), grid
        )
        v, w = r.v, r.w
        if d_goal < p.slow_radius_m:  # approach gently: brake to reach the goal at rest
            v = min(v, math.sqrt(2.0 * 0.5 * self.limits.acc_v * d_goal), 0.8 * d_goal + 0.02)
        if self.oscillation.update(t, (x, y, yaw), w):
            return self._fail(NavError.DEADLOCK)
        return self._running("approach" if r.valid else "blocked", t, pose, v, w, osc=False)

    def _running(
        self,
        phase: str,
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
        return self.planner.plan(grid, start_xy, self._goal[:2])


def _point_along(path: np.ndarray, xy: np.ndarray, dist_m: float) -> np.ndarray:
    """The path point ``dist_m`` further along than the point nearest ``xy``."""
    i0 = int(np.argmin(np.hypot(*(path - xy).T)))
    rest = path[i0:]
    if len(rest) == 1:
        return rest[0]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))])
    j = min(int(np.searchsorted(s, dist_m)), len(rest) - 1)
    return rest[j]
