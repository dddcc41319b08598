"""navigation.dwa: dynamic window, rollouts, critics and collision rejection."""

import math

import numpy as np
import pytest

from mapping.grid import GridParams, build_grid
from navigation.dwa import DwaParams, DwaPlanner
from navigation.limits import KinematicLimits

LIM = KinematicLimits()
FREE_P = GridParams(assume_free=True)


def test_dynamic_window_follows_acceleration_limits():
    dwa = DwaPlanner(LIM)
    vs, ws = dwa.window((0.1, 1.0))
    # one 0.1 s period: v +- 0.25 m/s clipped to [0, 0.22], w +- 0.32 rad/s
    assert (len(vs), len(ws)) == (20, 40)
    assert vs[0] == pytest.approx(0.0) and vs[-1] == pytest.approx(0.22)
    assert ws[0] == pytest.approx(0.68) and ws[-1] == pytest.approx(1.32)
    _, ws0 = dwa.window((0.0, 0.0))
    assert 0.0 in ws0  # straight ahead is always offered
    _, wsmax = dwa.window((0.0, 2.84))
    assert wsmax[-1] == pytest.approx(2.84)


def test_rollouts_are_exact_arcs():
    dwa = DwaPlanner(LIM, DwaParams(sim_time_s=1.5, sim_step_s=0.5))
    v, w, traj = dwa.rollouts((1.0, 2.0, 0.0), np.array([0.2]), np.array([0.0, math.pi / 3]))
    np.testing.assert_allclose(traj[0, -1], [1.3, 2.0, 0.0], atol=1e-12)  # 0.2 m/s for 1.5 s
    # quarter... pi/3 rad/s for 1.5 s = pi/2 turn on a radius 0.2 / (pi/3) = 0.191 m
    r = 0.2 / (math.pi / 3)
    np.testing.assert_allclose(traj[1, -1], [1.0 + r, 2.0 + r, math.pi / 2], atol=1e-12)


def test_open_floor_drives_along_the_path():
    g = build_grid(None, [], FREE_P, 0.1, (-1, -2, 6, 2))
    path = np.stack([np.linspace(0, 5, 101), np.zeros(101)], 1)
    dwa = DwaPlanner(LIM)
    v, w = dwa.step((0.0, 0.0, 0.0), (0.2, 0.0), path, (5.0, 0.0, 0.0), g)
    assert v == pytest.approx(0.22) and abs(w) < 0.02


def test_never_picks_a_colliding_rollout_and_reports_when_all_collide():
    wall = [((0.45, 0.0), (0.2, 2.0), 0.0)]  # wall face at x = 0.35: 0.25 m from the robot edge
    g = build_grid(None, wall, FREE_P, 0.1, (-1, -2, 2, 2))
    path = np.stack([np.linspace(0, 1.5, 31), np.zeros(31)], 1)
    dwa = DwaPlanner(LIM)
    r = dwa.plan((0.0, 0.0, 0.0), (0.22, 0.0), path, (1.5, 0.0, 0.0), g)
    assert r.valid
    assert (g.clearance_at(r.rollout) >= LIM.radius_m + DwaParams().safety_margin_m).all()
    # boxed in closer than the radius on all sides: it may only turn in place
    cage = [
        ((0.0, 0.12), (1.0, 0.02), 0.0),
        ((0.0, -0.12), (1.0, 0.02), 0.0),
        ((0.12, 0.0), (0.02, 1.0), 0.0),
        ((-0.12, 0.0), (0.02, 1.0), 0.0),
    ]
    gc = build_grid(None, cage, FREE_P, 0.1, (-1, -1, 1, 1))
    dwa2 = DwaPlanner(LIM)
    r2 = dwa2.plan((0.0, 0.0, 0.0), (0.1, 0.0), path, (1.5, 0.0, 0.0), gc)
    assert r2.v == 0.0  # only turning in place is admissible


def test_turns_towards_a_path_that_bends_left():
    g = build_grid(None, [], FREE_P, 0.1, (-1, -1, 3, 3))
    path = np.stack([np.zeros(41), np.linspace(0, 2, 41)], 1)  # straight up +y
    dwa = DwaPlanner(LIM)
    _, w = dwa.step((0.0, 0.0, 0.0), (0.0, 0.0), path, (0.0, 2.0, math.pi / 2), g)
    assert w > 0.2


def test_oscillation_critic_penalises_an_immediate_turn_flip():
    g = build_grid(None, [], FREE_P, 0.1, (-1, -1, 3, 3))
    dwa = DwaPlanner(LIM)
    path_left = np.stack([np.zeros(41), np.linspace(0, 2, 41)], 1)
    path_right = np.stack([np.zeros(41), np.linspace(0, -2, 41)], 1)
    _, w1 = dwa.step((0.0, 0.0, 0.0), (0.0, 0.3), path_left, (0.0, 2.0, 0.0), g)
    assert w1 > 0
    # the same spot, the path now bends right, within the window a flip is possible but penalised
    scores_free = DwaPlanner(LIM).plan((0.0, 0.0, 0.0), (0.0, 0.0), path_right, (0.0, -2.0, 0.0), g)
    r = dwa.plan((0.0, 0.0, 0.0), (0.0, 0.0), path_right, (0.0, -2.0, 0.0), g)
    assert scores_free.w < 0
    assert r.cost >= scores_free.cost


def test_lethal_distance_is_exact_to_the_cell_square():
    g = build_grid(np.array([[0.52, 0.52, 0.3]]), [], FREE_P, 0.1, (0, 0, 1, 1))
    # one occupied cell, [0.5, 0.55]^2; distances to its square
    d = g.lethal_distance_at(np.array([[0.56, 0.525], [0.57, 0.57], [0.525, 0.525], [0.8, 0.8]]))
    np.testing.assert_allclose(d[:3], [0.01, math.hypot(0.02, 0.02), 0.0], atol=1e-9)
    assert d[3] == pytest.approx(g.resolution_m)  # nothing within a cell: capped


def _arc_xy(pose, v, w, t_end, dt=0.001):
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    th = pose[2] + w * t
    if abs(w) < 1e-9:
        return np.stack(
            [pose[0] + v * t * math.cos(pose[2]), pose[1] + v * t * math.sin(pose[2])], 1
        )
    return np.stack(
        [
            pose[0] + v / w * (np.sin(th) - math.sin(pose[2])),
            pose[1] - v / w * (np.cos(th) - math.cos(pose[2])),
        ],
        1,
    )


def test_escaping_from_inside_the_margin_never_cuts_an_obstacle_corner():
    # hypothesis found this: a robot 2.5 cm below a wall (inside its safety margin) picked an
    # escape arc whose 0.1 s samples all missed a lone occupied cell while the arc between two
    # of them clipped that cell's corner
    wall = [[x, 0.87, 0.3] for x in np.arange(0.01, 1.0, 0.05)]
    g = build_grid(np.array(wall + [[0.02, 0.62, 0.3]]), [], FREE_P, 0.14, (0, 0, 2.25, 1.65))
    dwa = DwaPlanner(KinematicLimits(radius_m=0.14))
    entered = []
    for x0 in (0.025, 0.03, 0.04):
        for yaw in np.linspace(-2.4, -1.6, 9):
            for w0 in (0.0, 0.5, 1.0):
                dwa.reset()
                pose, goal = (x0, 0.825, float(yaw)), (0.575, 0.225, 0.0)
                r = dwa.plan(pose, (0.0, w0), np.array([pose[:2], goal[:2]]), goal, g)
                xy = _arc_xy(pose, r.v, r.w, dwa.params.sim_time_s)
                if (g.cost_at(xy) >= 254).any():
                    entered.append((x0, round(float(yaw), 2), w0, r.v, r.w))
    assert entered == []


WAFFLE_LIM = KinematicLimits(max_v=0.26, max_w=1.0, radius_m=0.15)


def test_the_waffle_pis_polygon_keeps_its_back_out_of_a_wall_the_circle_misses():
    # a wall 0.26 m behind the wheel axis: outside the 0.15 m circle plus margin, inside the
    # 0.257 m the Waffle Pi's back corners sweep. The path leads off to the left, so the
    # circle-only planner swings round on the spot or on a tight arc, back corner into the wall
    from navigation.footprint import Footprint, footprint_collides

    wall = [((-0.36, 0.0), (0.2, 2.0), 0.0)]  # face at x = -0.26
    g = build_grid(None, wall, FREE_P, 0.15, (-1, -1.5, 1.5, 1.5))
    path = np.stack([np.zeros(31), np.linspace(0.0, 1.5, 31)], 1)
    goal = (0.0, 1.5, math.pi / 2)
    fp = Footprint.waffle_pi()

    def swept(r):
        d = DwaPlanner(WAFFLE_LIM)
        _, _, traj = d.rollouts((0.0, 0.0, 0.0), np.array([r.v]), np.array([r.w]))
        return bool(footprint_collides(g, traj[0], fp).any())

    circle = DwaPlanner(WAFFLE_LIM).plan((0.0, 0.0, 0.0), (0.0, 0.0), path, goal, g)
    assert circle.valid and swept(circle)  # what happened on generated worlds
    polygon = DwaPlanner(WAFFLE_LIM, footprint=fp).plan((0.0, 0.0, 0.0), (0.0, 0.0), path, goal, g)
    assert polygon.valid and not swept(polygon)


def test_a_polygon_already_touching_leaves_the_check_to_the_circle():
    from navigation.footprint import Footprint

    # a stray occupied cell under the back of the robot: the robot must still be able to move
    g = build_grid(np.array([[-0.19, 0.0, 0.3]]), [], FREE_P, 0.15, (-1, -1, 2, 1))
    path = np.stack([np.linspace(0, 1.5, 31), np.zeros(31)], 1)
    dwa = DwaPlanner(WAFFLE_LIM, footprint=Footprint.waffle_pi())
    r = dwa.plan((0.0, 0.0, 0.0), (0.1, 0.0), path, (1.5, 0.0, 0.0), g)
    assert r.valid and r.v > 0.0


def _straight(x1: float) -> np.ndarray:
    n = int(round(x1 / 0.05)) + 1
    return np.stack([np.linspace(0.0, x1, n), np.zeros(n)], 1)


def test_near_the_goal_an_arriving_rollout_keeps_the_top_speed():
    """0.25 m before the goal DWB's end-point critic picks the rollout that ends on it at
    v ~ 0.25 / 1.5 s; scored by arrival, the robot keeps 0.22 m/s (the navigator stops it in
    the arrival circle)."""
    g = build_grid(None, [], FREE_P, 0.1, (-1, -2, 2, 2))
    path, goal = _straight(0.25), (0.25, 0.0, 0.0)
    base = DwaPlanner(LIM, DwaParams(arrival_time=False))
    r0 = base.plan((0.0, 0.0, 0.0), (0.22, 0.0), path, goal, g, arrive_radius_m=0.04)
    assert r0.v < 0.2  # the creep this replaces
    r = DwaPlanner(LIM).plan((0.0, 0.0, 0.0), (0.22, 0.0), path, goal, g, arrive_radius_m=0.04)
    assert r.v == pytest.approx(0.22) and abs(r.w) < 0.05
    # without an arrival radius the new planner scores the end point, as DWB does
    r_off = DwaPlanner(LIM).plan((0.0, 0.0, 0.0), (0.22, 0.0), path, goal, g)
    assert r_off.v == pytest.approx(r0.v)


def test_an_arriving_rollout_passes_through_the_arrival_circle_of_an_offset_goal():
    g = build_grid(None, [], FREE_P, 0.1, (-1, -2, 2, 2))
    goal = (0.3, 0.08, 0.0)
    path = np.stack([np.linspace(0, 0.3, 7), np.linspace(0, 0.08, 7)], 1)
    dwa = DwaPlanner(LIM)
    r = dwa.plan((0.0, 0.0, 0.0), (0.2, 0.0), path, goal, g, arrive_radius_m=0.04)
    closest = np.hypot(*(r.rollout - np.array(goal[:2])).T).min()
    assert r.v > 0.15 and r.w > 0.0 and closest <= 0.04 + 0.011  # within a sample's spacing


def test_arrival_time_and_pose_are_the_closest_approach():
    from navigation.dwa import _arrival

    dwa = DwaPlanner(LIM, DwaParams(sim_time_s=1.0, sim_step_s=0.5))
    v, w, traj = dwa.rollouts((0.0, 0.0, 0.0), np.array([0.2, 0.05]), np.array([0.0]))
    t, end, arrived = _arrival(np.zeros(3), traj, np.array([0.15, 0.01]), 0.02, 0.5)
    # 0.2 m/s passes (0.15, 0) at 0.75 s, between its samples; 0.05 m/s ends 0.1 m short
    assert arrived.tolist() == [True, False]
    assert t[0] == pytest.approx(0.75) and t[1] == pytest.approx(1.0)
    np.testing.assert_allclose(end[0], [0.15, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(end[1], traj[1, -1], atol=1e-12)


def test_a_speed_cap_limits_the_window():
    dwa = DwaPlanner(LIM)
    vs, _ = dwa.window((0.2, 0.0), max_v=0.1)
    assert vs.max() == pytest.approx(0.1) and vs.min() == pytest.approx(0.0)
    vs, _ = dwa.window((0.2, 0.0), max_v=5.0)  # never above the robot's own limit
    assert vs.max() == pytest.approx(0.22)
