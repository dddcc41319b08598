"""The order to visit goals in: one open-tour solver for the mission and for the kinematic bound.

The mission's target choice (``behaviors.targets.SelectTarget``, ``order="tour"``) and the
evaluation's kinematic lower bound (``executive.evaluation.tables.kinematic_lower_bound``) both
order face goals with ``solve_tour`` on the same travel times (``leg_costs``): a straight leg at
the top speed, a turn on the spot toward the leg and a turn to the goal's heading at the top yaw
rate. The mission calls it with the limits it actually drives at, the bound with the robot's.

Exact (every permutation) up to ``EXACT_MAX_GOALS`` goals; beyond, nearest neighbour on the travel
time, improved by 2-opt reversals and or-opt moves (a run of 1 to 3 goals moved elsewhere) until no
move helps. Deterministic: ties go to the lower index. On the paper's <= 48 goals the local search
lands on or near the optimum, so a bound built on it is a tight estimate, not a certified one.

Pure: numpy only; seconds, metres and radians.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from core.geometry import wrap_angle

EXACT_MAX_GOALS = 7
"""Up to this many goals every order is tried (7! = 5040 tours)."""


@dataclass(frozen=True)
class Tour:
    """An open tour from the start through every goal."""

    order: list[int]
    """Goal indices in visiting order."""
    time_s: float
    """Sum of the legs' costs (seconds when the costs are ``leg_costs``)."""
    distance_m: float
    """Length of the straight legs, start to last goal."""


def leg_costs(
    start: Sequence[float], goals_xyyaw: np.ndarray, v_max: float, w_max: float
) -> np.ndarray:
    """(n+1, n+1) seconds from node a to node b (node 0 = start (x, y, yaw), node i+1 = goal i):
    turn toward b, drive straight at ``v_max`` (m/s), turn to b's heading at ``w_max`` (rad/s).
    The robot leaves every goal at that goal's heading, so a tour's time is the sum of its legs.
    ``w_max`` = inf leaves the turns out (distance over ``v_max`` alone)."""
    if not v_max > 0 or not w_max > 0:
        raise ValueError(f"leg_costs: v_max and w_max must be > 0, got {v_max}, {w_max}")
    P = np.vstack(
        [np.asarray(start[:3], dtype=float), np.asarray(goals_xyyaw, dtype=float).reshape(-1, 3)]
    )
    dx = P[None, :, 0] - P[:, None, 0]
    dy = P[None, :, 1] - P[:, None, 1]
    dist = np.hypot(dx, dy)
    if np.isinf(w_max):
        return dist / v_max
    heading = np.arctan2(dy, dx)
    yaw_a, yaw_b = P[:, None, 2], P[None, :, 2]
    turns = np.where(
        dist > 1e-9,
        np.abs(wrap_angle(heading - yaw_a)) + np.abs(wrap_angle(yaw_b - heading)),
        np.abs(wrap_angle(yaw_b - yaw_a)),
    )
    return dist / v_max + turns / w_max


def distance_costs(start_xy: Sequence[float], points_xy: np.ndarray) -> np.ndarray:
    """(n+1, n+1) straight distances (m) between the start (node 0) and the points (nodes 1..n)."""
    P = np.vstack(
        [np.asarray(start_xy[:2], dtype=float), np.asarray(points_xy, dtype=float).reshape(-1, 2)]
    )
    return np.hypot(P[None, :, 0] - P[:, None, 0], P[None, :, 1] - P[:, None, 1])


def tour_cost(costs: np.ndarray, order: Sequence[int]) -> float:
    """Cost of visiting the goals in ``order`` from the start (node 0) on ``costs``."""
    C = np.asarray(costs, dtype=float)
    prev, total = 0, 0.0
    for i in order:
        total += float(C[prev, int(i) + 1])
        prev = int(i) + 1
    return total


def _neighbours(order: list[int]) -> Iterable[list[int]]:
    """2-opt reversals, then or-opt moves (a run of 1 to 3 goals moved elsewhere)."""
    n = len(order)
    for i in range(n - 1):
        for k in range(i + 1, n):
            yield order[:i] + order[i : k + 1][::-1] + order[k + 1 :]
    for length in (1, 2, 3):
        for i in range(n - length + 1):
            run, rest = order[i : i + length], order[:i] + order[i + length :]
            for j in range(len(rest) + 1):
                if j != i:
                    yield rest[:j] + run + rest[j:]


def solve_tour(costs: np.ndarray, max_passes: int = 50) -> list[int]:
    """Goal indices (0..n-1) in the order of the cheapest open tour from node 0 on ``costs``
    ((n+1, n+1), node i+1 = goal i): exact up to ``EXACT_MAX_GOALS`` goals, else nearest
    neighbour improved by 2-opt and or-opt for at most ``max_passes`` passes."""
    C = np.asarray(costs, dtype=float)
    n = C.shape[0] - 1
    if C.ndim != 2 or C.shape != (n + 1, n + 1) or n < 0:
        raise ValueError(f"solve_tour: costs must be (n+1, n+1), got {C.shape}")
    if n <= 1:
        return list(range(n))
    rows = C.tolist()  # plain floats: the local search adds them up many times

    def cost(order: Sequence[int]) -> float:
        prev, total = 0, 0.0
        for i in order:
            total += rows[prev][i + 1]
            prev = i + 1
        return total

    if n <= EXACT_MAX_GOALS:
        return list(min(itertools.permutations(range(n)), key=cost))
    left, order, cur = list(range(n)), [], 0
    while left:
        nxt = min(left, key=lambda k: (rows[cur][k + 1], k))
        order.append(nxt)
        left.remove(nxt)
        cur = nxt + 1
    best = cost(order)
    for _ in range(max_passes):
        improved = False
        for cand in _neighbours(order):
            t = cost(cand)
            if t < best - 1e-9:
                order, best, improved = cand, t, True
        if not improved:
            break
    return order


def plan_tour(start: Sequence[float], goals_xyyaw: np.ndarray, v_max: float, w_max: float) -> Tour:
    """The fastest open tour from ``start`` (x, y, yaw) through ``goals_xyyaw`` (N, 3) at
    ``v_max`` (m/s) and ``w_max`` (rad/s), obstacles ignored (see the module docstring)."""
    G = np.asarray(goals_xyyaw, dtype=float).reshape(-1, 3)
    if len(G) == 0:
        return Tour([], 0.0, 0.0)
    C = leg_costs(start, G, v_max, w_max)
    order = solve_tour(C)
    pts = np.vstack([np.asarray(start[:2], dtype=float), G[order, :2]])
    distance = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return Tour([int(i) for i in order], tour_cost(C, order), distance)
