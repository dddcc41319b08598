"""robots.spec: the camera mast raises the one optical centre, keeps the rest of the robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.spec import MAX_CAMERA_MAST_M, TiltHead, TurtleBot3Spec


def test_a_mast_raises_the_camera_mount_and_nothing_else() -> None:
    base = TurtleBot3Spec.burger()
    mast = base.with_mast(1.0)
    assert base.camera.z_m == pytest.approx(0.20)
    assert mast.camera.z_m == pytest.approx(1.20)
    assert (mast.camera.x_m, mast.camera.y_m, mast.camera.pitch_rad) == (0.04, 0.0, 0.0)
    # the rest of the robot is the same robot
    assert mast.footprint_radius_m == base.footprint_radius_m
    assert mast.inspection_camera == base.inspection_camera
    assert mast.tilt_head is None
    np.testing.assert_allclose(mast.camera.T_base_cam()[:3, 3], [0.04, 0.0, 1.2])
    np.testing.assert_allclose(mast.camera.T_base_cam()[:3, :3], base.camera.T_base_cam()[:3, :3])
    # a mast of 0 is the TurtleBot3's own mount
    assert base.with_mast(0.0) == base


def test_a_point_level_with_the_raised_camera_is_on_its_optical_axis() -> None:
    T = TurtleBot3Spec.waffle_pi().with_mast(0.6).camera.T_base_cam()
    # 2 m ahead of the optical centre, at its height 0.2 + 0.6 = 0.8 m: optical (0, 0, 2)
    p_base = np.array([0.04 + 2.0, 0.0, 0.8, 1.0])
    np.testing.assert_allclose((np.linalg.inv(T) @ p_base)[:3], [0.0, 0.0, 2.0], atol=1e-12)
    # the floor under it lies 0.8 m below the axis: +y (down) in the optical frame
    p_floor = np.array([0.04 + 2.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose((np.linalg.inv(T) @ p_floor)[:3], [0.0, 0.8, 2.0], atol=1e-12)


def test_the_tilt_head_rides_on_the_mast_and_turns_about_the_raised_centre() -> None:
    spec = TurtleBot3Spec.burger().with_tilt_head().with_mast(1.5)
    assert spec.tilt_head == TiltHead()
    T = spec.camera.T_base_cam(math.radians(30.0))
    np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 1.7])
    # optical axis 30 deg up: (cos 30, 0, sin 30) in base axes
    np.testing.assert_allclose(T[:3, 2], [math.cos(math.pi / 6), 0.0, 0.5], atol=1e-12)
    # the order does not matter
    assert TurtleBot3Spec.burger().with_mast(1.5).with_tilt_head() == spec


@pytest.mark.parametrize("mast_m", [-0.1, MAX_CAMERA_MAST_M + 0.01, math.nan, math.inf])
def test_a_mast_outside_0_to_2_m_is_refused_in_one_line(mast_m: float) -> None:
    with pytest.raises(ValueError, match=r"^camera mast .*: must be 0 to 2 m$"):
        TurtleBot3Spec.burger().with_mast(mast_m)


def test_the_tallest_mast_is_accepted() -> None:
    assert TurtleBot3Spec.burger().with_mast(2.0).camera.z_m == pytest.approx(2.2)
