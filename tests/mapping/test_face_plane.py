"""mapping.face_offset.measure_face_plane: a face's plane, ends and top from a depth image of a
ray-cast column box, against a believed face that is off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from mapping.coverage import camera_pose_on_floor
from mapping.face_offset import measure_face_plane

K = CameraIntrinsics.from_hfov(480, 270, math.radians(69.0))
"""A D435-like depth stream at a quarter of the inspection camera's width."""
T_BASE_CAM = np.array(
    [[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0]]
)
"""Optical frame 0.2 m above the base, looking along the base's x."""


def ray_cast(
    T: np.ndarray, box: tuple[float, float, float, float, float], cap: float | None = None
) -> np.ndarray:
    """Optical depth of an axis-aligned column box (x0, x1, y0, y1, top) on the floor z = 0,
    and, with ``cap``, a slab from ``box[4]`` to ``cap`` 0.4 m wider than the box on every side
    (what the column carries)."""
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1)
    d = rays.reshape(-1, 3) @ T[:3, :3].T
    o = T[:3, 3]
    best = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_floor = -o[2] / d[:, 2]
    best = np.where(s_floor > 0, np.minimum(best, s_floor), best)
    boxes = [(box[0], box[1], box[2], box[3], 0.0, box[4])]
    if cap is not None:
        boxes.append((box[0] - 0.4, box[1] + 0.4, box[2] - 0.4, box[3] + 0.4, box[4], cap))
    for x0, x1, y0, y1, z0, z1 in boxes:
        lo_b, hi_b = np.array([x0, y0, z0]), np.array([x1, y1, z1])
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (lo_b - o) / d, (hi_b - o) / d
        t_near = np.nanmax(np.minimum(t0, t1), axis=1)
        t_far = np.nanmin(np.maximum(t0, t1), axis=1)
        hit = (t_near <= t_far) & (t_near > 0)
        best = np.where(hit, np.minimum(best, t_near), best)
    depth = np.where(np.isfinite(best) & (best < 10.0), best, 0.0)
    return depth.reshape(K.height, K.width).astype(np.float32)


# the true column: 1 x 1 m centred at the origin, 3.1 m tall; its +x face is at x = 0.5
BOX = (-0.5, 0.5, -0.5, 0.5, 3.1)


def camera(standoff: float, lateral: float, tilt_deg: float, lift: float = 0.0) -> np.ndarray:
    T = T_BASE_CAM.copy()
    T[2, 3] += lift
    return camera_pose_on_floor(
        0.5 + standoff, lateral, math.pi, T, tilt_rad=math.radians(tilt_deg)
    )


@pytest.mark.parametrize("off", [-0.35, -0.1, 0.1, 0.35])
def test_a_face_off_along_its_normal_is_measured_where_depth_sees_it(off: float) -> None:
    T = camera(1.2, 0.0, 10.0)
    depth = ray_cast(T, BOX)
    # believed: the +x face, ``off`` m out of place along its normal (+x)
    got = measure_face_plane(depth, K, T, (0.5 + off, 0.0), (1.0, 0.0), 1.0, 1.8)
    assert got is not None
    assert got.offset_m == pytest.approx(-off, abs=0.01)
    assert got.cut == (False, False)
    assert got.ends(1.0) == pytest.approx((-0.5, 0.5), abs=0.03)


def test_a_face_off_along_it_and_fitted_too_wide_gets_its_centre_and_width() -> None:
    T = camera(1.5, 0.0, 5.0)
    depth = ray_cast(T, BOX)
    # believed 0.2 m out, 0.25 m to the side (along (-n_y, n_x) = +y) and 1.6 m wide
    got = measure_face_plane(depth, K, T, (0.7, 0.25), (1.0, 0.0), 1.6, 3.1)
    assert got is not None
    assert got.offset_m == pytest.approx(-0.2, abs=0.01)
    # the true ends, y = -0.5 and 0.5, 0.25 m below the believed centre along +y
    assert got.ends(1.6) == pytest.approx((-0.75, 0.25), abs=0.03)


def test_an_end_cut_by_the_image_border_stays_believed_unless_the_face_is_seen_past_it() -> None:
    T = camera(0.6, -0.45, 0.0)  # close, off to -y: the +y end (y = 0.5) leaves the image
    depth = ray_cast(T, BOX)
    # believed 1.8 m wide around y = -0.3 (ends at -1.2 and 0.6): the -y end is seen at -0.5
    got = measure_face_plane(depth, K, T, (0.5, -0.3), (1.0, 0.0), 1.8, 3.1)
    assert got is not None and got.cut == (False, True) and got.seen_m is not None
    border = got.seen_m[1]
    assert border < 0.9  # the image shows the face only to its border, short of 0.9
    # the seen end at -0.5 (0.2 along from the believed centre); the cut one stays at 0.6
    assert got.ends(1.8) == pytest.approx((-0.2, 0.9), abs=0.03)
    # believed narrower than the face is seen: the cut end goes out to the border
    narrow = measure_face_plane(depth, K, T, (0.5, -0.3), (1.0, 0.0), 0.4, 3.1)
    assert narrow is not None
    assert narrow.ends(0.4) == pytest.approx((-0.2, border), abs=0.03)


def test_the_top_seen_runs_past_a_face_believed_too_low_and_stops_at_the_cap() -> None:
    T = camera(1.2, 0.0, 45.0, lift=1.35)
    depth = ray_cast(T, BOX, cap=4.0)
    got = measure_face_plane(depth, K, T, (0.5, 0.0), (1.0, 0.0), 1.0, 1.75)
    assert got is not None
    assert got.offset_m == pytest.approx(0.0, abs=0.01)
    assert 2.9 <= got.top_m <= 3.12  # the face's top (3.1 m) under the cap, not the believed 1.75
    assert not got.top_cut  # the cap is in the image above it


def test_a_face_running_to_the_images_upper_border_is_cut_there() -> None:
    T = camera(1.2, 0.0, -10.0, lift=1.35)  # 1.55 m up, looking down: the face's foot and middle
    depth = ray_cast(T, BOX, cap=4.0)
    got = measure_face_plane(depth, K, T, (0.5, 0.0), (1.0, 0.0), 1.0, 1.7)
    assert got is not None and got.top_cut
    # the upper border's ray, 10 deg down plus half the 41 deg vertical field of view up
    half_v = math.atan(K.cy / K.fy)
    expected = 1.55 + 1.2 * math.tan(half_v - math.radians(10.0))
    assert got.top_m == pytest.approx(expected, abs=0.05)


def test_no_face_in_view_measures_nothing() -> None:
    T = camera_pose_on_floor(3.0, 0.0, 0.0, T_BASE_CAM)  # looking away from the column
    depth = ray_cast(T, BOX)
    assert measure_face_plane(depth, K, T, (0.5, 0.0), (1.0, 0.0), 1.0, 3.1) is None
