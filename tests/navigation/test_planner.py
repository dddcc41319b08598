"""navigation.planner: cost-aware shortest paths on the grid, caching, smoothing, blocking."""

import math
from dataclasses import replace

import numpy as np
import pytest

from mapping.grid import INSCRIBED_COST, GridParams, build_grid
from navigation.planner import GlobalPlanner, PlannerParams, cost_from, path_blocked, plan_path

FREE_P = GridParams(assume_free=True)


def _length(path):
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def test_open_floor_path_is_the_straight_line():
    g = build_grid(None, [], FREE_P, 0.1, (0, 0, 6, 4))
    path = plan_path(g, (0.5, 0.5), (5.5, 3.5))
    np.testing.assert_allclose(path[0], [0.5, 0.5])
    np.testing.assert_allclose(path[-1], [5.5, 3.5])
    assert _length(path) == np.float64(_length(path))
    assert abs(_length(path) - math.hypot(5.0, 3.0)) < 1e-6  # smoothing pulls it straight
    assert np.hypot(*np.diff(path, axis=0).T).max() <= 0.05 + 1e-9


def test_path_goes_around_a_wall_and_keeps_clear_of_it():
    wall = [((3.0, 1.5), (0.2, 3.0), 0.0)]  # wall from y = 0 to 3, gap above y = 3
    g = build_grid(None, wall, FREE_P, 0.1, (0, 0, 6, 5))
    path = plan_path(g, (1.0, 1.0), (5.0, 1.0))
    assert path is not None
    assert (g.cost_at(path) < INSCRIBED_COST).all()
    # it must pass above the wall's end (y = 3) at x = 3, and is far shorter than a detour
    near_wall = path[np.abs(path[:, 0] - 3.0) < 0.05]
    assert near_wall[:, 1].min() > 3.0 + 0.1
    lower = 2 * math.hypot(2.0, 2.1)
    assert lower <= _length(path) <= lower + 1.5


def test_cost_weight_pushes_the_path_off_obstacles():
    # two walls leave a 0.8 m gap at y = 1.6 .. 2.4
    cols = [((3.0, 0.8), (0.4, 1.6), 0.0), ((3.0, 3.2), (0.4, 1.6), 0.0)]
    g = build_grid(None, cols, FREE_P, 0.1, (0, 0, 6, 4))
    path = plan_path(g, (1.0, 2.0), (5.0, 2.0), PlannerParams(cost_weight=3.0))
    at = path[np.argmin(np.abs(path[:, 0] - 3.0))]
    assert abs(at[1] - 2.0) < 0.1  # through the middle of the 0.8 m gap between the columns


def test_no_path_into_an_enclosed_area():
    ring = [
        ((3.0, 3.0), (2.2, 0.2), 0.0),
        ((3.0, 1.0), (2.2, 0.2), 0.0),
        ((2.0, 2.0), (0.2, 2.2), 0.0),
        ((4.0, 2.0), (0.2, 2.2), 0.0),
    ]
    g = build_grid(None, ring, FREE_P, 0.1, (0, 0, 6, 4))
    assert plan_path(g, (0.5, 0.5), (3.0, 2.0)) is None
    assert plan_path(g, (0.5, 0.5), (50.0, 2.0)) is None  # goal off the grid


def test_cost_to_go_is_reused_for_new_starts_on_the_same_grid():
    g = build_grid(None, [((3.0, 2.0), (1.0, 1.0), 0.0)], FREE_P, 0.1, (0, 0, 6, 4))
    planner = GlobalPlanner()
    a = planner.plan(g, (0.5, 2.0), (5.5, 2.0))
    b = planner.plan(g, (1.5, 1.0), (5.5, 2.0))
    assert a is not None and b is not None and planner.searches == 1
    g2 = build_grid(None, [], FREE_P, 0.1, (0, 0, 6, 4))
    planner.plan(g2, (1.5, 1.0), (5.5, 2.0))
    assert planner.searches == 2
    ctg = planner.cost_to_go()
    # the cost-to-go at the goal's planning cell is zero, and grows away from it
    gi, gj = int(2.0 / 0.1), int(5.5 / 0.1)
    assert ctg[gi, gj] == 0.0 and ctg[gi, gj - 10] > ctg[gi, gj - 5] > 0


def test_start_inside_inflation_still_plans_out():
    g = build_grid(None, [((1.0, 1.0), (0.4, 0.4), 0.0)], FREE_P, 0.1, (0, 0, 4, 4))
    start = (1.0, 1.27)  # 7 cm from the box: inside the inscribed radius
    assert not g.is_free(start)
    assert plan_path(g, start, (3.5, 3.5)) is not None


def test_path_blocked_detects_a_new_obstacle():
    g = build_grid(None, [], FREE_P, 0.1, (0, 0, 6, 4))
    path = plan_path(g, (0.5, 2.0), (5.5, 2.0))
    assert not path_blocked(g, path)
    g2 = build_grid(None, [((3.0, 2.0), (0.3, 0.3), 0.0)], FREE_P, 0.1, (0, 0, 6, 4))
    assert path_blocked(g2, path)
    assert not path_blocked(g2, path, from_index=len(path) - 5)


def test_string_pulling_keeps_the_clearance_the_search_kept():
    # a column skewed 20 deg against the grid, the robot 0.25 m off a face: the plain-cost
    # shortcut round the corner passed cells 0.175 m from it, inside the 0.18 m the search
    # (and the DWA) keeps, where the robot then stood refusing every arc
    yaw = math.radians(20.0)
    c, s = math.cos(yaw), math.sin(yaw)
    g = build_grid(None, [((0.0, 0.0), (0.972, 0.972), yaw)], FREE_P, 0.15, (-3, -3, 3, 3))
    start = (c * 0.3 - s * 0.736, s * 0.3 + c * 0.736)
    goal = (c * 0.936, s * 0.936)
    path = GlobalPlanner(PlannerParams(min_clearance_m=0.18)).plan(g, start, goal)
    assert path is not None
    assert g.clearance_at(path[1:]).min() >= 0.18


def test_a_gap_that_pooling_closes_is_planned_at_full_resolution():
    # a Waffle Pi (0.15 m radius, 0.18 m with the DWA's margin) and a gap of 0.54 m between two
    # long crates (0.50 m on the 5 cm grid, which grows each by up to a cell), the only way
    # from x = 0.5 to x = 3.5: the cells it may use (0.18 m from both sides) are the two rows
    # at the gap's middle, 0.225 m from both; each 0.10 m planning cell there also holds a row
    # 0.175 m from one side, so max pooling closes the gap
    crates = [((2.0, 1.42), (1.0, 2.3), 0.0), ((2.0, -1.42), (1.0, 2.3), 0.0)]
    g = build_grid(None, crates, FREE_P, 0.15, (0, -2.5, 4, 2.5))
    start, goal = (0.5, 0.0), (3.5, 0.0)
    pooled_only = PlannerParams(min_clearance_m=0.18, fine_fallback=False)
    assert GlobalPlanner(pooled_only).plan(g, start, goal) is None
    planner = GlobalPlanner(PlannerParams(min_clearance_m=0.18))
    path = planner.plan(g, start, goal)
    assert path is not None
    inside = np.abs(path[:, 0] - 2.0) <= 0.5
    assert np.abs(path[inside, 1]).max() <= 0.05 + 1e-9  # through the middle rows
    assert float(g.clearance_at(path).min()) == pytest.approx(0.225)
    assert _length(path) == pytest.approx(3.0, abs=0.05)
    # 8 cm narrower (the middle rows 0.175 m from each side): no path at any resolution
    narrow = [((2.0, 1.38), (1.0, 2.3), 0.0), ((2.0, -1.38), (1.0, 2.3), 0.0)]
    g2 = build_grid(None, narrow, FREE_P, 0.15, (0, -2.5, 4, 2.5))
    assert planner.plan(g2, start, goal) is None


def test_a_start_inside_the_clearance_band_plans_out_through_an_escape_zone():
    # a Waffle Pi (0.15 m radius) whose side touches a crate: its axis 0.155 m from the crate's
    # face (y = 0.42), 0.125 m on the 5 cm grid, inside the inscribed radius; the planner keeps
    # 0.23 m (radius, the DWA's margin and the slack). Every cell round the start is nearer
    # than that, so only the start cell itself could be left: no path to anywhere, from where
    # no recovery that stays put gets the robot out (on gen:103 a Waffle Pi stood touching a
    # post for 200 s, every goal no_path)
    crate = ((1.0, 0.62), (1.2, 0.4), 0.0)
    g = build_grid(None, [crate], FREE_P, 0.15, (-1.0, -2.0, 4.0, 2.0))
    start, goal = (1.0, 0.265), (3.0, -0.3)
    assert float(g.clearance_at(np.array(start))) == pytest.approx(0.125)
    for ds in (2, 1):
        params = PlannerParams(min_clearance_m=0.23, downsample=ds)
        assert GlobalPlanner(params).plan(g, start, goal) is None
        assert GlobalPlanner(replace(params, escape_m=0.0)).plan(g, start, goal, True) is None
        path = GlobalPlanner(params).plan(g, start, goal, escape=True)
        assert path is not None and np.allclose(path[-1], goal)
        # out of the band first (away from the crate), then at the full clearance
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        clear = g.clearance_at(path)
        assert (clear[s > 0.3] >= 0.23 - 1e-6).all()
        assert path[s <= 0.15, 1].max() <= start[1] + 1e-9  # not towards the crate
    # the viewpoint search sees the same way out; a start in the open needs no zone
    params = PlannerParams(min_clearance_m=0.23)
    assert np.isfinite(cost_from(g, start, params)[0]).sum() == 1
    assert np.isfinite(cost_from(g, start, params, escape=True)[0]).sum() > 1000
    assert GlobalPlanner(params).plan(g, goal, start, escape=True) is None
    assert not np.isfinite(cost_from(g, goal, params, escape=True)[0]).any()
