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
