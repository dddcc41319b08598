"""mapping.grid: height band, box rasterisation, inflation costs, free space, hand-computed cells."""

import math

import numpy as np
import pytest

from mapping.grid import (
    FREE,
    INSCRIBED_COST,
    LETHAL_COST,
    OCCUPIED,
    UNKNOWN,
    GridBuilder,
    GridParams,
    build_grid,
    with_obstacles,
    workspace_bounds,
)

BOUNDS = (0.0, 0.0, 2.0, 1.0)  # 40 x 20 cells of 5 cm


def test_band_points_occupy_their_cell_floor_frees_deck_ignored():
    pts = np.array(
        [
            [1.02, 0.51, 0.50],  # in the band -> cell (10, 20)
            [0.33, 0.77, 0.01],  # floor -> cell (15, 6) free
            [1.52, 0.26, 3.00],  # deck -> ignored
            [np.nan, 0.1, 0.3],  # dropped
        ]
    )
    g = build_grid(pts, [], GridParams(), 0.10, BOUNDS)
    assert g.shape == (20, 40)
    assert g.occupancy[10, 20] == OCCUPIED and g.cost[10, 20] == LETHAL_COST
    assert g.occupancy[15, 6] == FREE
    assert g.occupancy[5, 30] == UNKNOWN
    assert (g.occupancy == OCCUPIED).sum() == 1
    np.testing.assert_array_equal(g.world_to_cell([1.02, 0.51]), [10, 20])
    np.testing.assert_allclose(g.cell_to_world([10, 20]), [1.025, 0.525])


def test_inflation_cost_and_clearance_match_hand_values():
    g = build_grid(np.array([[1.02, 0.51, 0.5]]), [], GridParams(), 0.10, BOUNDS)
    # cell (10, 30) is 10 cells from the obstacle cell: clearance 0.5 - 0.025 = 0.475 m
    assert g.clearance_m[10, 30] == pytest.approx(0.475, abs=1e-6)
    # beyond the radius by 0.375 m: 252 * exp(-3 * 0.375) = 81.8 -> 81 (unknown cost 40 is lower)
    assert g.cost[10, 30] == 81
    # cell (10, 22): clearance 0.075 < radius 0.10 -> inscribed
    assert g.cost[10, 22] == INSCRIBED_COST
    # far beyond radius + inflation (0.65 m): just the unknown cost
    assert g.cost[10, 39] == GridParams().unknown_cost
    assert not g.is_free([1.1, 0.5]) and g.is_free([1.6, 0.5])
    assert g.is_free([5.0, 5.0]) is False  # off the grid


def test_assume_free_gives_zero_cost_away_from_obstacles():
    g = build_grid(None, [((1.0, 0.5), (0.2, 0.2), 0.0)], GridParams(assume_free=True), 0.1, BOUNDS)
    assert g.cost[0, 0] == 0 and g.occupancy[0, 0] == FREE


def test_box_rasterisation_axis_aligned_and_yawed():
    p = GridParams(assume_free=True)
    # 0.48 x 0.28 box at (1.012, 0.512) spans x 0.772..1.252, y 0.372..0.652: it overlaps
    # columns 15..25 (0.75..1.30) and rows 7..13 (0.35..0.70) -> 11 x 7 cells
    g = build_grid(None, [((1.012, 0.512), (0.48, 0.28), 0.0)], p, 0.1, BOUNDS)
    occ = g.occupancy == OCCUPIED
    assert occ.sum() == 11 * 7
    rows, cols = np.nonzero(occ)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (7, 13, 15, 25)
    # rotating by 90 deg swaps the footprint
    g90 = build_grid(None, [((1.012, 0.512), (0.48, 0.28), math.pi / 2)], p, 0.1, BOUNDS)
    r90, c90 = np.nonzero(g90.occupancy == OCCUPIED)
    assert (r90.max() - r90.min() + 1, c90.max() - c90.min() + 1) == (11, 7)
    # a 45 deg box covers its centre and not the corner of its axis-aligned bounding box
    g45 = build_grid(None, [((1.0, 0.5), (0.4, 0.4), math.pi / 4)], p, 0.1, BOUNDS)
    assert (
        not g45.is_free([1.0, 0.5])
        and g45.occupancy[g45.world_to_cell([1.19, 0.69])[0], 23] != OCCUPIED
    )


def test_box_objects_with_attributes_are_accepted():
    class Box:
        center_xy = np.array([1.0, 0.5])
        size = np.array([0.2, 0.2])
        yaw_rad = 0.0

    g = build_grid(None, [Box()], GridParams(), 0.1, BOUNDS)
    assert g.occupancy[10, 20] == OCCUPIED


def test_ray_casting_frees_cells_between_camera_and_point():
    pts = np.array([[1.52, 0.52, 0.5]])
    g = build_grid(pts, [], GridParams(), 0.1, BOUNDS, origins_xyz=np.array([0.02, 0.52, 0.2]))
    row = g.occupancy[10]
    assert (row[0:29] == FREE).all()  # cells 0 .. 29 are crossed, the one before the hit is kept
    assert row[30] == OCCUPIED and row[31] == UNKNOWN


def test_grid_builder_accumulates_free_space_and_rebuilds_occupancy():
    b = GridBuilder(GridParams(), 0.1, extent=(-5, -5, 5, 5))
    b.observe(np.array([[2.0, 0.0, 0.5]]), np.array([0.0, 0.0, 0.2]))
    b.observe(np.array([[0.0, 2.0, 0.5]]), np.array([0.0, 0.0, 0.2]))
    g = b.build(np.array([[2.0, 0.0, 0.5], [0.0, 2.0, 0.5]]))
    assert g.occupancy[tuple(g.world_to_cell([1.0, 0.02]))] == FREE
    assert g.occupancy[tuple(g.world_to_cell([0.02, 1.0]))] == FREE
    assert g.occupancy[tuple(g.world_to_cell([1.0, 1.0]))] == UNKNOWN
    assert g.occupancy[tuple(g.world_to_cell([2.0, 0.0]))] == OCCUPIED
    # the map point moved away: its old cell is no longer occupied, the free evidence stays
    g2 = b.build(np.array([[0.0, 2.0, 0.5]]), bounds=(-3.0, -3.0, 3.0, 3.0))
    assert g2.occupancy[tuple(g2.world_to_cell([2.0, 0.0]))] != OCCUPIED
    assert g2.occupancy[tuple(g2.world_to_cell([1.0, 0.02]))] == FREE


def test_cells_seen_through_often_drop_their_stray_points_but_walls_and_boxes_stay():
    b = GridBuilder(GridParams(), 0.1, extent=(-5, -5, 5, 5))
    wall = np.c_[np.full(21, 3.02), np.linspace(-0.5, 0.5, 21), np.full(21, 0.5)]
    stray = np.array([[1.52, 0.02, 0.5]])  # a point floating in front of the wall
    box = [((1.02, -0.98), (0.04, 0.04), 0.0)]  # a column box the rays cross too
    across = np.c_[np.linspace(2.0, 2.1, 5), np.linspace(-1.92, -2.02, 5), np.full(5, 0.5)]
    cam = np.array([0.0, 0.0, 0.2])
    cell = lambda g, xy: g.occupancy[tuple(g.world_to_cell(xy))]  # noqa: E731
    for k in range(30):
        b.observe(wall, cam)
        b.observe(across, cam)
        g = b.build(np.vstack([wall, stray, across]), box)
        if k + 1 < GridParams().see_through_passes:
            assert cell(g, (1.52, 0.02)) == OCCUPIED  # not enough evidence yet
    assert cell(g, (1.52, 0.02)) == FREE  # looked through 60 times: SLAM noise
    assert cell(g, (3.02, 0.02)) == OCCUPIED  # the rays end on the wall, never through it
    assert b.crossings([1.02, -0.98]) >= 30  # crossed, yet
    assert cell(g, (1.02, -0.98)) == OCCUPIED  # boxes are authoritative
    off = GridBuilder(GridParams(see_through_passes=0), 0.1, extent=(-5, -5, 5, 5))
    for _ in range(30):
        off.observe(wall, cam)
    assert cell(off.build(np.vstack([wall, stray])), (1.52, 0.02)) == OCCUPIED


def test_keep_in_caps_the_grid_around_the_columns_the_robot_and_its_goal():
    boxes = [((2.0, 0.0), (1.0, 1.0), 0.0), ((6.0, 0.0), (1.0, 1.0), 0.0)]
    lo_x, lo_y, hi_x, hi_y = workspace_bounds(boxes, [(4.0, -6.0)], margin_m=2.0)
    assert (lo_x, hi_x, hi_y) == (-0.5, 8.5, 2.5)
    assert lo_y == -7.0  # widened to hold the goal with 1 m to spare
    robot_out = workspace_bounds(boxes, [], margin_m=2.0, robot_xy=(4.0, -9.0))
    assert robot_out is not None and robot_out[1] == pytest.approx(-9.3)  # just the robot
    assert workspace_bounds([], [(0.0, 0.0)]) is None and workspace_bounds(boxes, [], 0) is None
    b = GridBuilder(GridParams(), 0.1, extent=(-40, -40, 40, 40), reach_m=8.0, chunk_m=4.0)
    traj = np.array([[4.0, y] for y in np.linspace(0.0, -20.0, 50)])  # the robot wandered off
    wide = b.build(None, boxes, free_xy=traj)
    capped = b.build(None, boxes, free_xy=traj, keep_in=(-0.5, -7.0, 8.5, 2.5))
    assert wide.origin_xy[1] <= -28.0
    assert capped.origin_xy[1] == -8.0 and capped.origin_xy[0] == -4.0  # snapped outwards
    assert capped.shape[0] * 0.05 == pytest.approx(12.0)
    assert capped.cost_at([4.0, -15.0]) == LETHAL_COST  # off the grid: no path leads there


def test_free_trajectory_clears_a_disc():
    g = build_grid(
        None, [], GridParams(), 0.1, BOUNDS, free_xy=np.array([[1.0, 0.5]]), free_radius_m=0.1
    )
    assert (g.occupancy == FREE).sum() == 13  # cells whose centre offset is within 2 cells


def test_trajectory_clears_stray_points_but_not_boxes():
    stray = np.array([[1.02, 0.51, 0.3], [0.52, 0.51, 0.3]])
    box = [((0.5, 0.5), (0.04, 0.04), 0.0)]
    traj = np.array([[1.0, 0.5], [0.5, 0.5]])
    g = build_grid(stray, box, GridParams(), 0.1, BOUNDS, free_xy=traj, free_radius_m=0.1)
    assert g.occupancy[10, 20] == FREE  # the robot drove over the stray point's cell
    assert g.occupancy[10, 10] == OCCUPIED  # the box stays
    g = build_grid(stray, [], GridParams(trajectory_clears=False), 0.1, BOUNDS, free_xy=traj)
    assert g.occupancy[10, 20] == OCCUPIED


def test_what_the_camera_sees_now_overrules_the_trajectory():
    # the fault benchmark's walker stood where the robot had driven: the trajectory erased it,
    # and the robot pushed into it 14 times
    traj = np.array([[1.0, 0.5]])
    person = np.array([[1.01, 0.51, z] for z in (0.3, 0.8, 1.3)])  # a column of depth samples
    g = build_grid(None, [], GridParams(), 0.1, BOUNDS, free_xy=traj, free_radius_m=0.1)
    assert g.occupancy[10, 20] == FREE
    g = build_grid(
        None, [], GridParams(), 0.1, BOUNDS, free_xy=traj, free_radius_m=0.1, live_xyz=person
    )
    assert g.occupancy[10, 20] == OCCUPIED
    # two samples, or samples near the floor (depth noise), are not an obstacle
    few = np.concatenate([person[:2], [[0.52, 0.51, 0.08]] * 5])
    g = build_grid(None, [], GridParams(), 0.1, BOUNDS, free_xy=traj, live_xyz=few)
    assert (g.occupancy == OCCUPIED).sum() == 0
    b = GridBuilder(GridParams(), robot_radius_m=0.1)
    g = b.build(None, [], BOUNDS, free_xy=traj, free_radius_m=0.1, live_xyz=person)
    assert g.occupancy[10, 20] == OCCUPIED
    assert b.build(None, [], BOUNDS, free_xy=traj, free_radius_m=0.1).occupancy[10, 20] == FREE


def test_with_obstacles_adds_keep_out_boxes():
    g = build_grid(None, [], GridParams(assume_free=True), 0.1, BOUNDS)
    g2 = with_obstacles(g, [((1.0, 0.5), (0.1, 0.1), 0.0)], GridParams(assume_free=True))
    assert g.is_free([1.0, 0.5]) and not g2.is_free([1.0, 0.5])


def test_bad_input_is_rejected_with_a_message():
    with pytest.raises(ValueError, match="points_xyz"):
        build_grid(np.zeros((3, 2)), [], GridParams(), 0.1, BOUNDS)
    with pytest.raises(ValueError, match="max_cells"):
        build_grid(np.array([[0, 0, 0.5], [1e4, 1e4, 0.5]]), [], GridParams(), 0.1)
    with pytest.raises(ValueError, match="resolution_m"):
        GridParams(resolution_m=0.0)


def test_empty_map_gives_a_small_unknown_grid():
    g = build_grid(np.zeros((0, 3)), [], GridParams(), 0.1)
    assert (g.occupancy == UNKNOWN).all() and g.shape == (80, 80)


def test_capped_distance_matches_scipy_edt_below_the_cap():
    from scipy import ndimage

    from mapping.grid import capped_distance_cells

    rng = np.random.default_rng(3)
    occ = rng.random((60, 90)) < 0.01
    occ[10:15, 20:40] = True
    exact = ndimage.distance_transform_edt(~occ)
    capped = capped_distance_cells(occ, 12)
    np.testing.assert_allclose(capped, np.minimum(exact, 12.0), atol=1e-5)


def test_incremental_build_equals_a_full_build_and_reuses_unchanged_grids():
    rng = np.random.default_rng(5)
    cols = [((x, y), (1.0, 1.0), 0.0) for x in (2.0, 6.0) for y in (-2.0, 2.0)]
    pts = np.c_[rng.uniform(-1, 9, 3000), rng.uniform(-4, 4, 3000), rng.uniform(-0.02, 3, 3000)]
    b = GridBuilder(GridParams(), 0.1, extent=(-20, -20, 20, 20))
    traj = np.array([[0.0, 0.0], [4.0, 0.0]])
    g1 = b.build(pts, cols, free_xy=traj, free_radius_m=0.1)
    assert b.build(pts, cols, free_xy=traj, free_radius_m=0.1) is g1  # nothing changed
    more = np.vstack([pts, [[4.0, 1.0, 0.5], [4.05, 1.0, 0.5]]])  # a new obstacle point pair
    g2 = b.build(more, cols, free_xy=traj, free_radius_m=0.1)
    assert b.full_rebuilds == 1 and g2 is not g1
    full = build_grid(
        more,
        cols,
        GridParams(),
        0.1,
        (
            float(g2.origin_xy[0]),
            float(g2.origin_xy[1]),
            float(g2.origin_xy[0] + g2.shape[1] * 0.05),
            float(g2.origin_xy[1] + g2.shape[0] * 0.05),
        ),
        free_xy=traj,
        free_radius_m=0.1,
    )
    assert full.shape == g2.shape
    np.testing.assert_array_equal(g2.occupancy, full.occupancy)
    np.testing.assert_allclose(g2.clearance_m, full.clearance_m, atol=1e-6)
    np.testing.assert_array_equal(g2.cost, full.cost)


def _half_cell_samples(shape, origin, res, o_xy, e_xy, p):
    """The cells of points spaced half a cell along each ray (the rasteriser's reference)."""
    out = np.zeros(shape, dtype=bool)
    for o, e in zip(o_xy, e_xy, strict=True):
        d = e - o
        n = int(np.floor(min(np.hypot(*d) - res, p.max_ray_m) / (res / 2)))
        if n <= 0:
            continue
        pts = o + d * (np.arange(n) * (res / 2) / np.hypot(*d))[:, None]
        ij = np.floor((pts[:, ::-1] - origin[::-1]) / res).astype(int)
        ok = (ij >= 0).all(1) & (ij[:, 0] < shape[0]) & (ij[:, 1] < shape[1])
        out[ij[ok, 0], ij[ok, 1]] = True
    return out


def test_rasterised_rays_mark_the_cells_of_their_half_cell_samples_give_or_take_an_edge():
    """``_cast_free`` draws each ray as a 4-connected line between its first and last sample's
    cells: every cell a sample falls in is marked or next to a marked one, the line never
    strays more than a cell from the samples, and the counts agree within 35 %."""
    from scipy.ndimage import binary_dilation

    from mapping.grid import _cast_free

    rng = np.random.default_rng(3)
    p, res = GridParams(), 0.05
    origin = np.array([-4.0, -4.0])
    o_xy = rng.uniform(-1.0, 1.0, (300, 2))
    e_xy = o_xy + rng.uniform(-7.0, 7.0, (300, 2))  # some beyond max_ray_m, some off the grid
    shape = (160, 160)
    drawn = np.zeros(shape, dtype=bool)
    _cast_free(drawn, origin, res, o_xy, e_xy, p)
    ref = _half_cell_samples(shape, origin, res, o_xy, e_xy, p)
    near = np.ones((3, 3), dtype=bool)
    assert ref.sum() > 5000
    assert not (ref & ~binary_dilation(drawn, near)).any()
    assert not (drawn & ~binary_dilation(ref, near)).any()
    assert abs(int(drawn.sum()) - int(ref.sum())) <= 0.35 * ref.sum()
    counts = np.zeros(shape, dtype=np.uint8)
    _cast_free(counts, origin, res, o_xy, e_xy, p)
    assert ((counts > 0) == drawn).all() and counts.max() == 1  # once per call, whatever crosses
