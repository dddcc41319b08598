"""Depth voxels of a frame tilted up at a cap beam: the face height from them, and what they leave
out (the grid's live layer)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from core.labels import Label
from mapping.dense import DepthPoints
from mapping.face_height import face_top, structure_above
from robots.spec import TurtleBot3Spec

COLUMN_XY = (3.0, 0.0)
COLUMN_SIZE = (1.0, 1.0)
CAP_Z = 3.1
"""A 1 x 1 m column at (3, 0) under a 3 x 2 m cap beam whose underside is 3.1 m up."""
CAP_HALF = (1.0, 1.5)
K = CameraIntrinsics.from_hfov(320, 240, math.radians(60.0))


def render_depth(T_map_cam: np.ndarray) -> np.ndarray:
    """(H, W) optical-axis depth (m) of the column's four faces (up to the cap), the cap's
    underside and the floor, seen from ``T_map_cam`` (0 where a ray hits nothing)."""
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(np.float64)
    rays_cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], -1)  # z = 1
    d = rays_cam @ T_map_cam[:3, :3].T  # map-frame ray per unit optical depth
    o = T_map_cam[:3, 3]
    best = np.full(u.shape, np.inf)

    def hit(axis: int, value: float, inside) -> None:
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (value - o[axis]) / d[..., axis]
        p = o + s[..., None] * d
        ok = (s > 0) & inside(p) & (s < best)
        best[ok] = s[ok]

    cx, cy = COLUMN_XY
    hx, hy = COLUMN_SIZE[0] / 2, COLUMN_SIZE[1] / 2
    hit(
        2,
        CAP_Z,
        lambda p: (abs(p[..., 0] - cx) <= CAP_HALF[0]) & (abs(p[..., 1] - cy) <= CAP_HALF[1]),
    )
    hit(2, 0.0, lambda p: np.ones(p.shape[:-1], bool))
    for sgn in (-1, 1):
        hit(0, cx + sgn * hx, lambda p: (abs(p[..., 1] - cy) <= hy) & (p[..., 2] <= CAP_Z))
        hit(1, cy + sgn * hy, lambda p: (abs(p[..., 0] - cx) <= hx) & (p[..., 2] <= CAP_Z))
    return np.where(np.isfinite(best), best, 0.0).astype(np.float32)


def camera(x: float, tilt_rad: float) -> np.ndarray:
    """The burger's camera at (x, 0) facing +x (the column's -x face) at the head angle."""
    T_map_base = np.eye(4)
    T_map_base[:2, 3] = (x, 0.0)
    return T_map_base @ TurtleBot3Spec.burger().camera.T_base_cam(tilt_rad)


def observe(dense: DepthPoints, T_map_cam: np.ndarray, live: bool = True) -> None:
    depth = render_depth(T_map_cam)
    labels = np.full(depth.shape, int(Label.COLUMN), np.uint8)
    dense.observe(depth, labels, T_map_cam, K, live=live)


def test_a_tilted_frame_of_the_cap_underside_gives_the_face_height():
    dense = DepthPoints()
    # standing 1.3 m off the -x face, the head 30 deg up (a view of the face's upper part)
    observe(dense, camera(COLUMN_XY[0] - 0.5 - 1.3, math.radians(30.0)), live=False)
    xyz = dense.points()[1]
    top = structure_above(COLUMN_XY, COLUMN_SIZE, 0.0, 1.7, xyz)
    assert top is not None and abs(top - CAP_Z) < 0.05
    assert face_top(COLUMN_XY, COLUMN_SIZE, 0.0, 1.7, xyz)[1] == "structure above"


@pytest.mark.parametrize("standoff_m", [0.5, 1.3, 2.5])
def test_level_frames_do_not_see_the_underside(standoff_m: float):
    dense = DepthPoints()
    observe(dense, camera(COLUMN_XY[0] - 0.5 - standoff_m, 0.0))
    xyz = dense.points()[1]
    assert len(xyz) > 0 and xyz[:, 2].max() < 2.0
    assert structure_above(COLUMN_XY, COLUMN_SIZE, 0.0, 1.2, xyz) is None
    assert face_top(COLUMN_XY, COLUMN_SIZE, 0.0, 1.2, xyz) == (1.2, "column points")


def test_a_frame_not_live_keeps_the_live_layer_of_the_last_live_frame():
    dense = DepthPoints()
    T_level = camera(1.2, 0.0)
    observe(dense, T_level)
    level_live = dense.last_xyz.copy()
    assert len(level_live) > 0 and level_live[:, 2].max() < 1.0
    n_level = len(dense)
    observe(dense, camera(1.2, math.radians(40.0)), live=False)
    assert len(dense) > n_level  # the tilted frame's voxels are in the map ...
    np.testing.assert_array_equal(dense.last_xyz, level_live)  # ... not in the live layer
    observe(dense, camera(1.2, math.radians(40.0)))  # the same frame, live
    assert dense.last_xyz[:, 2].max() > 3.0
