"""Round columns in the map: the circle fit (hand-made arcs), the box-or-cylinder decision on
synthetic SLAM-like points (partial views, noise, outliers), round boxes' footprint and their
quadrant goals at the stand-off from the curved surface."""

from __future__ import annotations

import numpy as np
import pytest

from mapping.boxes import Box, fit_box
from mapping.cylinder import (
    CircleParams,
    arc_span,
    fit_circle,
    harmonic_rms,
    is_round,
    rect_residuals,
)
from mapping.goals import face_goals
from mapping.parametric_map import ParametricMap
from mapping.synthetic import TrueColumn, sample_column, visible_faces


def sample_cylinder(
    center_xy: tuple[float, float],
    radius: float,
    viewpoints_xy: list[tuple[float, float]],
    rng: np.random.Generator,
    density_per_m2: float = 150.0,
    noise_m: float = 0.01,
    z_visible_m: float = 2.5,
) -> np.ndarray:
    """(N, 3) points on the part of a cylinder's side some viewpoint sees, with noise."""
    c = np.asarray(center_xy, float)
    n = rng.poisson(density_per_m2 * 2 * np.pi * radius * z_visible_m)
    a = rng.uniform(0, 2 * np.pi, n)
    normal = np.column_stack([np.cos(a), np.sin(a)])
    xy = c + radius * normal
    seen = np.zeros(n, bool)
    for vp in viewpoints_xy:
        seen |= np.einsum("ij,ij->i", np.asarray(vp, float) - xy, normal) > 0.0
    pts = np.column_stack([xy[seen], rng.uniform(0, z_visible_m, int(seen.sum()))])
    return pts + rng.normal(0.0, noise_m, pts.shape)


def _outliers(rng: np.random.Generator, n: int, centre: tuple[float, float]) -> np.ndarray:
    lo = np.array([centre[0] - 0.8, centre[1] - 0.8, 0.0])
    return lo + rng.uniform(0, 1, (n, 3)) * [1.6, 1.6, 2.5]


def test_fit_circle_exact_arc_and_arc_span() -> None:
    a = np.linspace(0.0, np.pi / 2, 40)  # a quarter of a 0.3 m circle about (1, 2)
    xy = np.column_stack([1 + 0.3 * np.cos(a), 2 + 0.3 * np.sin(a)])
    fit = fit_circle(xy)
    assert fit is not None
    np.testing.assert_allclose(fit.center_xy, [1.0, 2.0], atol=1e-6)
    assert fit.radius_m == pytest.approx(0.3, abs=1e-6) and fit.rms_m < 1e-6
    assert fit.arc_rad == pytest.approx(np.pi / 2, abs=1e-6)
    assert arc_span(np.deg2rad([350.0, 10.0, 20.0])) == pytest.approx(np.deg2rad(30.0))
    assert arc_span(np.array([0.0])) == 0.0


def test_fit_circle_rejects_a_line_and_too_few_points() -> None:
    line = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])
    assert fit_circle(line) is None  # collinear: no circle (or one far too large)
    assert fit_circle(line[:5]) is None


def test_rect_residuals_hand_computed() -> None:
    # a 2 x 1 rectangle at the origin: (1.5, 0) is 0.5 outside, (0, 0.25) 0.25 inside, the
    # corner is on it; turned by 90 degrees (0, 1.5) is 0.5 outside
    xy = np.array([[1.5, 0.0], [0.0, 0.25], [1.0, 0.5]])
    np.testing.assert_allclose(rect_residuals(xy, np.zeros(2), np.array([2.0, 1.0]), 0.0),
                               [0.5, 0.25, 0.0], atol=1e-12)  # fmt: skip
    r = rect_residuals(np.array([[0.0, 1.5]]), np.zeros(2), np.array([2.0, 1.0]), np.pi / 2)
    assert r[0] == pytest.approx(0.5)


@pytest.mark.parametrize(
    "views",
    [
        [(3.5, -1.0)],  # one view from 1.5 m: about 140 degrees of the surface
        [(3.5, -1.0), (2.0, 0.6)],  # two views, a quarter turn apart
        [(0.6, -2.2)],
    ],
)
def test_a_0_6_m_cylinder_is_round_and_its_radius_within_2_cm(views) -> None:
    rng = np.random.default_rng(4)
    pts = sample_cylinder((2.0, -1.0), 0.3, views, rng)
    pts = np.vstack([pts, _outliers(rng, len(pts) // 20, (2.0, -1.0))])  # 5 % stray points
    box = fit_box(pts, viewpoint_xy=np.array(views[0]))
    assert box is not None and box.shape == "round" and box.round
    assert box.size[0] == box.size[1]
    assert box.size[0] / 2 == pytest.approx(0.3, abs=0.02)
    np.testing.assert_allclose(box.center_xy, [2.0, -1.0], atol=0.03)
    assert box.yaw_rad == 0.0  # the quadrants follow the map's axes
    assert box.z_min == pytest.approx(0.0, abs=0.1) and box.height > 2.0


@pytest.mark.parametrize("views", [[(3.5, -1.0)], [(3.3, 0.3)], [(3.3, 0.3), (0.7, -2.3)]])
def test_a_0_6_m_square_stays_a_box(views) -> None:
    rng = np.random.default_rng(5)
    col = TrueColumn(2.0, -1.0, 0.6, 0.6, 0.0)
    vps = np.array(views, float)
    pts = sample_column(col, visible_faces(col, vps), rng)
    pts = np.vstack([pts, _outliers(rng, len(pts) // 20, (2.0, -1.0))])
    box = fit_box(pts, viewpoint_xy=vps[0])
    assert box is not None and box.shape == "box"
    np.testing.assert_allclose(box.center_xy, [2.0, -1.0], atol=0.15)  # stray points pull it


def test_a_rectangle_and_a_skewed_square_stay_boxes() -> None:
    rng = np.random.default_rng(6)
    for col in (TrueColumn(0, 0, 1.0, 0.6, 0.3), TrueColumn(0, 0, 0.6, 0.6, 0.6)):
        vps = np.array([[2.0, 1.5], [-2.0, -1.5]])
        box = fit_box(sample_column(col, visible_faces(col, vps), rng), viewpoint_xy=vps[0])
        assert box is not None and box.shape == "box"


def test_is_round_needs_an_arc_and_no_corners() -> None:
    a = np.linspace(0.0, np.deg2rad(40.0), 60)  # a narrow arc: a flat face looks like it
    xy = np.column_stack([0.3 * np.cos(a), 0.3 * np.sin(a)])
    fit = fit_circle(xy)
    assert fit is not None and not is_round(xy, fit, None)
    rng = np.random.default_rng(1)
    a = rng.uniform(0.0, np.pi, 300)
    xy = np.column_stack([0.3 * np.cos(a), 0.3 * np.sin(a)]) + rng.normal(0, 0.01, (300, 2))
    fit = fit_circle(xy)
    assert fit is not None and is_round(xy, fit, None)
    circle_rms, noise_rms = harmonic_rms(xy, fit)
    assert circle_rms == pytest.approx(noise_rms, rel=0.1)
    # half the outline of a 0.6 m square, as noisy: the circle leaves a 4x-direction pattern
    t = rng.uniform(-0.3, 0.3, 300)
    sq = np.vstack([np.column_stack([t[:150], np.full(150, 0.3)]),
                    np.column_stack([np.full(150, 0.3), t[150:]])])  # fmt: skip
    sq += rng.normal(0, 0.01, sq.shape)
    fit = fit_circle(sq)
    assert fit is not None
    circle_rms, noise_rms = harmonic_rms(sq, fit)
    assert circle_rms > 1.5 * noise_rms and not is_round(sq, fit, None)


def test_round_box_footprint_and_quadrant_goals_from_the_surface() -> None:
    box = Box(np.array([1.0, 2.0]), np.array([0.6, 0.6]), 0.0, 0.0, 3.0, 500, shape="round")
    # (1.3, 2.3) is inside the bounding square but 0.124 m outside the circle
    assert not box.contains_xy(np.array([[1.3, 2.3]]))[0]
    assert box.contains_xy(np.array([[1.3, 2.3]]), margin_m=0.13)[0]
    assert box.distance_xy(np.array([[1.0, 3.0]]))[0] == pytest.approx(0.7)
    assert box.distance_xy(np.array([[1.1, 2.1]]))[0] == 0.0
    goals = face_goals(1, box, standoff_m=0.8)
    expect = [(2.1, 2.0), (1.0, 3.1), (-0.1, 2.0), (1.0, 0.9)]  # 0.3 + 0.8 from the centre
    for g, (x, y) in zip(goals, expect):
        assert (g.x, g.y) == pytest.approx((x, y)) and g.valid
        assert g.standoff_m == pytest.approx(0.8)  # from the curved surface
    assert box.aligned_to(1.4).shape == "round"


def test_round_columns_in_the_map_json() -> None:
    m = ParametricMap()
    round_box = Box(np.array([1.0, 2.0]), np.array([0.6, 0.6]), 0.0, 0.0, 3.0, 500, shape="round")
    square = Box(np.array([4.0, 2.0]), np.array([0.6, 0.6]), 0.1, 0.0, 3.0, 500)
    assert m.offer(1, round_box) and m.offer(2, square)
    cols = m.to_json()["columns"]
    assert [c["shape"] for c in cols] == ["round", "box"]
    assert cols[0]["size"] == [0.6, 0.6] and cols[0]["yaw"] == 0.0
    # a refit that turns the box round replaces it, however alike the sizes
    assert m.offer(2, Box(np.array([4.0, 2.0]), np.array([0.62, 0.62]), 0.0, 0.0, 3.0, 500,
                          shape="round"))  # fmt: skip
    assert m.get(2).box.round


def test_a_well_tracked_cylinder_with_drift_between_views_stays_round() -> None:
    """2 mm of noise, four views each shifted by a few millimetres (SLAM drift): the circle
    leaves 1.1-1.4x the harmonic fit's residual, a pattern of millimetres, not corners."""
    rng = np.random.default_rng(1)
    views = [(1.5, 0.0), (0.0, 1.5), (-1.5, 0.0), (0.0, -1.5)]
    pts = np.vstack(
        [sample_cylinder((0, 0), 0.5, [v], rng, noise_m=0.002) + np.r_[rng.normal(0, 0.006, 2), 0]
         for v in views]
    )  # fmt: skip
    fit = fit_circle(pts[:, :2])
    assert fit is not None
    circle_rms, noise_rms = harmonic_rms(pts[:, :2], fit)
    assert circle_rms > 1.12 * noise_rms  # the ratio alone would call it a polygon
    assert not is_round(pts[:, :2], fit, None, CircleParams(shape_floor_m=0.0))
    box = fit_box(pts)
    assert box is not None and box.round and box.size[0] / 2 == pytest.approx(0.5, abs=0.02)
