"""navigation.tour: travel times and the open-tour solver, on hand-checked cases."""

import itertools
import math

import numpy as np
import pytest

from navigation.tour import (
    EXACT_MAX_GOALS,
    distance_costs,
    leg_costs,
    plan_tour,
    solve_tour,
    tour_cost,
)


def test_leg_costs_hand_computed():
    # start at the origin facing +x; goal 0 at (1, 0) facing +y; goal 1 at (1, 1) facing +y
    G = np.array([[1.0, 0.0, math.pi / 2], [1.0, 1.0, math.pi / 2]])
    C = leg_costs([0.0, 0.0, 0.0], G, v_max=0.5, w_max=1.0)
    assert C.shape == (3, 3)
    # start -> goal 0: no turn toward it, 1 m at 0.5 m/s, then a quarter turn
    assert C[0, 1] == pytest.approx(2.0 + math.pi / 2)
    # goal 0 -> goal 1: already facing it, 1 m, no turn at the end
    assert C[1, 2] == pytest.approx(2.0)
    # goal 1 -> goal 0: half a turn to face it, 1 m, half a turn back to +y
    assert C[2, 1] == pytest.approx(2.0 + 2 * math.pi)
    # start -> goal 1: 45 deg toward it, sqrt(2) m, 45 deg to +y
    assert C[0, 2] == pytest.approx(math.sqrt(2) / 0.5 + math.pi / 2)
    assert np.allclose(np.diag(C), 0.0)


def test_leg_costs_same_place_is_the_turn_alone_and_inf_rate_drops_turns():
    G = np.array([[0.0, 0.0, math.pi]])
    C = leg_costs([0.0, 0.0, 0.0], G, v_max=0.2, w_max=2.0)
    assert C[0, 1] == pytest.approx(math.pi / 2.0)
    G2 = np.array([[3.0, 4.0, 1.0]])
    C2 = leg_costs([0.0, 0.0, 0.0], G2, v_max=0.5, w_max=math.inf)
    assert C2[0, 1] == pytest.approx(10.0)
    with pytest.raises(ValueError, match="must be > 0"):
        leg_costs([0.0, 0.0, 0.0], G2, v_max=0.0, w_max=1.0)


def test_solve_tour_on_a_line_and_trivial_sizes():
    pts = np.array([[3.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    C = distance_costs((0.0, 0.0), pts)
    assert solve_tour(C) == [1, 2, 0]
    assert tour_cost(C, [1, 2, 0]) == pytest.approx(3.0)
    assert solve_tour(distance_costs((0.0, 0.0), np.zeros((0, 2)))) == []
    assert solve_tour(distance_costs((0.0, 0.0), np.array([[5.0, 5.0]]))) == [0]
    with pytest.raises(ValueError, match=r"\(n\+1, n\+1\)"):
        solve_tour(np.zeros((2, 3)))


def test_local_search_beyond_the_exact_size_finds_the_line_order():
    # ten points on a line, shuffled: the only optimal open tour from the left walks along it
    xs = [5, 1, 8, 3, 9, 0, 2, 7, 4, 6]
    assert len(xs) > EXACT_MAX_GOALS
    line = np.array([[float(x), 0.0] for x in xs])
    C = distance_costs((-1.0, 0.0), line)
    order = solve_tour(C)
    assert [xs[i] for i in order] == sorted(xs)
    assert tour_cost(C, order) == pytest.approx(10.0)


def test_local_search_beats_nearest_neighbour_where_it_is_greedy():
    # nearest neighbour from the origin zig-zags 1, 3, -2, -4 and then crosses to 10..15
    # (1 + 2 + 5 + 2 + 14 + 5 = 29 m); the optimum clears the left end first (2 + 2 + 19 = 23 m)
    right = [[10.0 + i, 0.0] for i in range(6)]
    pts = np.array([[1.0, 0.0], [-2.0, 0.0], [3.0, 0.0], [-4.0, 0.0], *right])
    C = distance_costs((0.0, 0.0), pts)
    order = solve_tour(C)
    assert tour_cost(C, order) == pytest.approx(23.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_for_small_sets_equals_the_brute_force(seed):
    rng = np.random.default_rng(seed)
    G = np.column_stack([rng.uniform(-5, 5, (6, 2)), rng.uniform(-math.pi, math.pi, 6)])
    C = leg_costs([0.0, 0.0, 0.0], G, 0.22, 2.84)
    best = min(tour_cost(C, p) for p in itertools.permutations(range(6)))
    assert tour_cost(C, solve_tour(C)) == pytest.approx(best)


def test_plan_tour_two_goals_and_determinism():
    G = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, math.pi / 2]])
    tour = plan_tour([0.0, 0.0, 0.0], G, v_max=0.5, w_max=1.0)
    # drive 1 m along x, turn 90 deg, drive 1 m: 2 / 0.5 + (pi/2) / 1
    assert tour.order == [0, 1]
    assert tour.time_s == pytest.approx(4.0 + math.pi / 2)
    assert tour.distance_m == pytest.approx(2.0)
    rng = np.random.default_rng(7)
    many = np.column_stack([rng.uniform(-8, 8, (20, 2)), rng.uniform(-math.pi, math.pi, 20)])
    a = plan_tour([0.0, 0.0, 0.0], many, 0.22, 2.84)
    b = plan_tour([0.0, 0.0, 0.0], many.copy(), 0.22, 2.84)
    assert a == b and sorted(a.order) == list(range(20))
    assert plan_tour([0.0, 0.0, 0.0], np.zeros((0, 3)), 0.22, 2.84).order == []
