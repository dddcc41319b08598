"""Planar geometry of footprints: rectangles, circles as polygons, overlap and containment."""

from __future__ import annotations

import math

import numpy as np


def rect_corners(x: float, y: float, sx: float, sy: float, yaw_rad: float) -> np.ndarray:
    """(4, 2) corners, counter-clockwise, of a rectangle of extents (sx, sy) at (x, y), yawed."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64) * [sx / 2, sy / 2]
    R = np.array([[c, -s], [s, c]])
    return local @ R.T + [x, y]


def circle_polygon(x: float, y: float, r: float, n: int = 24) -> np.ndarray:
    """(n, 2) polygon circumscribing a circle of radius ``r`` (conservative for overlaps)."""
    a = np.arange(n) * 2 * math.pi / n
    rr = r / math.cos(math.pi / n)
    return np.stack([x + rr * np.cos(a), y + rr * np.sin(a)], axis=-1)


def polygons_overlap(a: np.ndarray, b: np.ndarray, tol_m: float = 1e-6) -> bool:
    """Separating-axis test for two convex polygons (N, 2), (M, 2); touching is not overlap."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=-1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.max(0) <= pb.min(0) + tol_m) | (pb.max(0) <= pa.min(0) + tol_m)):
            return False
    return True


def point_in_polygon(p: np.ndarray, poly: np.ndarray, tol_m: float = 1e-6) -> bool:
    """Whether a point lies inside a convex counter-clockwise polygon (with tolerance)."""
    edges = np.roll(poly, -1, axis=0) - poly
    rel = p - poly
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    lengths = np.linalg.norm(edges, axis=1)
    return bool(np.all(cross >= -tol_m * lengths))


def point_polygon_distance(P: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from points (N, 2) to a convex counter-clockwise polygon (0 inside)."""
    d = np.full(len(P), np.inf)
    inside = np.ones(len(P), bool)
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        e = b - a
        t = np.clip(((P - a) @ e) / (e @ e), 0, 1)
        d = np.minimum(d, np.linalg.norm(P - (a + t[:, None] * e), axis=1))
        inside &= (e[0] * (P[:, 1] - a[1]) - e[1] * (P[:, 0] - a[0])) >= 0
    return np.where(inside, 0.0, d)


def polygon_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two convex polygons (0 when they touch or overlap)."""
    if polygons_overlap(a, b):
        return 0.0
    return float(min(point_polygon_distance(a, b).min(), point_polygon_distance(b, a).min()))
