"""Tests for executive.evaluation.tables: Table 5 on hand-made captures, hand-computed geometry."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from executive.evaluation.tables import (
    Goal,
    box_surface_distance,
    cloud_stats,
    column_counts,
    kinematic_lower_bound,
    reached_goals,
    sorted_rates,
    table5,
    tour_time,
    trajectory_errors,
)

# two 1-m columns: C0 at the origin, C1 at x = 10; goals 1 m from the centre on each face
GOALS = [
    Goal(0, 0, 1.0, 0.0, math.pi),
    Goal(0, 1, 0.0, 1.0, -math.pi / 2),
    Goal(0, 2, -1.0, 0.0, 0.0),
    Goal(0, 3, 0.0, -1.0, math.pi / 2),
    Goal(1, 0, 11.0, 0.0, math.pi),
    Goal(1, 1, 10.0, 1.0, -math.pi / 2),
    Goal(1, 2, 9.0, 0.0, 0.0),
    Goal(1, 3, 10.0, -1.0, math.pi / 2),
]


def _cap(x: float, y: float, yaw: float = 0.0, world: bool = True) -> dict:
    return {"image": "x.png", "column": 7, "face": 0, "pose_world": [x, y, yaw] if world else None}


ATTEMPT_A = [
    _cap(1.1, 0.0),  # C0 f0 at 0.10 m: low and high
    _cap(1.0, 0.0),  # the same goal again: counts once
    _cap(0.0, 1.3),  # C0 f1 at 0.30 m: high only
    _cap(-1.0, 0.2),  # C0 f2 at 0.20 m: both
    _cap(0.0, -1.0, world=False),  # no true pose (robot): ignored
    _cap(10.0, -1.45),  # C1 f3 at 0.45 m: high only
    _cap(11.0, 0.0),  # C1 f0 exactly: both
]
ATTEMPT_B = [
    _cap(0.0, -1.0),  # C0 f3: both
    _cap(9.4, 0.0),  # C1 f2 at 0.40 m: high only
    _cap(10.0, 1.25),  # C1 f1 at exactly 0.25 m: both (inclusive)
    _cap(10.0, -1.0),  # C1 f3: both
    _cap(5.0, 0.0),  # far from every goal
]


def test_reached_goals_by_true_position_only():
    assert reached_goals(ATTEMPT_A, GOALS, 0.25) == {(0, 0), (0, 2), (1, 0)}
    assert reached_goals(ATTEMPT_A, GOALS, 0.50) == {(0, 0), (0, 1), (0, 2), (1, 0), (1, 3)}
    assert reached_goals(ATTEMPT_B, GOALS, 0.25) == {(0, 3), (1, 1), (1, 3)}
    assert reached_goals([], GOALS, 0.5) == set()


def test_yaw_tolerance_is_optional_and_filters():
    caps = [_cap(1.0, 0.0, yaw=0.0), _cap(-1.0, 0.0, yaw=0.05)]
    assert reached_goals(caps, GOALS, 0.25, yaw_tol_rad=0.1) == {(0, 2)}


def test_table5_hand_computed_rates():
    # counts (attempts x columns): low A=[2, 1] B=[1, 2]; high A=[3, 2] B=[1, 3]
    t = table5([ATTEMPT_A, ATTEMPT_B], GOALS, n_columns=2, tolerances_m=(0.25, 0.50))
    assert t["counts"]["low"] == [[2, 1], [1, 2]]
    assert t["counts"]["high"] == [[3, 2], [1, 3]]
    # low: C0 (2+1)/2/4 = 0.375, C1 (1+2)/2/4 = 0.375; high: C0 (3+1)/8 = 0.5, C1 (2+3)/8 = 0.625
    assert t["low"] == [0.375, 0.375]
    assert t["high"] == [0.625, 0.5]  # sorted best to worst: "1 column" = 62.5 %
    assert t["tolerances_m"] == [0.25, 0.5]


def test_sorted_rates_of_a_column_never_seen():
    counts = np.array([column_counts({(0, 0), (0, 1), (2, 3)}, 3)])
    assert counts.tolist() == [[2, 0, 1]]
    assert sorted_rates(counts) == [0.5, 0.25, 0.0]


def test_box_surface_distance_hand_values():
    pts = np.array([[2.0, 0, 0], [0, 0, 0], [0.5, 0, 0], [2.0, 2.0, 0], [0, 0, 1.0]])
    d = box_surface_distance(pts, np.zeros(3), np.ones(3), 0.0)
    np.testing.assert_allclose(d, [1.0, 1.0, 0.5, math.sqrt(2), 0.0])
    c = math.cos(math.pi / 4)
    rotated = box_surface_distance(
        np.array([[2 * c, 2 * c, 0.0]]), np.zeros(3), np.ones(3), math.pi / 4
    )
    np.testing.assert_allclose(rotated, [1.0])


def test_cloud_stats():
    s = cloud_stats(np.array([0.01, 0.03, 0.05, 0.09]))
    assert s == pytest.approx(
        {
            "mean_m": 0.045,
            "std_m": np.std([0.01, 0.03, 0.05, 0.09]),
            "within_5cm": 0.75,
            "n_points": 4,
        }
    )
    assert cloud_stats(np.zeros(0)) is None


def _poses(xyz: np.ndarray, T: np.ndarray | None = None) -> np.ndarray:
    P = np.repeat(np.eye(4)[None], len(xyz), axis=0)
    P[:, :3, 3] = xyz
    return P if T is None else np.einsum("ij,njk->nik", T, P)


def test_trajectory_errors_hand_computed():
    gt_xyz = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    offsets = np.array([[0, 0, 0.1], [0, 0, -0.1], [0, 0, 0.1], [0, 0, -0.1]])
    # the estimate lives in another frame (rotated 30 deg, shifted): alignment removes that
    a = math.radians(30)
    T = np.eye(4)
    T[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
    T[:3, 3] = [2.0, -1.0, 0.5]
    stamps = np.array([0.0, 1.0, 2.0, 3.0])
    est = _poses(gt_xyz + offsets, T)
    r = trajectory_errors(stamps + 0.005, est, stamps, _poses(gt_xyz))
    assert r is not None
    assert r["ate_rmse_m"] == pytest.approx(0.1, abs=1e-9)
    assert r["ate_mean_m"] == pytest.approx(0.1, abs=1e-9)
    assert r["n_poses"] == 4
    # unaligned, the estimate is off by the whole frame change
    raw = np.linalg.norm((est[:, :3, 3] - gt_xyz), axis=1)
    assert r["ate_rmse_unaligned_m"] == pytest.approx(np.sqrt(np.mean(raw**2)))
    assert r["ate_rmse_unaligned_m"] > 1.0
    # consecutive relative motions differ by 0.2 m in z
    assert r["rpe_rmse_m"] == pytest.approx(0.2, abs=1e-9)
    assert trajectory_errors(stamps + 0.5, est, stamps, _poses(gt_xyz)) is None  # nothing pairs


def test_lower_bound_two_goals_hand_computed():
    goals = [Goal(0, 0, 1.0, 0.0, 0.0), Goal(0, 1, 1.0, 1.0, math.pi / 2)]
    lb = kinematic_lower_bound([0.0, 0.0, 0.0], goals, v_max=0.5, w_max=1.0)
    # drive 1 m along x, turn 90 deg, drive 1 m: 2 / 0.5 + (pi/2) / 1
    assert lb["time_s"] == pytest.approx(4.0 + math.pi / 2)
    assert lb["distance_m"] == pytest.approx(2.0)
    assert lb["order"] == [0, 1]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lower_bound_tour_is_near_the_brute_force_optimum(seed):
    rng = np.random.default_rng(seed)
    goals = [Goal(0, i, *rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi)) for i in range(6)]
    G = np.array([[g.x, g.y, g.yaw] for g in goals])
    start = [0.0, 0.0, 0.0]
    best = min(tour_time(p, start, G, 0.22, 2.84) for p in itertools.permutations(range(6)))
    lb = kinematic_lower_bound(start, goals, 0.22, 2.84)
    assert best - 1e-9 <= lb["time_s"] <= 1.05 * best
