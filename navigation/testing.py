"""A kinematic unicycle world of box obstacles, for closed-loop tests and benchmarks.

The robot is a disc that follows (v, w) commands through first-order acceleration limits; a step
that would overlap an obstacle is refused (the robot stays put) and counted as a collision.
Faults for the deadlock tests: ``stall`` windows in which the wheels slip (commands do nothing)
and obstacles that appear at a given time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mapping.grid import GridParams, OccupancyGrid, build_grid
from navigation.errors import NavError, NavState
from navigation.limits import KinematicLimits
from navigation.navigator import NavStatus


@dataclass(frozen=True)
class BoxObstacle:
    """An oriented rectangle on the floor."""

    center_xy: tuple[float, float]
    size: tuple[float, float]
    yaw_rad: float = 0.0
    appears_at_s: float = 0.0
    """The obstacle exists from this time on (a person stepping in, a dropped crate)."""

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Signed distance from points (..., 2) to the rectangle (negative inside)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        d = np.asarray(xy, dtype=float) - np.asarray(self.center_xy)
        u = c * d[..., 0] + s * d[..., 1]
        v = -s * d[..., 0] + c * d[..., 1]
        qx, qy = np.abs(u) - 0.5 * self.size[0], np.abs(v) - 0.5 * self.size[1]
        outside = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0))
        return outside + np.minimum(np.maximum(qx, qy), 0.0)

    def as_box(self) -> tuple[tuple[float, float], tuple[float, float], float]:
        return (self.center_xy, self.size, self.yaw_rad)


@dataclass
class UnicycleSim:
    """Disc robot on a plane with box obstacles."""

    limits: KinematicLimits
    pose: np.ndarray
    obstacles: list[BoxObstacle] = field(default_factory=list)
    stalls: list[tuple[float, float]] = field(default_factory=list)
    """(t_start, t_end) windows during which the wheels slip."""
    t: float = 0.0
    v: float = 0.0
    w: float = 0.0
    collisions: int = 0

    def active(self, t: float | None = None) -> list[BoxObstacle]:
        now = self.t if t is None else t
        return [o for o in self.obstacles if o.appears_at_s <= now]

    def clearance(self, xy: np.ndarray) -> float:
        obs = self.active()
        if not obs:
            return math.inf
        return float(min(o.distance(xy) for o in obs)) - self.limits.radius_m

    def step(self, v_cmd: float, w_cmd: float, dt: float, substeps: int = 5) -> None:
        lim = self.limits
        v_cmd = float(np.clip(v_cmd, -lim.max_v, lim.max_v))
        w_cmd = float(np.clip(w_cmd, -lim.max_w, lim.max_w))
        h = dt / substeps
        stalled = any(a <= self.t < b for a, b in self.stalls)
        hit = False
        for _ in range(substeps):
            self.v += float(np.clip(v_cmd - self.v, -lim.acc_v * h, lim.acc_v * h))
            self.w += float(np.clip(w_cmd - self.w, -lim.acc_w * h, lim.acc_w * h))
            if stalled:
                continue
            x, y, th = self.pose
            nxt = np.array(
                [x + self.v * math.cos(th) * h, y + self.v * math.sin(th) * h, th + self.w * h]
            )
            if self.clearance(nxt[:2]) < 0.0 and self.clearance(nxt[:2]) < self.clearance(
                self.pose[:2]
            ):
                hit = True
                self.v = 0.0
                nxt[:2] = self.pose[:2]
            self.pose = nxt
        if stalled:
            self.v = self.w = 0.0
        self.collisions += int(hit)
        self.t += dt

    def velocity(self) -> tuple[float, float]:
        stalled = any(a <= self.t < b for a, b in self.stalls)
        return (0.0, 0.0) if stalled else (self.v, self.w)

    def grid(
        self,
        params: GridParams | None = None,
        bounds: tuple[float, float, float, float] | None = None,
    ) -> OccupancyGrid:
        """Grid of the obstacles present now (true geometry, everything else known free)."""
        p = params or GridParams(assume_free=True)
        return build_grid(
            None, [o.as_box() for o in self.active()], p, self.limits.radius_m, bounds
        )


@dataclass(frozen=True)
class Scene:
    """A closed-loop test scene: obstacles, start and goal poses, grid bounds, time limit."""

    obstacles: tuple[BoxObstacle, ...]
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    bounds: tuple[float, float, float, float]
    t_max_s: float


def standard_scenes() -> dict[str, Scene]:
    """The issue's scenes: a narrow passage between columns, a goal behind a column, a goal 15 m
    away (the paper's far-goal deadlock case) and an obstacle that appears on the path."""
    passage = (  # two 1 m columns 0.5 m apart (0.3 m wider than the Burger), walls beside them
        BoxObstacle((2.0, 0.75), (1.0, 1.0)),
        BoxObstacle((2.0, -0.75), (1.0, 1.0)),
        BoxObstacle((2.0, 3.0), (1.0, 3.0)),
        BoxObstacle((2.0, -3.0), (1.0, 3.0)),
    )
    far = tuple(BoxObstacle((float(x), 1.2 * (-1) ** x), (1.0, 1.0)) for x in range(2, 15, 3))
    return {
        "narrow_passage": Scene(
            passage, (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), (-1.5, -4.5, 6, 4.5), 60
        ),
        # 0.6 m beyond the column's far (+x) face, facing back at it: the camera faces the face
        "goal_behind_column": Scene(
            (BoxObstacle((2.5, 0.0), (1.0, 1.0)),),
            (0, 0, 0),
            (3.6, 0, math.pi),
            (-1.5, -3, 6, 3),
            60,
        ),
        "goal_15m": Scene(far, (0.0, 0.0, 0.0), (15.0, 0.0, math.pi / 2), (-1.5, -4, 17, 4), 150),
        # a crate drops onto the straight line 4 s in; the path must be replanned around it
        "obstacle_appears": Scene(
            (BoxObstacle((3.0, 0.0), (0.6, 0.6), appears_at_s=4.0),),
            (0.0, 0.0, 0.0),
            (5.0, 0.0, 0.0),
            (-1.5, -3, 7, 3),
            60,
        ),
    }


@dataclass(frozen=True)
class DeadEnd:
    """A bent dead end too narrow for a Waffle Pi to turn in (it fits, 0.31 m wide, but a
    turn in place sweeps a circle of 0.257 m radius): solid ground round a corridor
    ``2 x half_width_m`` wide that leaves the open floor (x < 0) along +x to ``elbow_xy``,
    bends by ``bend_rad`` and runs ``leg_m`` more to a closed end. The recovery tests back
    out of it (``navigation.recovery.BackOut``, the mission leaf ``behaviors.motion.BackOut``)."""

    grid: OccupancyGrid
    elbow_xy: np.ndarray
    bend_rad: float
    """Heading of the bent leg (rad)."""
    half_width_m: float
    leg_m: float

    @property
    def leg_dir(self) -> np.ndarray:
        """(2,) unit direction of the bent leg."""
        return np.array([math.cos(self.bend_rad), math.sin(self.bend_rad)])

    def point(self, into_leg_m: float) -> np.ndarray:
        """(2,) the centre line ``into_leg_m`` metres into the bent leg."""
        return self.elbow_xy + into_leg_m * self.leg_dir

    def centre_line(self, spacing_m: float, into_leg_m: float) -> np.ndarray:
        """(M, 2) the centre line the robot drives in by, ``spacing_m`` apart: from (-1, 0) on
        the open floor to the elbow, then along the bent leg to (short of) ``into_leg_m``."""
        straight = np.arange(-1.0, float(self.elbow_xy[0]), spacing_m)
        leg = np.arange(0.0, into_leg_m, spacing_m)
        return np.vstack(
            [
                np.column_stack([straight, np.zeros(len(straight))]),
                self.point(0.0) + leg[:, None] * self.leg_dir,
            ]
        )


def bent_dead_end(
    bend_deg: float,
    half_width_m: float = 0.24,
    elbow_x_m: float = 1.2,
    leg_m: float = 1.0,
    robot_radius_m: float = 0.15,
) -> DeadEnd:
    """The ``DeadEnd`` bent by ``bend_deg`` (0: straight), its solid ground sampled as obstacle
    points every 2 cm on a 5 cm grid inflated by ``robot_radius_m``, bounds (-2, -2)-(3.5, 3)."""
    a = math.radians(bend_deg)
    d2 = np.array([math.cos(a), math.sin(a)])
    elbow = np.array([elbow_x_m, 0.0])
    X, Y = np.meshgrid(np.arange(-0.5, 3.0, 0.02), np.arange(-1.5, 2.0, 0.02))
    p = np.stack([X.ravel(), Y.ravel()], axis=1)
    leg1 = (p[:, 0] <= elbow[0]) & (np.abs(p[:, 1]) <= half_width_m)
    rel = p - elbow
    along, across = rel @ d2, rel @ np.array([-d2[1], d2[0]])
    leg2 = (along >= -half_width_m) & (along <= leg_m) & (np.abs(across) <= half_width_m)
    solid = p[~(leg1 | leg2 | (p[:, 0] < 0.0))]
    pts = np.column_stack([solid, np.full(len(solid), 0.5)])
    grid = build_grid(pts, [], GridParams(assume_free=True), robot_radius_m, (-2.0, -2.0, 3.5, 3.0))
    return DeadEnd(grid, elbow, a, half_width_m, leg_m)


@dataclass
class RunResult:
    """Outcome of a closed-loop run."""

    status: NavStatus
    t: float
    pose: np.ndarray
    collisions: int
    failures: list[tuple[float, NavError]]
    """(time, error) of every failure the navigator reported (recovered from or not)."""
    cycle_s: list[float]


def yaw_error(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def drive(
    sim: UnicycleSim,
    nav: object,
    goal: tuple[float, float, float],
    t_max: float,
    bounds: tuple[float, float, float, float],
    dt: float = 0.1,
    xy_tol: float = 0.1,
    yaw_tol: float = math.radians(5.0),
    on_failure: Callable[[UnicycleSim, object, NavStatus], bool] | None = None,
    grid_params: GridParams | None = None,
    clock: Callable[[], float] | None = None,
) -> RunResult:
    """Run ``nav`` (a Navigator) on ``sim`` until success, unrecovered failure or ``t_max``.

    ``on_failure(sim, nav, status)`` may run a recovery and return True to retry the goal.
    The grid is rebuilt from the true obstacles every tick (as a mapping pipeline would).
    """
    import time

    tick = clock or time.perf_counter
    nav.set_goal(goal, xy_tol, yaw_tol)  # type: ignore[attr-defined]
    failures: list[tuple[float, NavError]] = []
    cycles: list[float] = []
    seen = -1
    grid = sim.grid(grid_params, bounds)
    status = NavStatus(NavState.RUNNING, NavError.NONE, 0.0, 0.0, None)
    while sim.t < t_max:
        n_active = len(sim.active())
        if n_active != seen:
            grid, seen = sim.grid(grid_params, bounds), n_active
        pose = (float(sim.pose[0]), float(sim.pose[1]), float(sim.pose[2]))
        t0 = tick()
        status = nav.update(sim.t, pose, sim.velocity(), grid)  # type: ignore[attr-defined]
        cycles.append(tick() - t0)
        if status.state is NavState.SUCCEEDED:
            break
        if status.state is NavState.FAILED:
            failures.append((sim.t, status.error))
            if on_failure is None or not on_failure(sim, nav, status):
                break
            nav.set_goal(goal, xy_tol, yaw_tol)  # type: ignore[attr-defined]
            continue
        sim.step(status.v, status.w, dt)
    return RunResult(status, sim.t, sim.pose.copy(), sim.collisions, failures, cycles)


def run_recovery(
    sim: UnicycleSim, recovery: object, grid: OccupancyGrid, dt: float = 0.1
) -> NavState:
    """Run a Spin/BackUp/Wait on ``sim`` to completion; returns its final state."""
    recovery.start(sim.t, tuple(sim.pose))  # type: ignore[attr-defined]
    state = NavState.RUNNING
    for _ in range(10_000):
        v, w, raw = recovery.step(sim.t, tuple(sim.pose), grid)  # type: ignore[attr-defined]
        state = NavState(raw)
        if state is not NavState.RUNNING:
            break
        sim.step(v, w, dt)
    return state


def standard_recovery(
    sequence: Sequence[Callable[[KinematicLimits], object]] | None = None,
) -> Callable[[UnicycleSim, object, NavStatus], bool]:
    """An on_failure hook that plays TurtleBot3's Nav2 recovery (back up, spin, wait) per failure,
    then retries; gives up after the sequence is exhausted or on ``GOAL_IN_COLLISION``."""
    from navigation.recovery import BackUp, Spin, Wait

    seq = list(
        sequence
        or [
            lambda lim: BackUp(0.15, 0.05, lim),
            lambda lim: Spin(math.pi / 2, lim),
            lambda lim: Wait(3.0, lim),
            lambda lim: BackUp(0.15, 0.05, lim),
            lambda lim: Spin(-math.pi / 2, lim),
            lambda lim: Wait(5.0, lim),
        ]
    )

    def hook(sim: UnicycleSim, nav: object, status: NavStatus) -> bool:
        if status.error is NavError.GOAL_IN_COLLISION and not any(
            o.appears_at_s > sim.t for o in sim.obstacles
        ):
            return False
        if not seq:
            return False
        rec = seq.pop(0)(sim.limits)
        run_recovery(sim, rec, sim.grid())
        return True

    return hook
