"""Motion leaves: NavigateTo (planner + DWA through ``navigation.Navigator``, to a pose of the
face's viewpoint region), NavErrorIs (branch on why it failed; the alignment at the goal is
``behaviors.align``), AdvanceUntilColumnFound (the paper's initialisation, plus
rotate-and-search), the Nav2-style recoveries Spin / BackUp / Wait, and BackOut (reverse along
the way the robot came until it can turn around). The driving ones are
``behaviors.action.ActionLeaf``s: they stop the robot when they end or are halted."""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from behaviors.action import RUNNING, SUCCEEDED, ActionLeaf, Outcome, failed
from behaviors.base import READ, WRITE, MissionBehaviour, Status, port
from behaviors.nav_step import drive_along, step_navigator
from behaviors.world_model import Target, wrap_angle
from mapping.grid import OccupancyGrid
from navigation.api import (
    BackOutRequest,
    BackUpRequest,
    RecoveryMotion,
    RecoveryRequest,
    SpinRequest,
    WaitRequest,
)
from navigation.errors import REGION_RETRY_ERRORS, NavError, NavState, as_error, parse_codes
from navigation.viewpoints import (
    RegionMemory,
    RegionParams,
    Viewpoint,
    ViewpointChoice,
    ViewpointRegion,
    choose_viewpoint,
    untried,
)


def _standoff(node: MissionBehaviour) -> float:
    s = float(node.inp("standoff_m"))
    return s if s > 0 else node.world.services.params.standoff_m


def depth_clearance_m(frame: Any, band: tuple[float, float] = (0.25, 0.6)) -> float:
    """Near distance ahead from the depth image: 5th percentile of valid depth in the central
    third of the columns, rows ``band`` (fractions of the height). inf when nothing is valid."""
    if frame is None:
        return math.inf
    d = np.asarray(frame.depth_m)
    h, w = d.shape[:2]
    patch = d[int(band[0] * h) : int(band[1] * h), w // 3 : 2 * w // 3]
    valid = patch[patch > 0]
    if valid.size < 20:
        return math.inf
    return float(np.percentile(valid, 5))


class NavigateTo(ActionLeaf):
    """Drive to a pose of the viewpoint region of ``target``'s face; the goal is re-read every
    tick, so it follows the box when the parametric map moves it. The region is the nominal face
    goal widened by ``standoff_band_m``, ``max_lateral_m`` and ``max_view_angle_deg``
    (``navigation.viewpoints``): the nominal pose when it is reachable on the current grid, else
    the best reachable one. When navigating to a pose fails because it cannot be reached
    (``GOAL_IN_COLLISION``, ``NO_PATH``, ``DETOUR``, ``GOAL_OUTSIDE_MAP``) the pose is remembered
    for the face (``RegionMemory``, kept across this leaf's restarts until the face is reached;
    a failed way there rules out the poses near it too), the robot holds still for
    ``retry_wait_s`` (doubled after each failure in a row) and the best pose not tried yet is
    next: no pose is tried twice, so it never oscillates between two goals. FAILURE with the
    navigator's ``NavError`` on ``error_code`` when ``max_tries`` poses failed since this start
    (the retry budget), when no untried pose is left (the region is exhausted: also at once on
    a later start), on a deadlock or no progress, and when the time budget (``budget_base_s`` +
    ``budget_s_per_m`` x the distance at the start) or ``timeout_s`` runs out."""

    INPUT_PORTS = {
        "target": port(Target, None, "face to reach (from SelectTarget)"),
        "standoff_m": port(float, -1.0, "stand-off distance; <= 0: the mission's"),
        "xy_tol_m": port(float, -1.0, "position tolerance; <= 0: the mission's"),
        "yaw_tol_rad": port(float, -1.0, "heading tolerance; <= 0: the mission's"),
        "follow_m": port(float, 0.05, "re-send the goal when it moved more than this", ge=0.0),
        "timeout_s": port(float, 300.0, "give up after this long (every wait is bounded)", gt=0.0),
        "budget_base_s": port(
            float, 40.0, "time budget: this much, plus budget_s_per_m ...", ge=0.0
        ),
        "budget_s_per_m": port(
            float, 0.0, "... times the distance to the goal at the start (0: no budget)", ge=0.0
        ),
        "standoff_band_m": port(
            float, 0.0, "viewpoint region: stand-off this much shorter or longer (m)", ge=0.0
        ),
        "max_lateral_m": port(
            float, 0.0, "viewpoint region: shift along the face up to this (m; 0: none)", ge=0.0
        ),
        "max_view_angle_deg": port(
            float, 15.0, "viewpoint region: largest angle to the face normal", ge=0.0, le=60.0
        ),
        "max_tries": port(
            int, 4, "poses of the region that may fail before this fails (per start)", ge=1
        ),
        "retry_wait_s": port(
            float, 0.5, "hold still before the next pose (s; doubled per failure, <= 8x)", ge=0.0
        ),
    }
    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS = {
        "error_code": port(NavError, NavError.NONE, "why it failed (NONE on success)"),
    }

    def memory(self, target: Target) -> RegionMemory:
        """The poses of ``target``'s region that failed and are not to be tried again."""
        if not hasattr(self, "_memories"):
            self._memories: dict[tuple[int, int], RegionMemory] = {}
        return self._memories.setdefault(target.key(), RegionMemory())

    def start(self) -> Outcome:
        self._goal: tuple[float, float, float] | None = None
        self._t0 = self.world.now()
        self._budget_s = math.inf
        """Set with the first goal: the progress checker only asks that the robot move, and on a
        wrong map it can drive round for minutes."""
        target: Target = self.inp("target")
        self._mem = self.memory(target)
        self._fails = 0
        """Poses that failed since this start (the retry budget counts them)."""
        self._resume_t = -math.inf
        """Mission time before which the next pose's goal is not sent (the back-off)."""
        self._vp: Viewpoint | None = self.world.faces.viewpoints.get(target.key())
        if self._vp is not None and any(f.viewpoint == self._vp for f in self._mem.failed):
            self._vp = None
        return RUNNING

    def _region_params(self) -> RegionParams:
        return RegionParams(
            standoff_band_m=self.inp("standoff_band_m"),
            max_lateral_m=self.inp("max_lateral_m"),
            max_view_angle_rad=math.radians(self.inp("max_view_angle_deg")),
        )

    def _fail(
        self, target: Target, error: NavError, detail: str = "", noted: bool = False
    ) -> Outcome:
        if not noted:
            self.world.note_nav_failure(target, error)
        return failed(
            error, f"navigation failed: {error.value}" + (f" ({detail})" if detail else "")
        )

    def _choose(self, region: ViewpointRegion, exclude_nominal: bool) -> ViewpointChoice:
        """The region's best pose not ruled out by the face's memory: on the grid when there is
        one, else the next candidate in order (a scripted world without a costmap)."""
        wm = self.world
        tried = self._mem.tried
        if exclude_nominal:
            tried.append(Viewpoint(region.standoff_m))
        near = self._mem.tried_way
        grid = wm.costmap.grid
        if hasattr(grid, "cost_at") and hasattr(grid, "world_to_cell"):
            nav = wm.services.navigator
            # judged as the navigator plans (all its planners) and with its footprint
            planner = getattr(nav, "planner_levels", None)
            if planner is None:
                planner = getattr(getattr(nav, "planner", None), "params", None)
            return choose_viewpoint(
                region,
                grid,
                (wm.perception.pose.x, wm.perception.pose.y),
                planner,
                tried,
                footprint=getattr(nav, "footprint", None),
                exclude_near=near,
            )
        probe = choose_viewpoint_order(region, tried, near)
        if probe is None:
            return ViewpointChoice(None, None, NavError.GOAL_IN_COLLISION)
        return ViewpointChoice(probe, region.pose(probe), NavError.NONE)

    def _exhausted(self, target: Target, region: ViewpointRegion) -> Outcome | None:
        """FAILURE with the last failure's code when every pose of the region failed or is
        ruled out by one that did (None while one is left)."""
        if not self._mem.failed or self._mem.untried(region):
            return None
        n = len(self._mem.failed)
        return self._fail(
            target,
            self._mem.last_error,
            f"viewpoint region exhausted: {n} pose{'s' if n != 1 else ''} failed",
            noted=self._fails > 0,
        )

    def _elapsed_over(self, target: Target) -> Outcome | None:
        elapsed = self.world.now() - self._t0
        if elapsed > self.inp("timeout_s") or elapsed > self._budget_s:
            slow = elapsed <= self.inp("timeout_s")
            err = NavError.OVER_BUDGET if slow else NavError.TIMEOUT
            return self._fail(target, err, f"{elapsed:.0f} s")
        return None

    def step(self) -> Outcome:
        wm = self.world
        target: Target = self.inp("target")
        goal = wm.goal_for(target, _standoff(self))
        if goal is None:
            return self._fail(target, NavError.NO_GOAL, "column left the map")
        invalid = not bool(getattr(goal, "valid", True))
        params = self._region_params()
        if invalid and params.exact:
            return self._fail(target, NavError.GOAL_IN_COLLISION, f"goal {goal.note or 'blocked'}")
        region = ViewpointRegion.of_goal(goal, params)
        if self._vp is None:
            gone = self._exhausted(target, region)
            if gone is not None:
                return gone
            choice = self._choose(region, exclude_nominal=invalid)
            if choice.viewpoint is None:
                return self._fail(target, choice.error, "no pose of the viewpoint region")
            self._use(target, choice.viewpoint)
        assert self._vp is not None
        if wm.now() < self._resume_t:  # backing off after a failed pose: hold still
            wm.services.robot.stop()
            self.feedback_message = (
                f"next pose of the viewpoint region in {self._resume_t - wm.now():.1f} s"
            )
            over = self._elapsed_over(target)
            return over if over is not None else RUNNING
        g = region.pose(self._vp)
        if self._goal is None or (
            math.hypot(g[0] - self._goal[0], g[1] - self._goal[1]) > self.inp("follow_m")
            or abs(wrap_angle(g[2] - self._goal[2])) > 0.05
        ):
            xy_tol = self.inp("xy_tol_m")
            yaw_tol = self.inp("yaw_tol_rad")
            wm.services.navigator.set_goal(
                g,
                xy_tol if xy_tol > 0 else wm.services.params.goal_xy_tol_m,
                yaw_tol if yaw_tol > 0 else wm.services.params.goal_yaw_tol_rad,
            )
            if self._budget_s == math.inf and self.inp("budget_s_per_m") > 0:
                d0 = math.hypot(g[0] - wm.perception.pose.x, g[1] - wm.perception.pose.y)
                self._budget_s = self.inp("budget_base_s") + self.inp("budget_s_per_m") * d0
            self._goal = g
        over = self._elapsed_over(target)
        if over is not None:
            return over
        status = step_navigator(self)
        if status is None:
            return RUNNING
        state = NavState(status.state)
        if state is NavState.SUCCEEDED:
            wm.faces.errors.pop(target.key(), None)
            wm.faces.viewpoints[target.key()] = self._vp
            self._memories.pop(target.key(), None)  # reached: its failures are history
            return SUCCEEDED
        if state is NavState.FAILED:
            err = as_error(status.error)
            if err in REGION_RETRY_ERRORS and not params.exact:
                return self._retry(target, region, err, invalid)
            return self._fail(target, err)
        drive_along(wm, status)
        return RUNNING

    def _retry(
        self, target: Target, region: ViewpointRegion, err: NavError, invalid: bool
    ) -> Outcome:
        """The pose failed with ``err``: remember it, and go on to the best untried pose after
        the back-off, or FAILURE when the retry budget is spent or the region exhausted."""
        wm = self.world
        assert self._vp is not None
        self._mem.note(self._vp, err, wm.now())
        self._fails += 1
        wm.note_nav_failure(target, err)
        wm.services.robot.stop()
        if self._fails >= self.inp("max_tries"):
            return self._fail(
                target, err, f"retry budget spent: {self._fails} poses of the region", noted=True
            )
        gone = self._exhausted(target, region)
        if gone is not None:
            return gone
        choice = self._choose(region, exclude_nominal=invalid)
        if choice.viewpoint is None:
            return self._fail(target, err, "no other pose of the region reachable", noted=True)
        self._use(target, choice.viewpoint)
        self._goal = None  # sent after the back-off
        self._resume_t = wm.now() + self._mem.wait_s(self._fails, self.inp("retry_wait_s"))
        return RUNNING

    def _use(self, target: Target, vp: Viewpoint) -> None:
        """Navigate to ``vp`` from now on (a timeline line when it is not the nominal pose)."""
        self._vp = vp
        if not vp.nominal:
            self.world.event(
                "viewpoint",
                f"C{target.column_id} f{target.face}: stand-off {vp.standoff_m:.2f} m, "
                f"{vp.lateral_m:+.2f} m along the face ({vp.deviation_m:.2f} m from nominal)",
            )

    def cancel(self) -> None:
        """Drop the navigator's goal (also after the leaf finished: a reset leaves no goal)."""
        try:
            self.world.services.navigator.cancel()
        except RuntimeError:  # never set up: no navigator
            pass


def choose_viewpoint_order(
    region: ViewpointRegion, tried: list[Viewpoint], tried_way: list[Viewpoint] | None = None
) -> Viewpoint | None:
    """The first candidate of ``region`` that ``tried`` (failed poses) and ``tried_way``
    (poses whose way there failed: their neighbours too) leave (no costmap to rank by)."""
    cands = [Viewpoint(region.standoff_m)] if region.params.exact else region.candidates()
    left = untried(cands, tried, region.params, tried_way or ())
    return left[0] if left else None


class NavErrorIs(MissionBehaviour):
    """SUCCESS when ``error_code`` (a NavigateTo's output) is one of ``codes``
    (``"DEADLOCK;PROGRESS_TIMEOUT"``: ``NavError`` names), else FAILURE: what a tree branches
    on to pick the recovery that fits the failure (Nav2's ``WouldAControllerRecoveryHelp``)."""

    INPUT_PORTS = {
        "error_code": port(NavError, NavError.NONE, "the code to test (from NavigateTo)"),
        "codes": port(str, None, "NavError names separated by ';'"),
    }
    BT_CATEGORY = "Condition"
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        codes = parse_codes(self.inp("codes"))
        return Status.SUCCESS if as_error(self.inp("error_code")) in codes else Status.FAILURE


class AdvancePhase(enum.Enum):
    """Where AdvanceUntilColumnFound stands."""

    ADVANCE = "advance"
    """Driving straight ahead (at most ``max_distance_m``, not closer to an obstacle)."""
    SEARCH = "search"
    """Turning on the spot to look for columns."""
    CLEAR = "clear"
    """After a search: turning left until the way ahead is clear."""


class AdvanceUntilColumnFound(ActionLeaf):
    """The paper's initialisation: drive straight ahead until the map holds a column. Beyond
    the paper: after ``max_distance_m`` (or an obstacle ahead) look around — turn
    ``search_sweep_deg`` to the left, as far to the right, and back (180: a full circle) — then
    go on; FAILURE after ``max_searches`` searches without a column."""

    INPUT_PORTS = {
        "speed_mps": port(float, 0.15, "forward speed (m/s)", ge=0.0),
        "max_distance_m": port(float, 2.0, "straight distance before a search", ge=0.0),
        "stop_distance_m": port(float, 0.7, "nearest obstacle allowed ahead (depth)", ge=0.0),
        "search_w_radps": port(float, 0.4, "turning speed while searching", gt=0.0),
        "search_sweep_deg": port(
            float, 90.0, "look this far left and right (180: full circle)", ge=0.0, le=180.0
        ),
        "max_searches": port(int, 4, "searches before giving up", ge=1),
        "min_columns": port(int, 1, "columns that end the advance", ge=1),
    }
    BELIEFS = {"perception": READ, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    def start(self) -> Outcome:
        wm = self.world
        self._phase = AdvancePhase.ADVANCE
        self._searches = 0
        self._start = wm.services.robot.get_odometry().pose
        self._targets: list[float] = []
        self._yaw0 = self._start.yaw
        self._turned = 0.0
        self._last_yaw = self._start.yaw
        return RUNNING

    @property
    def phase(self) -> AdvancePhase | None:
        """The current phase (None before the first tick)."""
        return getattr(self, "_phase", None)

    def _begin_search(self, yaw: float) -> None:
        sweep = math.radians(self.inp("search_sweep_deg"))
        self._yaw0, self._last_yaw, self._turned = yaw, yaw, 0.0
        self._full = sweep >= math.pi - 1e-6
        self._targets = [] if self._full else [sweep, -sweep, 0.0]
        self._phase = AdvancePhase.SEARCH
        self.world.event("explore", "searching for columns")

    def step(self) -> Outcome:
        wm = self.world
        if len(wm.columns()) >= self.inp("min_columns"):
            return SUCCEEDED
        odom = wm.services.robot.get_odometry().pose
        clear = depth_clearance_m(wm.perception.frame) > self.inp("stop_distance_m")
        if self._phase is AdvancePhase.ADVANCE:
            travelled = math.hypot(odom.x - self._start.x, odom.y - self._start.y)
            if clear and travelled < self.inp("max_distance_m"):
                wm.services.robot.drive(self.inp("speed_mps"), 0.0)
                return RUNNING
            if self._searches >= self.inp("max_searches"):
                return failed(None, "no column found")
            self._begin_search(odom.yaw)
        w_max = self.inp("search_w_radps")
        if self._phase is AdvancePhase.SEARCH:
            self._turned += abs(wrap_angle(odom.yaw - self._last_yaw))
            self._last_yaw = odom.yaw
            if self._full:
                done = self._turned >= 2.0 * math.pi
                w = w_max
            else:
                err = wrap_angle(self._yaw0 + self._targets[0] - odom.yaw)
                if abs(err) < 0.05:
                    self._targets.pop(0)
                done = not self._targets
                w = 0.0 if done else float(np.clip(2.0 * err, -w_max, w_max))
                if not done and abs(w) < 0.1:
                    w = math.copysign(0.1, err)
            if not done:
                wm.services.robot.drive(0.0, w)
                return RUNNING
            self._searches += 1
            self._phase = AdvancePhase.CLEAR
        # after a search: turn left until the way ahead is clear, then advance again
        if not clear:
            wm.services.robot.drive(0.0, w_max)
            return RUNNING
        self._phase = AdvancePhase.ADVANCE
        self._start = odom
        wm.services.robot.drive(self.inp("speed_mps"), 0.0)
        return RUNNING


class _RecoveryMotion(ActionLeaf):
    """Runs one of navigation's bounded, collision-checked recovery motions."""

    KIND = ""
    INPUT_PORTS: dict = {}
    BELIEFS = {"perception": READ, "costmap": READ, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    def _request(self) -> RecoveryRequest:
        raise NotImplementedError

    def _motion_for(self, request: RecoveryRequest) -> RecoveryMotion:
        """The mission's motion for ``request`` (``MissionServices.recovery_factory``)."""
        factory = self.world.services.recovery_factory
        if factory is None:
            raise RuntimeError("MissionServices.recovery_factory is not set")
        return factory(request)

    def start(self) -> Outcome:
        wm = self.world
        self._motion = self._motion_for(self._request())
        p = wm.perception.pose
        self._motion.start(wm.now(), (p.x, p.y, p.yaw))
        wm.event("recovery", f"{self.KIND.lower()}")
        return RUNNING

    def step(self) -> Outcome:
        wm = self.world
        p = wm.perception.pose
        v, w, raw = self._motion.step(wm.now(), (p.x, p.y, p.yaw), wm.costmap.grid)
        state = NavState(raw)
        if state is NavState.SUCCEEDED:
            return SUCCEEDED
        if state is NavState.FAILED:
            return failed(None)  # the motion's own limits ended it: no code of navigation's
        wm.services.robot.drive(float(v), float(w))
        return RUNNING


class Spin(_RecoveryMotion):
    """Nav2 Spin: turn in place by ``spin_dist`` radians."""

    KIND = "Spin"
    INPUT_PORTS = {"spin_dist": port(float, 1.57, "angle to turn (rad)")}

    def _request(self) -> SpinRequest:
        return SpinRequest(self.inp("spin_dist"))


class BackUp(_RecoveryMotion):
    """Nav2 BackUp: reverse ``backup_dist`` metres at ``backup_speed``."""

    KIND = "BackUp"
    INPUT_PORTS = {
        "backup_dist": port(float, 0.3, "distance (m)", ge=0.0),
        "backup_speed": port(float, 0.05, "speed (m/s)", gt=0.0),
    }

    def _request(self) -> BackUpRequest:
        return BackUpRequest(self.inp("backup_dist"), self.inp("backup_speed"))


TRAIL_SPACING_M = 0.05
"""BackOut's trail: positions at least this far apart."""
TRAIL_LENGTH_M = 5.0
"""BackOut's trail: at most this much of the way the robot came (its ``max_dist`` if longer)."""
TRAIL_JUMP_M = 0.5
"""BackOut's trail ends at a step this long between two frames: a loop closure moved the map
there, and the older positions are in the map frame of before."""


def trail_behind(
    path: Sequence[tuple[float, ...]],
    spacing_m: float = TRAIL_SPACING_M,
    length_m: float = TRAIL_LENGTH_M,
    jump_m: float = TRAIL_JUMP_M,
) -> np.ndarray:
    """(N, 2) map-frame positions the robot passed, oldest first, from Perceive's path ((t, x, y,
    yaw) per frame): walked back from the newest, each at least ``spacing_m`` from the one kept
    after it, over at most ``length_m`` of trail, and not past a jump of ``jump_m``."""
    kept: list[tuple[float, float]] = []
    total = 0.0
    prev: tuple[float, float] | None = None
    for entry in reversed(path):
        x, y = float(entry[1]), float(entry[2])
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        if prev is not None and math.hypot(x - prev[0], y - prev[1]) > jump_m:
            break
        prev = (x, y)
        if kept:
            d = math.hypot(x - kept[-1][0], y - kept[-1][1])
            if d < spacing_m:
                continue
            if total + d > length_m:
                break
            total += d
        kept.append((x, y))
    return np.array(kept[::-1], dtype=float).reshape(-1, 2)


_BACKOUT_REASONS = {
    "no_room_to_turn": "no room to turn around within {max_dist:g} m",
    "collision_ahead": "the footprint would touch an obstacle on the way back",
    "timeout": "out of time",
}


class BackOut(_RecoveryMotion):
    """Back out of a dead end the way the robot came until it can turn in place
    (``navigation.recovery.BackOut``), where Nav2's straight BackUp is too short or drives into
    the side of a bent pocket. The trail is Perceive's map-frame path (``trail_behind``); the
    footprint and the limits are those of the mission's recovery factory
    (``navigation.recovery.RecoveryMotions``: the robot model's polygon, the navigator's limits). FAILURE, with the reason in the feedback, without a grid or a trail, or
    when the motion gives up (no room to turn within ``max_dist``, an obstacle, time)."""

    KIND = "BackOut"
    INPUT_PORTS = {
        "max_dist": port(float, 2.0, "longest back-out before giving up (m)", gt=0.0),
        "speed": port(float, 0.08, "reverse speed (m/s)", gt=0.0),
    }

    def start(self) -> Outcome:
        wm = self.world
        self._travelled_m = 0.0
        if not isinstance(wm.costmap.grid, OccupancyGrid):
            return failed(None, "back-out: no occupancy grid to check the way back against")
        length = max(TRAIL_LENGTH_M, float(self.inp("max_dist")))
        trail = trail_behind(wm.perception.path, length_m=length)
        if len(trail) < 2:
            return failed(None, "back-out: no trail to follow (no positions recorded behind)")
        request = BackOutRequest(trail, self.inp("max_dist"), self.inp("speed"))
        self._motion = self._motion_for(request)
        p = wm.perception.pose
        self._xy = (p.x, p.y)
        self._motion.start(wm.now(), (p.x, p.y, p.yaw))
        wm.event("recovery", "backout")
        return RUNNING

    def step(self) -> Outcome:
        wm = self.world
        grid = wm.costmap.grid
        if not isinstance(grid, OccupancyGrid):
            return failed(None, "back-out: the occupancy grid is gone")
        p = wm.perception.pose
        self._travelled_m += math.hypot(p.x - self._xy[0], p.y - self._xy[1])
        self._xy = (p.x, p.y)
        v, w, raw = self._motion.step(wm.now(), (p.x, p.y, p.yaw), grid)
        state = NavState(raw)
        if state is NavState.SUCCEEDED:
            return Outcome.succeeded(f"backed out {self._travelled_m:.2f} m: room to turn")
        if state is NavState.FAILED:
            reason = self._motion.reason
            why = _BACKOUT_REASONS.get(reason, reason).format(max_dist=self.inp("max_dist"))
            return failed(None, f"back-out failed after {self._travelled_m:.2f} m: {why}")
        wm.services.robot.drive(float(v), float(w))
        return RUNNING


class Wait(_RecoveryMotion):
    """Nav2 Wait: stand still for ``wait_duration`` seconds (mission time)."""

    KIND = "Wait"
    INPUT_PORTS = {"wait_duration": port(float, 5.0, "duration (s)", ge=0.0)}

    def _request(self) -> WaitRequest:
        return WaitRequest(self.inp("wait_duration"))


class ClearCostmap(MissionBehaviour):
    """Nav2's ClearCostmap recovery on a map-built grid: map points within ``radius_m`` of the
    robot (and ``goal_radius_m`` of the navigation goal) leave the occupancy grid until the
    camera observes them again; column boxes stay. Stray points of a drifting SLAM that wall a
    goal in are never observed again, real obstacles are as soon as they are in view, so follow
    it with a full Spin (see ``trees/recoveries.xml``). SUCCESS at once, with the grid rebuilt."""

    INPUT_PORTS = {
        "radius_m": port(float, 3.0, "cleared radius around the robot (m)", ge=0.0),
        "goal_radius_m": port(float, 1.5, "cleared radius around the navigation goal (m)", ge=0.0),
    }
    BELIEFS = {"perception": READ, "costmap": WRITE, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        wm = self.world
        t = wm.now()
        wm.costmap.memory.clears.append(
            (t, wm.perception.pose.x, wm.perception.pose.y, float(self.inp("radius_m")))
        )
        goal = getattr(wm.services.navigator, "goal", None)
        if goal is not None and self.inp("goal_radius_m") > 0:
            wm.costmap.memory.clears.append(
                (t, float(goal[0]), float(goal[1]), self.inp("goal_radius_m"))
            )
        del wm.costmap.memory.clears[
            :-64
        ]  # the oldest clears matter least: their points were re-seen
        wm.rebuild_grid(t)
        wm.event("recovery", "clear costmap")
        return Status.SUCCESS
