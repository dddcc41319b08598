"""perception.image_quality.face_in_depth: a depth image against the face a view was planned
for, judged on the face's own pixels (a view of the top of a face has the cap in it too)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.image_quality import face_in_depth
from robots.spec import TurtleBot3Spec
from tests.mapping.test_dense_overhead import CAP_Z, COLUMN_XY, K, render_depth

FACE = ((COLUMN_XY[0] - 0.5, 0.0), (-1.0, 0.0), 1.0, 0.0, CAP_Z)
"""The -x face of the 1 x 1 m column at (3, 0), from the floor to the cap's underside."""


def _camera(x: float, tilt_deg: float, lift_m: float = 1.35) -> np.ndarray:
    """The inspection camera of a burger at (x, 0) facing +x, lifted ``lift_m``, tilted."""
    spec = TurtleBot3Spec.burger().with_lift()
    T = np.eye(4)
    T[:2, 3] = (x, 0.0)
    return T @ spec.T_base_inspection(math.radians(tilt_deg), lift_m)


def test_a_view_of_the_faces_top_agrees_although_the_cap_fills_part_of_it() -> None:
    T = _camera(COLUMN_XY[0] - 0.5 - 1.3 - 0.04, 30.0)  # 1.3 m off, 1.55 m up, 30 deg up
    depth = render_depth(T)
    seen = face_in_depth(depth, K, T, *FACE)
    # the top rows show the cap's underside (nearer than the face's plane would be there)
    assert 0.3 < seen.in_view < 0.95
    assert seen.agree == pytest.approx(1.0, abs=0.02)


def test_a_face_elsewhere_than_planned_disagrees_and_a_face_out_of_view_is_not_in_view() -> None:
    T = _camera(COLUMN_XY[0] - 0.5 - 1.3 - 0.04, 0.0)
    depth = render_depth(T)
    assert face_in_depth(depth, K, T, *FACE).agree == pytest.approx(1.0, abs=0.02)
    # planned 0.4 m nearer than the face is: 1.3 m measured against 0.9 m predicted
    (cx, cy), n, w, z0, z1 = FACE
    wrong = face_in_depth(depth, K, T, (cx - 0.4, cy), n, w, z0, z1)
    assert wrong.agree < 0.05
    # looking away (turned 180 deg): the face is behind the camera
    back = T.copy()
    back[:3, :3] = np.diag([-1.0, 1.0, -1.0]) @ T[:3, :3]
    assert face_in_depth(depth, K, back, *FACE).in_view == 0.0
