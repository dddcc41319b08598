"""Property tests (hypothesis) for the planners: the global planner never plans through an
occupied or lethal cell and finds a path whenever one exists; DWA keeps to the kinematic limits
and the dynamic window and never drives into lethal cells; recoveries are bounded and BackUp
never backs into an obstacle."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mapping.grid import INSCRIBED_COST, LETHAL_COST, GridParams, OccupancyGrid, build_grid
from navigation import BackUp, DwaPlanner, GlobalPlanner, KinematicLimits, Spin, Wait, plan_path
from navigation.errors import NavState
from navigation.planner import PlannerParams
from navigation.testing import UnicycleSim

RES = 0.05
FREE_P = GridParams(resolution_m=RES, assume_free=True)
PROPS = settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


@st.composite
def grids(draw: st.DrawFn) -> OccupancyGrid:
    """A small grid (1-3 m a side) with random boxes and random single occupied cells."""
    w_m = draw(st.integers(20, 60)) * RES
    h_m = draw(st.integers(20, 60)) * RES
    boxes = []
    for _ in range(draw(st.integers(0, 5))):
        cx, cy = draw(st.floats(0, w_m)), draw(st.floats(0, h_m))
        sx, sy = draw(st.floats(0.02, 1.2)), draw(st.floats(0.02, 1.2))
        boxes.append(((cx, cy), (sx, sy), draw(st.floats(-math.pi, math.pi))))
    for _ in range(draw(st.integers(0, 30))):  # single cells: a tiny box at a cell centre
        j, i = draw(st.integers(0, int(w_m / RES) - 1)), draw(st.integers(0, int(h_m / RES) - 1))
        boxes.append((((j + 0.5) * RES, (i + 0.5) * RES), (0.001, 0.001), 0.0))
    radius = draw(st.sampled_from([0.0, 0.05, 0.1, 0.14]))
    return build_grid(None, boxes, FREE_P, radius, (0.0, 0.0, w_m, h_m))


def _points(grid: OccupancyGrid, ij_pick: int, free: bool) -> np.ndarray:
    """World xy of a random point inside the ``ij_pick``-th free (or any) cell."""
    cells = np.argwhere(grid.cost < INSCRIBED_COST) if free else np.argwhere(grid.cost >= 0)
    if len(cells) == 0:
        return np.array([np.nan, np.nan])
    i, j = cells[ij_pick % len(cells)]
    return grid.origin_xy + (np.array([j, i]) + 0.5) * grid.resolution_m


def _dense(path: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` metres (or closer) along each segment of a polyline."""
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(math.ceil(np.hypot(*(b - a)) / step)), 1)
        f = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + (b - a) * f)
    return np.concatenate(out)


def _bfs_reachable(passable: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> bool:
    """8-connected breadth-first search over passable cells (the start may be impassable:
    leaving a cell is always allowed, entering needs a passable one; a diagonal step needs
    both cells beside it passable)."""
    h, w = passable.shape
    seen = np.zeros_like(passable, dtype=bool)
    seen[s] = True
    queue = deque([s])
    while queue:
        i, j = queue.popleft()
        if (i, j) == g:
            return True
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                ni, nj = i + di, j + dj
                if not (0 <= ni < h and 0 <= nj < w) or seen[ni, nj] or not passable[ni, nj]:
                    continue
                if di and dj and not (passable[ni, j] and passable[i, nj]):
                    continue  # no squeezing diagonally past a blocked cell's corner
                if True:
                    seen[ni, nj] = True
                    queue.append((ni, nj))
    return False


# ---------------------------------------------------------------------------------------------
# global planner


@PROPS
@given(
    grid=grids(), a=st.integers(0, 10**6), b=st.integers(0, 10**6), ds=st.sampled_from([1, 2, 3])
)
def test_plan_never_crosses_a_blocked_cell_and_joins_start_to_goal(
    grid: OccupancyGrid, a: int, b: int, ds: int
) -> None:
    start, goal = _points(grid, a, True), _points(grid, b, True)
    assume(np.isfinite(start).all() and np.isfinite(goal).all())
    start = start + (np.array([a % 7, b % 5]) - 3) * 0.005  # anywhere inside the cell
    goal = goal + (np.array([b % 7, a % 5]) - 3) * 0.005
    path = plan_path(grid, start, goal, PlannerParams(downsample=ds))
    if path is None:
        if ds == 1:  # at full resolution a path exists exactly when BFS finds one
            s, g = tuple(grid.world_to_cell(start)), tuple(grid.world_to_cell(goal))
            assert not _bfs_reachable(grid.cost < INSCRIBED_COST, s, g)
        return
    assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 2
    assert np.isfinite(path).all()
    np.testing.assert_allclose(path[0], start, atol=1e-9)
    np.testing.assert_allclose(path[-1], goal, atol=1e-9)
    dense = _dense(path, RES / 8)
    costs = grid.cost_at(dense)
    assert (costs < INSCRIBED_COST).all(), (
        f"path crosses a cell of cost {costs.max()} at {dense[np.argmax(costs)]}"
    )


@PROPS
@given(grid=grids(), a=st.integers(0, 10**6), b=st.integers(0, 10**6))
def test_plan_finds_a_path_whenever_bfs_does(grid: OccupancyGrid, a: int, b: int) -> None:
    start, goal = _points(grid, a, True), _points(grid, b, True)
    assume(np.isfinite(start).all() and np.isfinite(goal).all())
    planner = GlobalPlanner(PlannerParams(downsample=1))
    path = planner.plan(grid, start, goal)
    s, g = tuple(grid.world_to_cell(start)), tuple(grid.world_to_cell(goal))
    assert (path is not None) == _bfs_reachable(grid.cost < INSCRIBED_COST, s, g)
    again = planner.plan(grid, start, goal)  # the cached cost-to-go gives the same answer
    assert (again is None) == (path is None)
    if path is not None and again is not None:
        np.testing.assert_allclose(again, path)


@PROPS
@given(grid=grids(), a=st.integers(0, 10**6), b=st.integers(0, 10**6))
def test_plan_from_inside_the_inflation_never_enters_a_lethal_cell(
    grid: OccupancyGrid, a: int, b: int
) -> None:
    """A start in an inscribed (but not lethal) cell may leave it; it never enters lethal ones."""
    inscribed = np.argwhere(grid.cost == INSCRIBED_COST)
    assume(len(inscribed) > 0)
    i, j = inscribed[a % len(inscribed)]
    start = grid.origin_xy + (np.array([j, i]) + 0.5) * RES
    goal = _points(grid, b, True)
    assume(np.isfinite(goal).all())
    path = plan_path(grid, start, goal, PlannerParams(downsample=1))
    if path is None:
        return
    costs = grid.cost_at(_dense(path, RES / 8))
    assert (costs < LETHAL_COST).all()
    first_free = int(np.argmax(costs < INSCRIBED_COST))
    assert (costs[first_free:] < INSCRIBED_COST).all(), "path re-enters the inflation"


@pytest.mark.parametrize("goal", [(-1.0, 0.5), (0.5, 9.0), (np.nan, 0.5)])
def test_goal_off_the_grid_or_not_a_number_has_no_path(goal: tuple[float, float]) -> None:
    grid = build_grid(None, [], FREE_P, 0.1, (0.0, 0.0, 2.0, 2.0))
    assert plan_path(grid, (0.5, 0.5), goal) is None
    assert plan_path(grid, goal, (0.5, 0.5)) is None


# ---------------------------------------------------------------------------------------------
# DWA

LIMITS = KinematicLimits()


def _arc(pose: np.ndarray, v: float, w: float, t_end: float, dt: float = 0.005) -> np.ndarray:
    """(N, 2) positions of a constant (v, w) arc, integrated finely."""
    n = int(round(t_end / dt))
    t = np.arange(n + 1) * dt
    th = pose[2] + w * t
    if abs(w) < 1e-9:
        return np.stack(
            [pose[0] + v * t * math.cos(pose[2]), pose[1] + v * t * math.sin(pose[2])], 1
        )
    x = pose[0] + v / w * (np.sin(th) - math.sin(pose[2]))
    y = pose[1] - v / w * (np.cos(th) - math.cos(pose[2]))
    return np.stack([x, y], 1)


@PROPS
@given(
    grid=grids(),
    a=st.integers(0, 10**6),
    b=st.integers(0, 10**6),
    yaw=st.floats(-math.pi, math.pi),
    v0=st.floats(-0.1, 0.4),
    w0=st.floats(-4.0, 4.0),
)
def test_dwa_respects_limits_window_and_never_drives_into_lethal_cells(
    grid: OccupancyGrid, a: int, b: int, yaw: float, v0: float, w0: float
) -> None:
    assume(grid.robot_radius_m > 0)
    lim = KinematicLimits(radius_m=grid.robot_radius_m)
    dwa = DwaPlanner(lim)
    p = dwa.params
    start = _points(grid, a, False)
    goal = _points(grid, b, True)
    assume(np.isfinite(goal).all())
    pose = np.array([start[0], start[1], yaw])
    path = np.stack([pose[:2], goal])
    r = dwa.plan((pose[0], pose[1], yaw), (v0, w0), path, (goal[0], goal[1], 0.0), grid)
    # kinematic limits
    assert lim.min_v - 1e-9 <= r.v <= lim.max_v + 1e-9
    assert abs(r.w) <= lim.max_w + 1e-9
    dv, dw = lim.acc_v * p.control_period_s, lim.acc_w * p.control_period_s
    can_stop = abs(v0 - 0.0) <= dv and lim.min_v <= 0.0
    if can_stop:  # stopping is always safe, so there is always an admissible choice
        assert r.valid
    if not r.valid:  # every rollout collides: the documented answer is a stop command
        assert (r.v, r.w) == (0.0, 0.0)
        return
    # dynamic window: reachable within one control period (or braking as hard as allowed)
    v_ref = min(max(v0, lim.min_v - dv), lim.max_v + dv)
    w_ref = min(max(w0, -lim.max_w - dw), lim.max_w + dw)
    assert abs(r.v - v_ref) <= dv + 1e-9
    assert abs(r.w - w_ref) <= dw + 1e-9
    here = int(grid.cost_at(pose[:2]))
    xy = _arc(pose, r.v, r.w, p.sim_time_s)
    costs = grid.cost_at(xy)
    if here < LETHAL_COST:
        assert (costs < LETHAL_COST).all(), f"rollout ({r.v}, {r.w}) enters a lethal cell"
    clear0 = float(grid.clearance_at(pose[:2]))
    need = lim.radius_m + p.safety_margin_m
    goal_clear = float(grid.clearance_at(goal))
    if clear0 >= need and goal_clear >= need and r.v > 0:
        # far enough out: the whole arc keeps the footprint off obstacles (one cell of slack
        # for the grid's discretisation between rollout samples)
        assert grid.clearance_at(xy).min() >= lim.radius_m - RES


# ---------------------------------------------------------------------------------------------
# recoveries


def _run(
    recovery: Spin | BackUp | Wait, sim: UnicycleSim, grid: OccupancyGrid
) -> tuple[str, float]:
    """Step a recovery at 10 Hz until it ends or 200 s pass; (state, time taken). A recovery
    allowed less than 190 s must have ended by then."""
    recovery.start(sim.t, (sim.pose[0], sim.pose[1], sim.pose[2]))
    t0 = sim.t
    state = NavState.RUNNING
    for _ in range(2000):
        v, w, state = recovery.step(sim.t, (sim.pose[0], sim.pose[1], sim.pose[2]), grid)
        if state is not NavState.RUNNING:
            break
        assert abs(v) <= sim.limits.max_v + 1e-9 and abs(w) <= sim.limits.max_w + 1e-9
        sim.step(v, w, 0.1, substeps=2)
    took = sim.t - t0
    if recovery.time_allowance_s < 190.0:
        assert state in (NavState.SUCCEEDED, NavState.FAILED), (
            "recovery outlived its time allowance"
        )
        assert took <= recovery.time_allowance_s + 0.2
    return state, took


_ANY = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-12, -1e300, 1e300, 5.0, -5.0]),
)


@PROPS
@given(angle=_ANY, max_w=_ANY, allowance=st.none() | _ANY, tol=_ANY, yaw=st.floats(-4, 4))
def test_spin_is_bounded_for_any_input(
    angle: float, max_w: float, allowance: float | None, tol: float, yaw: float
) -> None:
    grid = build_grid(None, [], FREE_P, 0.1, (0.0, 0.0, 2.0, 2.0))
    try:
        spin = Spin(angle, LIMITS, max_w=max_w, time_allowance_s=allowance, tolerance_rad=tol)
    except ValueError:
        return  # refusing a nonsensical request up front is bounded too
    sim = UnicycleSim(LIMITS, np.array([1.0, 1.0, yaw]))
    state, took = _run(spin, sim, grid)
    assert math.isfinite(spin.time_allowance_s) and took <= spin.time_allowance_s + 0.2


@PROPS
@given(distance=_ANY, speed=_ANY, allowance=st.none() | _ANY, ahead=_ANY)
def test_backup_is_bounded_for_any_input(
    distance: float, speed: float, allowance: float | None, ahead: float
) -> None:
    grid = build_grid(None, [], FREE_P, 0.1, (0.0, 0.0, 2.0, 2.0))
    try:
        backup = BackUp(distance, speed, LIMITS, allowance, ahead)
    except ValueError:
        return
    sim = UnicycleSim(LIMITS, np.array([1.0, 1.0, 0.0]))
    state, took = _run(backup, sim, grid)
    assert math.isfinite(backup.time_allowance_s) and took <= backup.time_allowance_s + 0.2


@PROPS
@given(duration=_ANY)
def test_wait_is_bounded_for_any_input(duration: float) -> None:
    grid = build_grid(None, [], FREE_P, 0.1, (0.0, 0.0, 2.0, 2.0))
    try:
        wait = Wait(duration, LIMITS)
    except ValueError:
        return
    sim = UnicycleSim(LIMITS, np.array([1.0, 1.0, 0.0]))
    state, took = _run(wait, sim, grid)
    assert state is NavState.SUCCEEDED or duration >= 190.0
    assert took <= max(duration, 0.0) + 0.2


@PROPS
@given(
    grid=grids(),
    a=st.integers(0, 10**6),
    yaw=st.floats(-math.pi, math.pi),
    distance=st.floats(0.0, 1.5),
    speed=st.floats(0.01, 0.22),
)
def test_backup_never_drives_into_an_occupied_cell(
    grid: OccupancyGrid, a: int, yaw: float, distance: float, speed: float
) -> None:
    assume(grid.robot_radius_m > 0)
    lim = KinematicLimits(radius_m=grid.robot_radius_m)
    start = _points(grid, a, True)
    assume(np.isfinite(start).all())
    sim = UnicycleSim(lim, np.array([start[0], start[1], yaw]))  # no sim obstacles: only the grid
    backup = BackUp(distance, speed, lim)
    backup.start(sim.t, (sim.pose[0], sim.pose[1], sim.pose[2]))
    clear0 = float(grid.clearance_at(start))
    trail = [sim.pose[:2].copy()]
    for _ in range(1000):
        v, w, state = backup.step(sim.t, (sim.pose[0], sim.pose[1], sim.pose[2]), grid)
        assert v <= 0.0 and w == 0.0
        sim.step(v, w, 0.1, substeps=10)
        trail.append(sim.pose[:2].copy())
        if state is not NavState.RUNNING:
            break
    for _ in range(5):  # coast to a stop after the last command
        sim.step(0.0, 0.0, 0.1, substeps=10)
        trail.append(sim.pose[:2].copy())
    xy = _dense(np.asarray(trail), RES / 8)
    bad = grid.cost_at(xy) >= LETHAL_COST
    assert not bad.any(), (
        f"backed from {start} (clearance {clear0:.3f}) into an occupied cell at "
        f"{xy[np.argmax(bad)]}, state {state}, reason {backup.reason!r}, trail {trail[-3:]}"
    )
    clear = grid.clearance_at(xy)
    # from a cell clear of the footprint it stays clear; from a tight spot it gets no closer
    assert clear.min() >= min(clear0, lim.radius_m) - RES


def test_non_finite_and_huge_points_read_as_off_the_grid() -> None:
    grid = build_grid(None, [], FREE_P, 0.1, (0.0, 0.0, 2.0, 2.0))
    pts = np.array([[np.nan, 1.0], [1e300, 1.0], [-np.inf, 1.0], [1.0, np.inf], [1.0, 1.0]])
    with np.errstate(all="raise"):
        costs = grid.cost_at(pts)
        clear = grid.clearance_at(pts)
    assert costs.tolist() == [LETHAL_COST] * 4 + [0]
    assert clear[:4].tolist() == [0.0] * 4 and clear[4] > 0.5
