"""The faces' top from the underside of the structure the column carries."""

from __future__ import annotations

import math

import numpy as np

from mapping.face_height import FaceHeightParams, face_top, structure_above


def column_scene(rng: np.random.Generator, *, cap_z: float = 3.1, seen_up_to: float = 3.1):
    """A 1 x 0.8 m column at (2, 1) turned 30 deg, its surface sampled every 0.1 m up to
    ``seen_up_to``, a 2.4 x 1.6 m cap beam whose underside is at ``cap_z``, the floor, and a wall
    1.5 m away that rises to 4 m; 1 cm noise."""
    yaw = math.radians(30.0)
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    pts = []
    for z in np.arange(0.1, seen_up_to, 0.1):  # the column's own surface
        for t in np.linspace(-0.5, 0.5, 11):
            pts += [(t, -0.4, z), (t, 0.4, z)]
        for t in np.linspace(-0.4, 0.4, 9):
            pts += [(-0.5, t, z), (0.5, t, z)]
    for x in np.arange(-1.2, 1.21, 0.1):  # the cap's underside, overhanging the column
        for y in np.arange(-0.8, 0.81, 0.1):
            if abs(x) > 0.5 or abs(y) > 0.4:
                pts.append((x, y, cap_z))
    for x in np.arange(-2.0, 2.01, 0.2):  # the floor
        for y in np.arange(-2.0, 2.01, 0.2):
            pts.append((x, y, 0.0))
    for z in np.arange(0.1, 4.0, 0.1):  # a wall 1.5 m off the column's side
        for y in np.arange(-1.0, 1.01, 0.1):
            pts.append((2.0, y, z))
    local = np.array(pts)
    xy = local[:, :2] @ R.T + np.array([2.0, 1.0])
    out = np.column_stack([xy, local[:, 2]])
    return out + rng.normal(0.0, 0.01, out.shape), yaw


def test_the_cap_underside_is_found_above_the_labelled_part():
    rng = np.random.default_rng(0)
    xyz, yaw = column_scene(rng)
    top = structure_above((2.0, 1.0), (1.0, 0.8), yaw, 1.7, xyz)
    assert top is not None and abs(top - 3.1) < 0.03
    assert face_top((2.0, 1.0), (1.0, 0.8), yaw, 1.7, xyz) == (top, "structure above")


def test_the_columns_own_surface_and_a_nearby_wall_are_not_the_underside():
    rng = np.random.default_rng(1)
    xyz, yaw = column_scene(rng, cap_z=2.6, seen_up_to=2.6)
    # a box fitted 4 cm too narrow still keeps the column's surface out of the ring
    top = structure_above((2.0, 1.0), (0.92, 0.72), yaw, 1.2, xyz)
    assert top is not None and abs(top - 2.6) < 0.03


def test_no_structure_seen_leaves_the_column_points_top():
    rng = np.random.default_rng(2)
    xyz, yaw = column_scene(rng)
    no_cap = xyz[xyz[:, 2] < 2.0]  # the camera never looked above 2 m
    assert structure_above((2.0, 1.0), (1.0, 0.8), yaw, 1.7, no_cap) is None
    assert face_top((2.0, 1.0), (1.0, 0.8), yaw, 1.7, no_cap) == (1.7, "column points")
    assert structure_above((2.0, 1.0), (1.0, 0.8), yaw, 1.7, np.zeros((0, 3))) is None


def test_a_few_stray_points_are_not_a_surface():
    rng = np.random.default_rng(3)
    xyz, yaw = column_scene(rng)
    no_cap = xyz[xyz[:, 2] < 2.0]
    stray = np.array([[2.9, 1.0, 2.2], [1.2, 1.3, 2.5], [2.4, 1.9, 2.8]])
    params = FaceHeightParams(min_points=4)
    assert (
        structure_above((2.0, 1.0), (1.0, 0.8), yaw, 1.7, np.vstack([no_cap, stray]), params)
        is None
    )


def test_a_box_fitted_small_leaves_the_columns_surface_in_the_ring_but_not_as_the_underside():
    # the box is 0.3 m narrower than the column on each axis: the column's own surface above the
    # labelled part lies 0.15 m outside the fitted footprint, inside the ring, in every 5 cm band
    # from 1.6 m up; it is a wall (points right below it in the same cells), the cap is not
    rng = np.random.default_rng(4)
    xyz, yaw = column_scene(rng)
    small = (0.7, 0.5)
    top = structure_above((2.0, 1.0), small, yaw, 1.7, xyz)
    assert top is not None and abs(top - 3.1) < 0.03
    # the same check without the wall test finds the column's surface just above its top
    walls_allowed = FaceHeightParams(max_wall_share=1.0)
    wrong = structure_above((2.0, 1.0), small, yaw, 1.7, xyz, walls_allowed)
    assert wrong is not None and wrong < 1.8


def test_a_noisy_underside_is_read_at_its_centre_not_its_lower_tail():
    # an underside 4 m up seen from ~4 m: 5 cm depth noise; the lowest well-filled band holds the
    # lower tail of the surface, its median alone reads it several cm low
    rng = np.random.default_rng(5)
    xy = rng.uniform(-1.2, 1.2, (600, 2))
    xy = xy[np.max(np.abs(xy) - 0.5, axis=1) > 0.15]
    cap = np.column_stack([xy + 2.0, 4.0 + rng.normal(0.0, 0.05, len(xy))])
    top = structure_above((2.0, 2.0), (1.0, 1.0), 0.0, 1.7, cap)
    assert top is not None and abs(top - 4.0) < 0.015
    raw = structure_above((2.0, 2.0), (1.0, 1.0), 0.0, 1.7, cap, FaceHeightParams(refine_steps=0))
    assert raw is not None and raw < 4.0 - 0.05


def test_the_lower_edge_of_a_face_seen_in_two_parts_is_not_the_underside():
    # the level camera saw the column's surface up to 1 m, the lifted camera's tilted views from
    # 1.7 m up to the cap; the box fitted 0.3 m small keeps that surface in the ring, and the
    # upper part's lower edge at 1.7 m has nothing below it (viaduct_6, the columns at x = 9 m:
    # faces planned to 1.72-1.76 m). What goes on above it makes it a wall.
    rng = np.random.default_rng(6)
    xyz, yaw = column_scene(rng)
    seen = (xyz[:, 2] < 1.05) | (xyz[:, 2] > 1.65)
    xyz = xyz[seen]
    small = (0.7, 0.5)
    top = structure_above((2.0, 1.0), small, yaw, 0.95, xyz)
    assert top is not None and abs(top - 3.1) < 0.03
    # without the check above the band, the upper part's lower edge is taken for the underside
    no_check_above = FaceHeightParams(wall_above_m=0.0)
    wrong = structure_above((2.0, 1.0), small, yaw, 0.95, xyz, no_check_above)
    assert wrong is not None and abs(wrong - 1.7) < 0.06


def test_a_cap_with_a_beam_side_rising_from_its_edge_is_still_the_underside():
    # a 0.8 m wide cap beam over a 1 m column (viaduct_6): its sides rise 0.9 m from the
    # underside's long edges; only the cells of those edges have points above the underside
    rng = np.random.default_rng(7)
    pts = []
    for x in np.arange(-0.35, 0.36, 0.1):
        for y in np.arange(0.65, 1.3, 0.1):  # the underside beyond the column's +y face
            pts.append((x, y, 3.1))
        for y in np.arange(-1.3, -0.64, 0.1):
            pts.append((x, y, 3.1))
    for z in np.arange(3.15, 4.0, 0.1):  # the beam's sides
        for y in np.arange(-1.3, 1.31, 0.1):
            if abs(y) > 0.55:
                pts += [(-0.4, y, z), (0.4, y, z)]
    xyz = np.array(pts) + rng.normal(0.0, 0.01, (len(pts), 3))
    top = structure_above((0.0, 0.0), (1.0, 1.0), 0.0, 1.7, xyz)
    assert top is not None and abs(top - 3.1) < 0.03


def test_a_few_voxels_of_a_faces_upper_edge_are_not_a_surface():
    # five voxels of a face 10 cm in front of its plane at 1.7 m (depth bias at the range
    # limit), alone in their cells: below the default ``min_points``
    xyz = np.array([[-0.62, y, 1.7 + 0.01 * i] for i, y in enumerate(np.linspace(-0.4, 0.4, 5))])
    assert structure_above((0.0, 0.0), (1.0, 1.0), 0.0, 1.7, xyz) is None
    few = FaceHeightParams(min_points=4)
    found = structure_above((0.0, 0.0), (1.0, 1.0), 0.0, 1.7, xyz, few)
    assert found is not None and abs(found - 1.72) < 0.02
