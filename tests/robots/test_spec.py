"""robots.spec: a camera mast raises the inspection camera (and the tilt head with it); the
perception camera stays on the base, level; the rest of the robot is the same robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.spec import MAX_CAMERA_MAST_M, CameraMount, TiltHead, TurtleBot3Spec


def test_a_mast_raises_the_inspection_camera_and_nothing_else() -> None:
    base = TurtleBot3Spec.burger()
    mast = base.with_mast(1.0)
    # the perception camera stays on the base's mount
    assert mast.camera == base.camera
    assert mast.camera.z_m == pytest.approx(0.20)
    np.testing.assert_allclose(mast.T_base_cam()[:3, 3], [0.04, 0.0, 0.2])
    # the inspection camera sits 1 m higher, forward offset and pitch unchanged
    m = mast.inspection_mount
    assert mast.inspection_camera.mount == m
    assert m.z_m == pytest.approx(1.20)
    assert (m.x_m, m.y_m, m.pitch_rad) == (0.04, 0.0, 0.0)
    np.testing.assert_allclose(mast.T_base_inspection()[:3, 3], [0.04, 0.0, 1.2])
    np.testing.assert_allclose(mast.T_base_inspection()[:3, :3], base.T_base_cam()[:3, :3])
    # same stream, same robot
    assert (mast.inspection_camera.width, mast.inspection_camera.height) == (1920, 1080)
    assert mast.footprint_radius_m == base.footprint_radius_m
    assert mast.tilt_head is None
    # a mast of 0 is the TurtleBot3's own mount: one optical centre
    assert base.with_mast(0.0) == base
    assert base.inspection_mount == base.camera
    assert base.inspection_camera.mount is None


def test_two_masts_add_up() -> None:
    spec = TurtleBot3Spec.burger().with_mast(0.6).with_mast(0.75)
    assert spec.inspection_mount.z_m == pytest.approx(1.55)
    assert spec.camera.z_m == pytest.approx(0.20)


def test_a_point_level_with_the_raised_camera_is_on_its_optical_axis() -> None:
    T = TurtleBot3Spec.waffle_pi().with_mast(0.6).T_base_inspection()
    # 2 m ahead of the optical centre, at its height 0.2 + 0.6 = 0.8 m: optical (0, 0, 2)
    p_base = np.array([0.04 + 2.0, 0.0, 0.8, 1.0])
    np.testing.assert_allclose((np.linalg.inv(T) @ p_base)[:3], [0.0, 0.0, 2.0], atol=1e-12)
    # the floor under it lies 0.8 m below the axis: +y (down) in the optical frame
    p_floor = np.array([0.04 + 2.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose((np.linalg.inv(T) @ p_floor)[:3], [0.0, 0.8, 2.0], atol=1e-12)


def test_on_a_mast_the_head_turns_the_inspection_camera_alone() -> None:
    spec = TurtleBot3Spec.burger().with_tilt_head().with_mast(1.5)
    assert spec.tilt_head == TiltHead()
    assert not spec.perception_on_head
    up = math.radians(30.0)
    T = spec.T_base_inspection(up)
    np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 1.7])
    # optical axis 30 deg up: (cos 30, 0, sin 30) in base axes
    np.testing.assert_allclose(T[:3, 2], [math.cos(math.pi / 6), 0.0, 0.5], atol=1e-12)
    # the perception camera stays level at 0.2 m whatever the head's angle
    np.testing.assert_allclose(spec.T_base_cam(up), spec.camera.T_base_cam(), atol=1e-12)
    np.testing.assert_allclose(spec.T_base_cam(up)[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)
    # the order does not matter
    assert TurtleBot3Spec.burger().with_mast(1.5).with_tilt_head() == spec


def test_without_a_mast_the_head_turns_both_cameras() -> None:
    spec = TurtleBot3Spec.burger().with_tilt_head()
    assert spec.perception_on_head
    up = math.radians(20.0)
    np.testing.assert_allclose(spec.T_base_cam(up), spec.camera.T_base_cam(up), atol=1e-12)
    np.testing.assert_allclose(spec.T_base_inspection(up), spec.T_base_cam(up), atol=1e-12)
    assert spec.T_base_cam(up)[2, 2] == pytest.approx(math.sin(up))
    assert not TurtleBot3Spec.burger().perception_on_head  # no head


def test_a_measured_mount_round_trips() -> None:
    T = TurtleBot3Spec.burger().with_mast(1.35).inspection_mount.T_base_cam(math.radians(-30.0))
    m = CameraMount.from_T_base_cam(T)
    assert (m.z_m, math.degrees(m.pitch_rad)) == (pytest.approx(1.55), pytest.approx(-30.0))


@pytest.mark.parametrize("mast_m", [-0.1, MAX_CAMERA_MAST_M + 0.01, math.nan, math.inf])
def test_a_mast_outside_0_to_2_m_is_refused_in_one_line(mast_m: float) -> None:
    with pytest.raises(ValueError, match=r"^camera mast .*: must be 0 to 2 m$"):
        TurtleBot3Spec.burger().with_mast(mast_m)


def test_the_tallest_mast_is_accepted() -> None:
    assert TurtleBot3Spec.burger().with_mast(2.0).inspection_mount.z_m == pytest.approx(2.2)
