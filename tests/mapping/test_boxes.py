"""Vertical box fit: hand-computed boxes, partial views, degenerate input, random boxes."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mapping.boxes import Box, BoxParams, dominant_yaw, estimate_normals, fit_box
from mapping.synthetic import TrueColumn, sample_column


def _yaw_err_deg(a: float, b: float) -> float:
    """Yaw difference modulo 90 degrees (a square's yaw is defined only that far)."""
    d = (a - b + np.pi / 4) % (np.pi / 2) - np.pi / 4
    return float(abs(np.rad2deg(d)))


def _grid_face_points(width: float, depth: float, step: float = 0.05) -> np.ndarray:
    """Noise-free points on the four faces of an axis-aligned box at the origin, z in [0, 2]."""
    pts = []
    zs = np.arange(0.0, 2.0 + 1e-9, step)
    for x in np.arange(-width / 2, width / 2 + 1e-9, step):
        for z in zs:
            pts += [(x, depth / 2, z), (x, -depth / 2, z)]
    for y in np.arange(-depth / 2, depth / 2 + 1e-9, step):
        for z in zs:
            pts += [(width / 2, y, z), (-width / 2, y, z)]
    return np.array(pts)


def test_axis_aligned_box_from_exact_points():
    # A 1.0 x 0.6 box, faces sampled every 5 cm: the fit returns the box itself.
    box = fit_box(_grid_face_points(1.0, 0.6))
    assert box is not None
    box = box.aligned_to(0.0)
    np.testing.assert_allclose(box.center_xy, [0.0, 0.0], atol=1e-3)
    np.testing.assert_allclose(box.size, [1.0, 0.6], atol=0.02)
    assert abs(np.rad2deg(box.yaw_rad)) < 0.5
    assert box.z_min == pytest.approx(0.0, abs=0.03) and box.z_max == pytest.approx(2.0, abs=0.03)
    assert box.observed == (True, True)


def test_rotated_translated_box_with_noise():
    rng = np.random.default_rng(3)
    col = TrueColumn(x=4.0, y=-2.5, width=1.2, depth=0.7, yaw_rad=np.deg2rad(37.0))
    box = fit_box(sample_column(col, [0, 1, 2, 3], rng, noise_m=0.01))
    assert box is not None
    box = box.aligned_to(col.yaw_rad)
    assert np.hypot(*(box.center_xy - [4.0, -2.5])) < 0.01
    np.testing.assert_allclose(box.size, [1.2, 0.7], rtol=0.03)
    assert _yaw_err_deg(box.yaw_rad, col.yaw_rad) < 0.5


def test_two_adjacent_faces_give_the_whole_box():
    # Only +x and +y faces seen (an L in plan view): both extents are still measured.
    rng = np.random.default_rng(4)
    col = TrueColumn(x=0.0, y=0.0, width=1.0, depth=0.8, yaw_rad=0.3)
    box = fit_box(sample_column(col, [0, 1], rng))
    assert box is not None
    box = box.aligned_to(col.yaw_rad)
    assert box.observed == (True, True)
    assert np.hypot(*box.center_xy) < 0.02
    np.testing.assert_allclose(box.size, [1.0, 0.8], rtol=0.04)


def test_lone_face_is_square_filled_behind_the_face_from_the_viewpoint():
    # Face +x of an axis-aligned 0.8 x 0.8 column at the origin, seen from (3, 0).
    rng = np.random.default_rng(5)
    col = TrueColumn(x=0.0, y=0.0, width=0.8, depth=0.8, yaw_rad=0.0)
    pts = sample_column(col, [0], rng, noise_m=0.005)
    assert fit_box(pts) is None  # which side the body is on is unknown
    box = fit_box(pts, viewpoint_xy=np.array([3.0, 0.0]))
    assert box is not None
    box = box.aligned_to(0.0)
    assert box.observed == (False, True)
    np.testing.assert_allclose(box.size, [0.8, 0.8], rtol=0.04)
    # Face at x = 0.4; the square body lies on the far side: centre x = 0.4 - 0.4 = 0.
    np.testing.assert_allclose(box.center_xy, [0.0, 0.0], atol=0.03)
    behind = fit_box(pts, viewpoint_xy=np.array([-3.0, 0.0]))
    assert behind is not None and behind.center_xy[0] == pytest.approx(0.8, abs=0.03)


def test_a_face_seen_square_on_with_grazing_glimpses_of_its_sides_is_square_filled():
    # the fault benchmark's across-the-viaduct view: the +y face of a 1 m column, plus a few
    # points of the two side faces seen edge-on near the front corners (12 cm deep); their
    # spread is not the column's depth (it measured 1.16 x 0.12 m: "too_small")
    rng = np.random.default_rng(7)
    col = TrueColumn(x=4.5, y=-2.5, width=1.0, depth=1.0, yaw_rad=0.0)
    front = sample_column(col, [1], rng, density_per_m2=400.0, noise_m=0.005)
    sides = []
    for x in (-0.5, 0.5):
        n = 30
        sides.append(
            np.stack([np.full(n, 4.5 + x), rng.uniform(-2.12, -2.0, n), rng.uniform(0, 2, n)], 1)
        )
    pts = np.concatenate([front, *sides])
    box = fit_box(pts, viewpoint_xy=np.array([4.5, 0.2]))
    assert box is not None
    box = box.aligned_to(0.0)
    assert box.observed == (True, False)
    np.testing.assert_allclose(box.size, [1.0, 1.0], rtol=0.04)
    np.testing.assert_allclose(box.center_xy, [4.5, -2.5], atol=0.03)  # behind the face
    # seen well (a third of the front face's points), the same sides do measure the depth
    deep = [
        np.stack([np.full(60, 4.5 + x), rng.uniform(-3.0, -2.0, 60), rng.uniform(0, 2, 60)], 1)
        for x in (-0.5, 0.5)
    ]
    both = fit_box(np.concatenate([front, *deep]), viewpoint_xy=np.array([4.5, 0.2]))
    assert both is not None and both.aligned_to(0.0).observed == (True, True)


def test_paper_aspect_rule_squares_boxes_below_two_to_one():
    pts = _grid_face_points(1.0, 0.6)
    square = fit_box(pts, BoxParams(square_below_aspect=2.0))
    assert square is not None
    np.testing.assert_allclose(square.size, [1.0, 1.0], atol=0.02)
    slab = fit_box(_grid_face_points(1.5, 0.5), BoxParams(square_below_aspect=2.0))
    assert slab is not None and min(slab.size) == pytest.approx(0.5, abs=0.02)


def test_box_geometry_hand_computed():
    # Yaw 90 deg: the box's +x axis is the map's +y; size [2, 1] along / across.
    box = Box(
        center_xy=np.array([1.0, 2.0]),
        size=np.array([2.0, 1.0]),
        yaw_rad=np.pi / 2,
        z_min=0.0,
        z_max=3.0,
    )
    np.testing.assert_allclose(box.face_normal(0), [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(box.face_center(0), [1.0, 3.0], atol=1e-12)  # 2 + 2/2
    np.testing.assert_allclose(box.face_center(1), [0.5, 2.0], atol=1e-12)  # 1 - 1/2
    np.testing.assert_allclose(box.face_center(3), [1.5, 2.0], atol=1e-12)
    assert box.contains_xy(np.array([[1.4, 2.9]]))[0]
    assert not box.contains_xy(np.array([[1.6, 2.0]]))[0]
    np.testing.assert_allclose(box.distance_xy(np.array([[1.0, 4.0], [2.5, 2.0]])), [1.0, 1.0])
    assert box.height == 3.0 and box.area() == 2.0


def test_aligned_to_keeps_the_physical_faces():
    box = Box(np.array([0.0, 0.0]), np.array([2.0, 1.0]), 0.0, 0.0, 1.0)
    turned = box.aligned_to(np.pi / 2)
    assert turned.yaw_rad == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(turned.size, [1.0, 2.0])
    corners = {tuple(np.round(c, 9)) for c in box.corners_xy()}
    assert corners == {tuple(np.round(c, 9)) for c in turned.corners_xy()}
    # Face 0 of the turned box (+y of the map) is face 1 of the original one.
    np.testing.assert_allclose(turned.face_center(0), box.face_center(1), atol=1e-12)
    assert box.aligned_to(0.2) is box


def test_normals_of_a_plane_and_dominant_yaw():
    rng = np.random.default_rng(0)
    # Points on the vertical plane x cos(20) + y sin(20) = 0.
    t, z = rng.uniform(-1, 1, 300), rng.uniform(0, 2, 300)
    a = np.deg2rad(20.0)
    pts = np.column_stack([-np.sin(a) * t, np.cos(a) * t, z])
    normals = estimate_normals(pts)
    assert np.all(np.abs(normals @ [np.cos(a), np.sin(a), 0.0]) > 0.999)
    assert np.rad2deg(dominant_yaw(normals)) == pytest.approx(20.0, abs=0.5)
    assert dominant_yaw(np.tile([0.0, 0.0, 1.0], (50, 1))) is None  # only floor-like normals


@pytest.mark.parametrize(
    "points",
    [
        np.zeros((0, 3)),
        np.full((100, 3), np.nan),
        np.random.default_rng(1).normal(size=(10, 3)),  # too few
        np.column_stack([np.zeros(200), np.zeros(200), np.linspace(0, 3, 200)]),  # vertical line
        np.column_stack([np.linspace(0, 1, 200), np.linspace(0, 2, 200), np.zeros(200)]),  # line
        np.ones((500, 3)),  # one point repeated
        np.column_stack([np.random.default_rng(2).uniform(0, 3, (400, 2)), np.zeros(400)]),  # floor
    ],
    ids=["empty", "nan", "few", "vertical_line", "collinear", "repeated", "floor"],
)
def test_degenerate_input_gives_no_box(points):
    assert fit_box(points) is None


def test_nan_rows_are_dropped_not_fatal():
    rng = np.random.default_rng(6)
    pts = sample_column(TrueColumn(0, 0, 1.0, 1.0, 0.1), [0, 1, 2, 3], rng)
    pts[::7] = np.nan
    box = fit_box(pts)
    assert box is not None and np.all(np.isfinite(box.center_xy))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=st.floats(-10, 10),
    y=st.floats(-10, 10),
    width=st.floats(0.4, 1.6),
    depth=st.floats(0.4, 1.6),
    yaw=st.floats(-np.pi, np.pi),
    first_face=st.integers(0, 3),
    n_faces=st.integers(2, 4),
    noise=st.floats(0.0, 0.01),
    seed=st.integers(0, 10_000),
)
def test_random_partial_noisy_boxes(x, y, width, depth, yaw, first_face, n_faces, noise, seed):
    """Two to four consecutive faces seen, 1 cm noise, 3 % outliers: centimetre boxes."""
    rng = np.random.default_rng(seed)
    col = TrueColumn(x, y, width, depth, yaw)
    faces = [(first_face + i) % 4 for i in range(n_faces)]
    pts = sample_column(col, faces, rng, density_per_m2=200.0, noise_m=noise)
    n_out = len(pts) * 3 // 100
    out = np.column_stack([rng.uniform(-0.2, 0.2, (n_out, 2)) + [x, y], rng.uniform(0, 2.5, n_out)])
    box = fit_box(np.concatenate([pts, out]))
    assert box is not None
    box = box.aligned_to(yaw)
    assert _yaw_err_deg(box.yaw_rad, yaw) < 2.0
    assert np.hypot(box.center_xy[0] - x, box.center_xy[1] - y) < 0.04
    np.testing.assert_allclose(box.size, [width, depth], rtol=0.06)
