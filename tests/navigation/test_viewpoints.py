"""Viewpoint regions: the candidate poses of a face and the choice of the best reachable one."""

import math

import numpy as np
import pytest

from mapping.grid import GridParams, build_grid
from navigation.errors import NavError
from navigation.viewpoints import (
    RegionMemory,
    RegionParams,
    Viewpoint,
    ViewpointRegion,
    choose_viewpoint,
)

RADIUS = 0.10  # Burger
# the +x face of a 1 m column centred at (1.5, 0): face centre (2, 0), normal +x; stand-off 1 m
# puts the nominal pose at (3, 0) facing -x
COLUMN = ((1.5, 0.0), (1.0, 1.0), 0.0)
PARAMS = RegionParams(standoff_band_m=0.15, max_lateral_m=0.3, step_m=0.1)
REGION = ViewpointRegion((2.0, 0.0), (1.0, 0.0), 1.0, PARAMS)
BOUNDS = (-1.0, -3.0, 7.0, 3.0)


def _grid(*boxes):
    return build_grid(None, [COLUMN, *boxes], GridParams(assume_free=True), RADIUS, BOUNDS)


def test_candidates_nominal_first_then_by_deviation_within_the_view_angle():
    c = REGION.candidates()
    assert c[0] == Viewpoint(1.0, 0.0, 0.0) and c[0].nominal
    devs = [v.deviation_m for v in c]
    assert devs == sorted(devs)
    # stand-offs 0.9, 1.0, 1.1 and shifts 0, +-0.1, +-0.2, +-0.3 within 15 deg of the normal:
    # 0.3 m is beyond it at every stand-off (atan(0.3 / 1.1) = 15.3 deg), 0.2 m within
    assert {round(v.standoff_m, 3) for v in c} == {0.9, 1.0, 1.1}
    assert max(abs(v.lateral_m) for v in c) == pytest.approx(0.2)
    assert len(c) == 3 * 5
    x, y, yaw = REGION.pose(Viewpoint(1.0, 0.2))
    assert (x, y) == pytest.approx((3.0, 0.2))
    assert yaw == pytest.approx(math.atan2(-0.2, -1.0))  # the camera faces the face centre


def test_nominal_pose_taken_when_reachable_even_if_another_is_nearer():
    ch = choose_viewpoint(REGION, _grid(), (5.0, 1.0))
    assert ch.error is NavError.NONE and ch.viewpoint is not None and ch.viewpoint.nominal
    assert ch.pose == pytest.approx((3.0, 0.0, math.pi))


def test_nominal_pose_blocked_the_nearest_free_pose_on_the_robot_side_is_chosen():
    """A 0.6 x 0.1 m crate on the nominal pose (x 2.7..3.3, y -0.05..0.05): with the inscribed
    radius, every candidate within 0.15 m of the line y = 0 is blocked; the nearest free ones
    are stand-off 1.0 m, 0.2 m along the face either way (0.2 m from nominal). From a robot at
    y = +1 the +0.2 one is the shorter way, from y = -1 the -0.2 one."""
    grid = _grid(((3.0, 0.0), (0.6, 0.1), 0.0))
    for start, lateral in (((5.0, 1.0), 0.2), ((5.0, -1.0), -0.2)):
        ch = choose_viewpoint(REGION, grid, start)
        assert ch.error is NavError.NONE and ch.viewpoint is not None
        assert (ch.viewpoint.standoff_m, ch.viewpoint.lateral_m) == pytest.approx((1.0, lateral))
        assert ch.viewpoint.deviation_m == pytest.approx(0.2)
        assert ch.pose == pytest.approx((3.0, lateral, math.atan2(-lateral, -1.0)))
        assert ch.n_free < ch.n_candidates
    # that pose failed (say the navigator found it walled in): the next best is stand-off 1.1 m
    # on the same side (0.224 m from nominal: 0.024 m more deviation, worth 0.12 m of path at
    # 5 m per m, against a way round the crate to the other side some 0.4 m longer)
    first = choose_viewpoint(REGION, grid, (5.0, 1.0)).viewpoint
    assert first is not None
    ch = choose_viewpoint(REGION, grid, (5.0, 1.0), exclude=[first])
    assert ch.viewpoint is not None and ch.n_candidates == 14
    assert (ch.viewpoint.standoff_m, ch.viewpoint.lateral_m) == pytest.approx((1.1, 0.2))
    heavy = RegionParams(standoff_band_m=0.15, max_lateral_m=0.3, step_m=0.1, deviation_weight=50)
    region = ViewpointRegion((2.0, 0.0), (1.0, 0.0), 1.0, heavy)
    ch = choose_viewpoint(region, grid, (5.0, 1.0), exclude=[first])
    assert ch.viewpoint is not None  # deviation dearer than the way round: the other side
    assert (ch.viewpoint.standoff_m, ch.viewpoint.lateral_m) == pytest.approx((1.0, -0.2))


def test_whole_region_in_an_obstacle_is_goal_in_collision_and_walled_in_is_no_path():
    slab = ((3.0, 0.0), (0.8, 1.4), 0.0)  # covers x 2.6..3.4, y -0.7..0.7: every candidate
    ch = choose_viewpoint(REGION, _grid(slab), (5.0, 1.0))
    assert (ch.error, ch.viewpoint, ch.n_free) == (NavError.GOAL_IN_COLLISION, None, 0)
    # a ring of walls round the region (inside: x 2.3..3.7, y -0.8..0.8): free but unreachable
    walls = [
        ((3.0, 0.9), (1.8, 0.2), 0.0),
        ((3.0, -0.9), (1.8, 0.2), 0.0),
        ((2.2, 0.0), (0.2, 2.0), 0.0),
        ((3.8, 0.0), (0.2, 2.0), 0.0),
    ]
    ch = choose_viewpoint(REGION, _grid(*walls), (5.0, 1.0))
    assert ch.error is NavError.NO_PATH and ch.n_free == ch.n_candidates
    # from inside the enclosure everything is reachable again
    assert choose_viewpoint(REGION, _grid(*walls), (3.3, 0.5)).error is NavError.NONE


def test_region_of_a_face_goal_and_an_exact_region():
    from mapping.goals import FaceGoal

    g = FaceGoal(1, 0, 3.2, 0.0, math.pi, np.array([2.0, 0.0]), np.array([1.0, 0.0]))
    region = ViewpointRegion.of_goal(g, RegionParams(standoff_band_m=0.0, max_lateral_m=0.0))
    assert region.standoff_m == pytest.approx(1.2) and region.params.exact
    ch = choose_viewpoint(region, _grid(), (5.0, 1.0))
    assert ch.pose == pytest.approx((3.2, 0.0, math.pi))
    with pytest.raises(ValueError, match="step_m"):
        RegionParams(step_m=0.0)


def test_a_failed_way_rules_out_its_neighbours_a_failed_goal_only_itself():
    """On the default 5 cm lattice a DETOUR at the nominal pose rules out the 9 poses closer
    than 0.1 m to it (itself, 4 at 5 cm, 4 at 7.07 cm; those at 10 cm stay); a
    GOAL_IN_COLLISION only the pose itself."""
    region = ViewpointRegion((2.0, 0.0), (1.0, 0.0), 1.0, RegionParams())
    cands = region.candidates()
    nominal = cands[0]
    mem = RegionMemory()
    mem.note(nominal, NavError.GOAL_IN_COLLISION, 10.0)
    assert len(mem.untried(region)) == len(cands) - 1
    mem = RegionMemory()
    mem.note(nominal, NavError.DETOUR, 10.0)
    left = mem.untried(region)
    assert len(cands) - len(left) == 9  # itself, 4 at 5 cm, 4 at 7.07 cm
    assert min(math.hypot(v.standoff_m - 1.0, v.lateral_m) for v in left) == pytest.approx(0.1)
    assert mem.last_error is NavError.DETOUR and mem.tried == [] and mem.tried_way == [nominal]
    # on a grid: the pose chosen after that detour is 0.1 m from nominal (stand-off 1.0, +-0.1
    # aside or 0.9 / 1.1 m), not the 5 cm neighbour the plain exclusion would give
    ch = choose_viewpoint(region, _grid(), (5.0, 1.0), exclude_near=mem.tried_way)
    assert ch.viewpoint is not None and ch.viewpoint.deviation_m == pytest.approx(0.1)
    plain = choose_viewpoint(region, _grid(), (5.0, 1.0), exclude=[nominal])
    assert plain.viewpoint is not None and plain.viewpoint.deviation_m == pytest.approx(0.05)


def test_back_off_doubles_per_failure_and_is_capped():
    mem = RegionMemory()
    assert [mem.wait_s(n, 0.5) for n in range(6)] == [0.0, 0.5, 1.0, 2.0, 4.0, 4.0]
    assert mem.wait_s(3, 0.0) == 0.0
    with pytest.raises(ValueError, match="exclude_radius_m"):
        RegionParams(exclude_radius_m=-0.1)


def test_a_pose_the_navigator_reaches_only_with_its_bare_clearance_is_reachable():
    """A Waffle Pi (0.15 m) at (5, 0) behind a wall with a 0.54 m gap (y -0.27..0.27) in it,
    the face's region on the far side. Its navigator plans with 0.23 m of clearance first
    (radius, the DWA's 0.03 m and 5 cm of slack), then the bare 0.18 m: the gap's middle has
    0.225 m. Judged by the first planner alone the whole region is walled in (``NO_PATH``,
    and the face was skipped without the navigator being asked); judged by the navigator's
    planners the nominal pose is chosen, and the navigator drives there through the gap."""
    from navigation.limits import KinematicLimits
    from navigation.navigator import Navigator
    from navigation.testing import BoxObstacle, UnicycleSim, drive

    lim = KinematicLimits(max_v=0.26, max_w=1.82, radius_m=0.15)
    nav = Navigator(lim)
    walls = [BoxObstacle((4.0, 1.735), (0.2, 2.93)), BoxObstacle((4.0, -1.735), (0.2, 2.93))]
    boxes = [COLUMN, *(w.as_box() for w in walls)]
    grid = build_grid(None, boxes, GridParams(assume_free=True), 0.15, BOUNDS)
    assert float(grid.clearance_at(np.array([4.0, 0.025]))) == pytest.approx(0.225)
    first_only = choose_viewpoint(REGION, grid, (5.0, 0.0), nav.planner.params)
    assert first_only.error is NavError.NO_PATH and first_only.n_free == first_only.n_candidates
    ch = choose_viewpoint(REGION, grid, (5.0, 0.0), nav.planner_levels)
    assert ch.error is NavError.NONE and ch.viewpoint is not None and ch.viewpoint.nominal
    assert ch.pose is not None
    sim = UnicycleSim(lim, np.array([5.0, 0.0, math.pi]), walls + [BoxObstacle(*COLUMN[:2])])
    run = drive(sim, nav, ch.pose, 60.0, BOUNDS)
    assert run.status.error is NavError.NONE and run.failures == [] and run.collisions == 0
    assert float(np.hypot(*(run.pose[:2] - np.array(ch.pose[:2])))) <= 0.1


def test_poses_that_keep_the_local_planners_margin_come_first():
    """A crate whose face runs 0.17 m beside the nominal pose (3, 0): 0.125 m on the grid, just
    outside the Burger's 0.10 m radius and inside the 0.13 m the DWA keeps. Ranked by the
    inscribed test alone the nominal pose wins; with the navigator's planners the pose 0.1 m
    along the face away from the crate (0.275 m clear) is chosen, the nominal one again once
    the crate is 4 cm farther (0.175 m)."""
    from navigation.limits import KinematicLimits
    from navigation.navigator import Navigator

    levels = Navigator(KinematicLimits()).planner_levels
    assert [round(lv.min_clearance_m, 3) for lv in levels] == [0.18, 0.13]
    grid = _grid(((3.0, 0.37), (0.6, 0.4), 0.0))
    assert float(grid.clearance_at(np.array([3.0, 0.0]))) == pytest.approx(0.125)
    plain = choose_viewpoint(REGION, grid, (5.0, -1.0))
    assert plain.viewpoint is not None and plain.viewpoint.nominal
    ch = choose_viewpoint(REGION, grid, (5.0, -1.0), levels)
    assert ch.viewpoint is not None and ch.pose is not None
    assert (ch.viewpoint.standoff_m, ch.viewpoint.lateral_m) == pytest.approx((1.0, -0.1))
    assert float(grid.clearance_at(np.array(ch.pose[:2]))) == pytest.approx(0.275)
    farther = _grid(((3.0, 0.41), (0.6, 0.4), 0.0))
    assert float(farther.clearance_at(np.array([3.0, 0.0]))) == pytest.approx(0.175)
    ch = choose_viewpoint(REGION, farther, (5.0, -1.0), levels)
    assert ch.viewpoint is not None and ch.viewpoint.nominal
