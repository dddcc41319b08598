"""Footprint geometry: rectangles, circles, separating-axis overlap, containment."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.geometry import (
    circle_polygon,
    point_in_polygon,
    polygon_gap,
    polygons_overlap,
    rect_corners,
)


def test_rect_corners_yawed() -> None:
    c = rect_corners(1.0, 2.0, 2.0, 1.0, math.pi / 2)
    # extent 2 along the yawed x axis = world y
    np.testing.assert_allclose(c.min(0), [0.5, 1.0], atol=1e-12)
    np.testing.assert_allclose(c.max(0), [1.5, 3.0], atol=1e-12)


def test_overlap_touching_and_separated() -> None:
    a = rect_corners(0.0, 0.0, 1.0, 1.0, 0.0)
    assert polygons_overlap(a, rect_corners(0.9, 0.0, 1.0, 1.0, 0.0))
    assert not polygons_overlap(a, rect_corners(1.0, 0.0, 1.0, 1.0, 0.0))  # touching
    # a diamond whose corner points at the square's corner: separated along the diagonal
    diamond = rect_corners(1.3, 1.3, 0.5, 0.5, math.pi / 4)
    assert not polygons_overlap(a, diamond)
    assert not polygons_overlap(a, rect_corners(1.0, 1.0, 0.5, 0.5, math.pi / 4))  # separated
    assert polygons_overlap(a, rect_corners(0.6, 0.6, 0.5, 0.5, math.pi / 4))


def test_circle_polygon_is_conservative() -> None:
    poly = circle_polygon(0.0, 0.0, 1.0, 8)
    # circumscribed: every edge midpoint lies on the circle
    mids = (poly + np.roll(poly, -1, axis=0)) / 2
    np.testing.assert_allclose(np.linalg.norm(mids, axis=1), 1.0, atol=1e-12)
    assert point_in_polygon(np.array([0.99, 0.0]), poly)
    assert not point_in_polygon(np.array([1.2, 0.0]), poly)


def test_polygon_gap_hand_computed() -> None:
    a = rect_corners(0.0, 0.0, 1.0, 1.0, 0.0)
    assert polygon_gap(a, rect_corners(3.0, 0.0, 1.0, 1.0, 0.0)) == pytest.approx(2.0)
    assert polygon_gap(a, rect_corners(2.5, 2.5, 1.0, 1.0, 0.0)) == pytest.approx(
        math.sqrt(2) * 1.5
    )
    assert polygon_gap(a, rect_corners(0.5, 0.0, 1.0, 1.0, 0.0)) == 0.0
