"""navigation.footprint: the ROBOTIS polygons, oriented collision checks, swept turns and
path checks, on hand-built grids (5 cm cells)."""

import math

import numpy as np
import pytest

from mapping.grid import GridParams, build_grid
from navigation.footprint import (
    Footprint,
    can_turn_around,
    footprint_collides,
    path_collisions,
    path_headings,
    turn_collides,
    turn_headings,
)

FREE_P = GridParams(assume_free=True)
WAFFLE = Footprint.waffle_pi()


def _grid(boxes, bounds=(-1.0, -1.0, 1.0, 1.0)):
    return build_grid(None, boxes, FREE_P, 0.15, bounds)


def test_robotis_footprints_and_their_radii() -> None:
    assert WAFFLE.circumscribed_radius_m == pytest.approx(math.hypot(0.205, 0.155))
    assert WAFFLE.inscribed_radius_m == pytest.approx(0.077)  # the front edge
    b = Footprint.by_model("burger")
    assert b.circumscribed_radius_m == pytest.approx(math.hypot(0.105, 0.105))
    assert Footprint.by_model("waffle") == WAFFLE == Footprint.by_model("waffle_pi_tilt")
    padded = Footprint(WAFFLE.vertices, padding_m=0.01)
    assert padded.circumscribed_radius_m == pytest.approx(math.hypot(0.215, 0.165))
    with pytest.raises(ValueError, match="no footprint for robot model 'tank'"):
        Footprint.by_model("tank")
    with pytest.raises(ValueError, match="need 3 or more"):
        Footprint(((0.0, 0.0), (1.0, 0.0)))


def test_the_waffle_reaches_further_back_than_its_circle() -> None:
    # a wall whose near edge is 0.18 m behind the wheel axis: outside the 0.15 m circle,
    # inside the Waffle Pi's 0.205 m overhang; facing away from it, the 0.077 m front is clear
    g = _grid([((-0.28, 0.0), (0.2, 1.0), 0.0)])
    assert float(g.clearance_at(np.array([0.0, 0.0]))) > 0.15
    hits = footprint_collides(g, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi]]), WAFFLE)
    assert hits.tolist() == [True, False]
    assert not footprint_collides(g, np.array([0.0, 0.0, 0.0]), Footprint.burger())[0]


def test_a_turn_in_place_sweeps_the_corners() -> None:
    # a wall 0.26 m behind the axis: heading +x (back 0.205) and +y (side 0.155) are both
    # clear, but between them the back-left corner swings out to 0.257 m
    g = _grid([((-0.36, 0.0), (0.2, 1.5), 0.0)])
    pose = np.array([0.0, 0.0, 0.0])
    assert not footprint_collides(g, np.array([[0, 0, 0.0], [0, 0, math.pi / 2]]), WAFFLE).any()
    assert turn_collides(g, pose, math.pi / 2, WAFFLE)
    assert not can_turn_around(g, pose[:2], WAFFLE)
    assert can_turn_around(g, np.array([0.05, 0.0]), WAFFLE)  # 0.3 m from its cells
    # the headings of a turn: the short way round, the far corner moving <= the step
    h = turn_headings(3.0, -3.0, WAFFLE, 0.025)
    assert h[0] == 3.0 and h[-1] == pytest.approx(3.0 + (2 * math.pi - 6.0))
    assert np.abs(np.diff(h)).max() * WAFFLE.circumscribed_radius_m <= 0.025 + 1e-12


def test_path_collisions_flags_the_corner_where_the_back_swings_out() -> None:
    # east along y = 0 beside a wall whose edge is at y = -0.21, then a sharp left turn at
    # x = 0: turning in place there swings the back-right corner 0.257 m south
    g = _grid([((0.0, -0.31), (2.0, 0.2), 0.0)])
    path = np.array([[-0.5, 0.0], [-0.25, 0.0], [0.0, 0.0], [0.0, 0.25], [0.0, 0.5]])
    np.testing.assert_allclose(path_headings(path), [0, 0, math.pi / 2, math.pi / 2, math.pi / 2])
    bad = path_collisions(g, path, WAFFLE, start_yaw=0.0)
    assert bad.tolist() == [False, False, True, False, False]
    # the same corner 0.1 m further north is clear
    assert not path_collisions(g, path + [0.0, 0.1], WAFFLE, start_yaw=0.0).any()
    # stopping at the corner is fine, until the goal's heading asks for the same turn there
    straight = path[:3]
    assert not path_collisions(g, straight, WAFFLE, start_yaw=0.0).any()
    bad = path_collisions(g, straight, WAFFLE, start_yaw=0.0, goal_yaw=math.pi / 2)
    assert bad.tolist() == [False, False, True]


def test_viewpoints_with_the_footprint_skip_poses_whose_back_touches_a_wall() -> None:
    from navigation.errors import NavError
    from navigation.viewpoints import RegionParams, ViewpointRegion, choose_viewpoint

    # a face at x = 0 looking +x, nominal stand-off 0.5 m; a wall whose near edge is at
    # x = 0.71: the nominal pose (0.5, 0) is 0.21 m from it, free for the 0.15 m circle, but
    # the Waffle Pi facing the face (-x) reaches back to x = 0.705
    g = build_grid(None, [((0.81, 0.0), (0.2, 2.0), 0.0)], FREE_P, 0.15, (-0.5, -1.0, 1.5, 1.0))
    region = ViewpointRegion((0.0, 0.0), (1.0, 0.0), 0.5, RegionParams(0.15, 0.0, 0.3))
    plain = choose_viewpoint(region, g, (0.3, 0.5))
    assert plain.error is NavError.NONE and plain.viewpoint.nominal
    fitted = choose_viewpoint(region, g, (0.3, 0.5), footprint=WAFFLE)
    assert fitted.error is NavError.NONE and fitted.viewpoint.standoff_m < 0.5
    assert not footprint_collides(g, np.array(fitted.pose), WAFFLE)[0]
    assert fitted.n_free < plain.n_free
    # nothing of the region fits: a goal in collision, for this robot
    tight = ViewpointRegion((0.0, 0.0), (1.0, 0.0), 0.5, RegionParams(0.0, 0.0, 0.3))
    assert (
        choose_viewpoint(tight, g, (0.3, 0.5), footprint=WAFFLE).error is NavError.GOAL_IN_COLLISION
    )


def test_free_turn_direction_takes_the_long_way_when_the_short_one_sweeps_a_post() -> None:
    from navigation.footprint import free_turn_direction

    # one occupied cell [-0.15, -0.10] x [0.20, 0.25], behind the Waffle Pi's left side and
    # outside it: turning clockwise by 2 rad swings the left back corner through it; turning
    # the 4.28 rad the other way round, no part of the polygon passes that sector that far out
    g = build_grid(np.array([[-0.12, 0.21, 0.3]]), [], FREE_P, 0.15, (-1.0, -1.0, 1.0, 1.0))
    pose = np.array([0.0, 0.0, 0.0])
    assert not footprint_collides(g, pose, WAFFLE)[0]
    assert turn_collides(g, pose, -2.0, WAFFLE)  # the short way
    assert turn_collides(g, pose, -2.0, WAFFLE, direction=-1)
    assert not turn_collides(g, pose, -2.0, WAFFLE, direction=+1)
    assert free_turn_direction(g, pose, -2.0, WAFFLE) == +1
    assert free_turn_direction(g, pose, 2.0, WAFFLE) == +1  # short and free
    # a second cell on the other side closes the long way too
    both = build_grid(
        np.array([[-0.12, 0.21, 0.3], [-0.02, -0.21, 0.3]]), [], FREE_P, 0.15, (-1, -1, 1, 1)
    )
    assert free_turn_direction(both, pose, -2.0, WAFFLE) == 0
    headings = turn_headings(0.0, -2.0, WAFFLE, 0.025, direction=+1)
    assert headings[-1] == pytest.approx(2 * math.pi - 2.0)
    assert np.all(np.diff(headings) > 0)


def test_the_body_is_the_polygon_and_the_circle() -> None:
    """A wall whose face is 0.12 m ahead of a Waffle Pi's wheel axis: the polygon (front edge
    0.077 m ahead) is clear of it, the 0.15 m circle the simulator collides is not; 0.25 m
    ahead both are clear; 0.17 m behind, the polygon's back (0.205 m) touches and the circle
    does not."""
    from navigation.footprint import body_collides

    def wall_at(x0: float, x1: float):  # noqa: ANN202 - a grid with a wall from x0 to x1
        return build_grid(None, [((0.5 * (x0 + x1), 0.0), (x1 - x0, 1.6), 0.0)], FREE_P, 0.15,
                          (-1.0, -1.0, 1.0, 1.0))  # fmt: skip

    pose = np.array([0.0, 0.0, 0.0])
    near = wall_at(0.12, 0.4)
    assert not footprint_collides(near, pose, WAFFLE)[0]
    assert body_collides(near, pose, WAFFLE, 0.15)[0]
    assert not body_collides(wall_at(0.25, 0.5), pose, WAFFLE, 0.15)[0]
    behind = wall_at(-0.4, -0.17)
    assert (
        body_collides(behind, pose, WAFFLE, 0.15)[0] and footprint_collides(behind, pose, WAFFLE)[0]
    )
    two = body_collides(near, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi]]), WAFFLE, 0.15)
    np.testing.assert_array_equal(two, [True, True])  # facing away, the back reaches it
