"""The grid's local floor (``mapping.grid.local_floor``): a floor the SLAM maps a few centimetres
high is still floor, while what stands on it stays an obstacle."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from mapping.grid import OCCUPIED, GridParams, build_grid, local_floor

RNG = np.random.default_rng(7)


def _floor(x0: float, x1: float, y0: float, y1: float, z: float, n: int) -> np.ndarray:
    """``n`` floor points on [x0, x1] x [y0, y1] at height ``z`` with 1 cm of noise."""
    xy = RNG.uniform((x0, y0), (x1, y1), size=(n, 2))
    return np.column_stack([xy, z + RNG.normal(0.0, 0.01, n)])


def _block(cx: float, cy: float, half_m: float, height_m: float, n: int) -> np.ndarray:
    """``n`` points on the four sides of an upright square block from z = 0 to ``height_m``."""
    s = RNG.uniform(-half_m, half_m, n)
    side = RNG.integers(0, 4, n)
    x = np.where(side == 0, half_m, np.where(side == 1, -half_m, s))
    y = np.where(side == 2, half_m, np.where(side == 3, -half_m, s))
    return np.column_stack([cx + x, cy + y, RNG.uniform(0.0, height_m, n)])


def _occupied_at(grid, xy) -> np.ndarray:
    """(N,) whether the cell under each point (N, 2), or one of its 8 neighbours, is occupied."""
    ij = np.floor((np.asarray(xy)[:, ::-1] - grid.origin_xy[::-1]) / grid.resolution_m)
    ij = ij.astype(np.int64)
    occ = grid.occupancy == OCCUPIED
    return np.array([occ[i - 1 : i + 2, j - 1 : j + 2].any() for i, j in ij])


def test_floor_mapped_7cm_high_is_floor_not_obstacle():
    # the s14 viaduct_6 runs: the floor mapped after the first metres sat at z = 0.04-0.09 m
    # (median per 2 m tile), and 8126 of the 9315 occupied cells of attempt-1's map points lay
    # more than 0.3 m from any column; with the local floor, 483
    pts = np.vstack([_floor(0, 4, 0, 4, 0.0, 12000), _floor(4, 8, 0, 4, 0.07, 12000)])
    bounds = (0.0, 0.0, 8.0, 4.0)
    fixed = build_grid(pts, (), GridParams(floor_tile_m=0.0), bounds=bounds)
    local = build_grid(pts, (), GridParams(), bounds=bounds)
    raised = (slice(None), slice(int(4 / 0.05), None))
    # z = 0 everywhere: the raised floor is obstacles in most of its cells (7 cm > z_min 5 cm)
    assert (fixed.occupancy[raised] == OCCUPIED).mean() > 0.5
    assert (local.occupancy[raised] == OCCUPIED).mean() < 0.01
    assert (local.occupancy == OCCUPIED).sum() < 0.005 * local.occupancy.size


def test_what_stands_on_a_raised_floor_stays_an_obstacle():
    floor = _floor(4, 8, 0, 4, 0.07, 4000)
    block = _block(6.0, 2.0, 0.2, 0.3, 600) + [0.0, 0.0, 0.07]  # 30 cm high, on that floor
    g = build_grid(np.vstack([floor, block]), (), GridParams(), bounds=(4.0, 0.0, 8.0, 4.0))
    sides = np.array([[6.2, 2.0], [5.8, 2.0], [6.0, 2.2], [6.0, 1.8]])
    assert _occupied_at(g, sides).all()
    assert not _occupied_at(g, np.array([[5.0, 1.0], [7.3, 3.3], [4.6, 3.5]])).any()


def test_low_obstacle_on_a_level_floor_is_still_seen():
    # the filter must not hide a 6 cm obstacle (above z_min_m = 5 cm) on a floor at z = 0
    floor = _floor(0, 4, 0, 4, 0.0, 4000)
    kerb = np.column_stack([RNG.uniform(1.0, 3.0, 300), np.full(300, 2.0), np.full(300, 0.07)])
    g = build_grid(np.vstack([floor, kerb]), (), GridParams(), bounds=(0.0, 0.0, 4.0, 4.0))
    assert _occupied_at(g, np.array([[1.5, 2.02], [2.5, 2.02]])).all()
    assert not _occupied_at(g, np.array([[1.5, 1.0], [2.5, 3.0]])).any()


def test_local_floor_levels():
    p = GridParams(floor_tile_m=1.0, floor_max_m=0.12, floor_min_points=20)
    level = _floor(0, 1, 0, 1, 0.0, 200)
    raised = _floor(1, 2, 0, 1, 0.06, 200)
    sparse = _floor(2, 3, 0, 1, 0.08, 10)  # too few points: z = 0
    below = _floor(3, 4, 0, 1, -0.03, 200)  # never below z = 0
    high = _floor(4, 5, 0, 1, 0.11, 200) + [0, 0, 0.005]  # clipped at floor_max_m
    pts = np.vstack([level, raised, sparse, below, high])
    f = local_floor(pts, p)
    assert_allclose(f[:200], 0.0, atol=0.003)
    assert_allclose(f[200:400], 0.06, atol=0.003)
    assert_allclose(f[400:410], 0.0)
    assert_allclose(f[410:610], 0.0)
    assert 0.11 < f[610] <= 0.12
    assert_allclose(local_floor(pts, GridParams(floor_tile_m=0.0)), 0.0)
    assert local_floor(np.zeros((0, 3)), p).shape == (0,)
