"""The simulated robot's camera mast (``SimParams.camera_mast_m``): the inspection stream and
the tilt head ride on the raised mount, the perception frames stay level on the base; the head's
lower limit (``SimParams.tilt_min_deg``) and the mast parse as config keys and refuse what is out
of range in one line."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from core.labels import Label
from executive import config as C
from executive.config import ConfigError, MissionConfig
from robots.spec import InspectionCamera, TurtleBot3Spec
from sim.robot import SimParams, SimRobot
from tests.sim.test_robot import EXACT


def _small_stream() -> TurtleBot3Spec:
    """A burger whose inspection stream is as small as the perception frames (fast casts)."""
    return dataclasses.replace(
        TurtleBot3Spec.burger(), inspection_camera=InspectionCamera(64, 48, math.radians(60.0))
    )


def test_the_perception_camera_stays_on_the_base_under_a_mast(wall_world) -> None:
    r = SimRobot(wall_world, options=dataclasses.replace(EXACT, camera_mast_m=1.0))
    try:
        assert r.spec.camera.z_m == pytest.approx(0.2)
        np.testing.assert_allclose(r.T_base_cam[:3, 3], [0.04, 0.0, 0.2])
        np.testing.assert_allclose(r.T_world_cam()[:3, 3], [0.04, 0.0, 0.2])
        np.testing.assert_allclose(r.T_base_inspection[:3, 3], [0.04, 0.0, 1.2])
        f = r.get_frame()
        assert f is not None
        K = f.intrinsics
        # from 0.2 m up the face at x = 2.5 (2.46 m ahead) fills the rows above
        # v = cy + 0.2 fy / 2.46 = cy + 4.5 px; below them the floor shows, nearer
        np.testing.assert_allclose(f.depth_m[:28], 2.46, atol=1e-4)
        assert np.all(f.gt_labels[:28] == Label.COLUMN)
        v = int(math.ceil(K.cy + 0.2 * K.fy / 2.46)) + 2
        assert not np.any(f.gt_labels[v:] == Label.COLUMN)  # the floor (not the column)
        assert np.all(f.depth_m[v:] < 2.46)
        # the bottom row meets the floor where the ray through it drops the camera's 0.2 m
        row = K.height - 1 - K.cy  # the bottom pixel centre below the principal point
        assert f.depth_m[-1, 32] == pytest.approx(0.2 * K.fy / row, rel=0.02)
    finally:
        r.close()


def test_the_inspection_stream_and_the_tilt_head_ride_on_the_mast(wall_world) -> None:
    options = dataclasses.replace(EXACT, camera_mast_m=0.6, tilt_head=True)
    r = SimRobot(wall_world, spec=_small_stream(), options=options)
    try:
        assert r.spec.tilt_head is not None and not r.spec.perception_on_head
        rgb, K = r.capture_image()
        assert rgb.shape == (48, 64, 3) and (K.width, K.height) == (64, 48)
        T = r.last_capture_T_world_cam()
        assert T is not None
        np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 0.8])
        np.testing.assert_allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)
        up = math.radians(30.0)
        r.set_tilt(up)
        for _ in range(20):  # 0.52 rad at 1 rad/s
            r.step(0.05)
        assert r.tilt_rad() == pytest.approx(up)
        r.capture_image()
        T = r.last_capture_T_world_cam()
        assert T is not None
        # tilted 30 deg up about the raised optical centre
        np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 0.8], atol=1e-12)
        np.testing.assert_allclose(T[:3, 2], [math.cos(up), 0.0, math.sin(up)], atol=1e-12)
        np.testing.assert_allclose(r.T_base_inspection_at(up), T, atol=1e-12)
        # the perception frames stay level at 0.2 m: the same depths as before the tilt
        f = r.get_frame()
        assert f is not None
        assert r.last_frame_tilt_rad() == pytest.approx(up)
        Tf = r.last_frame_T_world_cam()
        np.testing.assert_allclose(Tf[:3, 3], [0.04, 0.0, 0.2], atol=1e-12)
        np.testing.assert_allclose(Tf[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(f.depth_m[:28], 2.46, atol=1e-4)
    finally:
        r.close()


def test_the_inspection_depth_is_seen_from_the_mast_at_the_measured_tilt(wall_world) -> None:
    options = dataclasses.replace(EXACT, camera_mast_m=1.0, tilt_head=True)
    r = SimRobot(wall_world, spec=_small_stream(), options=options)
    try:
        depth, K = r.capture_depth()
        # the stream's own size (smaller than INSPECTION_DEPTH_WIDTH) and field of view
        assert depth.shape == (48, 64) and (K.width, K.height) == (64, 48)
        assert K.fx == pytest.approx(r.capture_intrinsics().fx)
        # level from 1.2 m up the face 2.46 m ahead fills the whole image (its top at 2.2 m, its
        # bottom 0.2 m above the floor), where the base camera's frame shows the floor below
        np.testing.assert_allclose(depth, 2.46, atol=1e-4)
        f = r.get_frame()
        assert f is not None and f.depth_m[-1].max() < 2.0
        up = math.radians(30.0)
        r.set_tilt(up)
        for _ in range(20):
            r.step(0.05)
        depth, K = r.capture_depth()
        # the optical axis, tilted 30 deg up, meets the face 2.46 / cos 30 deg away
        centre = depth[23:25, 31:33].mean()
        assert centre == pytest.approx(2.46 / math.cos(up), rel=2e-3)
        # back-projected through the tilted mount, the centre pixels lie on the face 2.62 m up
        T = r.ground_truth_pose().T() @ r.T_base_inspection_at(r.tilt_rad())
        p = T[:3, :3] @ np.array([(31.5 - K.cx) / K.fx, (23.5 - K.cy) / K.fy, 1.0]) * centre
        p += T[:3, 3]
        np.testing.assert_allclose(p, [2.5, 0.0, 1.2 + 2.46 * math.tan(up)], atol=5e-3)
    finally:
        r.close()


def test_without_a_mast_the_head_tilts_both_cameras(wall_world) -> None:
    options = dataclasses.replace(EXACT, tilt_head=True)
    r = SimRobot(wall_world, spec=_small_stream(), options=options)
    try:
        up = math.radians(20.0)
        r.set_tilt(up)
        for _ in range(10):
            r.step(0.05)
        r.capture_image()
        T = r.last_capture_T_world_cam()
        assert T is not None
        np.testing.assert_allclose(T, r.T_world_cam(), atol=1e-12)
        np.testing.assert_allclose(T[:3, 2], [math.cos(up), 0.0, math.sin(up)], atol=1e-12)
        np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 0.2], atol=1e-12)
    finally:
        r.close()


def test_the_heads_lower_limit_is_a_config_key(wall_world) -> None:
    options = dataclasses.replace(EXACT, tilt_head=True, tilt_min_deg=-30.0, camera_mast_m=1.35)
    r = SimRobot(wall_world, spec=_small_stream(), options=options)
    try:
        head = r.spec.tilt_head
        assert head is not None
        assert math.degrees(head.min_rad) == pytest.approx(-30.0)
        assert math.degrees(head.max_rad) == pytest.approx(60.0)
        down = math.radians(-25.0)
        r.set_tilt(down)  # beyond the shipped head's -10 deg
        for _ in range(10):
            r.step(0.05)
        r.capture_image()
        T = r.last_capture_T_world_cam()
        assert T is not None
        np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 1.55], atol=1e-12)
        assert T[2, 2] == pytest.approx(math.sin(down))
    finally:
        r.close()
    shipped = SimRobot(wall_world, options=dataclasses.replace(EXACT, tilt_head=True))
    try:
        assert shipped.spec.tilt_head is not None
        assert math.degrees(shipped.spec.tilt_head.min_rad) == pytest.approx(-10.0)
        with pytest.raises(ValueError, match="outside the tilt head's limits"):
            shipped.set_tilt(math.radians(-25.0))
    finally:
        shipped.close()
    got = C.parse_set(["robot.sim.tilt_min_deg=-30"])
    assert C.apply(MissionConfig(), got).robot.sim.tilt_min_deg == -30.0
    for bad in ("5", "-90"):
        with pytest.raises(ConfigError) as exc:
            C.apply(MissionConfig(), C.parse_set([f"robot.sim.tilt_min_deg={bad}"]))
        assert str(exc.value) == (
            f"--set: robot.sim: SimParams.tilt_min_deg {float(bad)!r}: must be above -90 and "
            "at most 0"
        )


def test_no_mast_is_the_turtlebot3_mount(wall_world) -> None:
    r = SimRobot(wall_world, options=EXACT)
    try:
        assert SimParams().camera_mast_m == 0.0
        np.testing.assert_allclose(r.T_base_cam[:3, 3], [0.04, 0.0, 0.2])
    finally:
        r.close()


def test_the_config_key_parses_and_is_checked_in_one_line() -> None:
    got = C.parse_set(["robot.sim.camera_mast_m=1.0", "robot.sim.tilt_head=true"])
    assert got == {"robot.sim.camera_mast_m": 1.0, "robot.sim.tilt_head": True}
    cfg = C.apply(MissionConfig(), got)
    assert cfg.robot.sim.camera_mast_m == 1.0 and cfg.robot.sim.tilt_head is True
    for bad in ("2.5", "-0.1"):
        with pytest.raises(ConfigError) as exc:
            C.apply(MissionConfig(), C.parse_set([f"robot.sim.camera_mast_m={bad}"]))
        text = str(exc.value)
        assert "\n" not in text
        assert text == (
            f"--set: robot.sim: SimParams.camera_mast_m {float(bad)!r}: must be 0 to 2 m"
        )
    with pytest.raises(ValueError, match="must be 0 to 2 m"):
        SimParams(camera_mast_m=3.0)


def test_a_camera_lift_carries_the_inspection_camera_up_at_its_speed(wall_world) -> None:
    options = dataclasses.replace(EXACT, camera_lift_m=1.35, tilt_head=True)
    r = SimRobot(wall_world, spec=_small_stream(), options=options)
    try:
        lift = r.spec.lift
        assert lift is not None and lift.travel_m == 1.35 and not r.spec.perception_on_head
        np.testing.assert_allclose(r.T_base_inspection[:3, 3], [0.04, 0.0, 0.2])
        r.set_lift(1.0)
        for _ in range(10):  # 0.5 s at 0.2 m/s: 0.1 m
            r.step(0.05)
        assert r.lift_m() == pytest.approx(0.1)
        for _ in range(100):
            r.step(0.05)
        assert r.lift_m() == pytest.approx(1.0)
        # the capture is taken from where the lift is; planning keeps the lift's bottom
        r.capture_image()
        T = r.last_capture_T_world_cam()
        assert T is not None
        np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 1.2], atol=1e-12)
        np.testing.assert_allclose(r.T_base_inspection[:3, 3], [0.04, 0.0, 0.2])
        # its depth too: level from 1.2 m the face 2.46 m ahead fills the image
        depth, _ = r.capture_depth()
        np.testing.assert_allclose(depth, 2.46, atol=1e-4)
        # the perception frames stay on the base
        f = r.get_frame()
        assert f is not None and f.depth_m[-1].max() < 2.0
        with pytest.raises(ValueError, match="travel"):
            r.set_lift(1.5)
    finally:
        r.close()
    got = C.parse_set(["robot.sim.camera_lift_m=1.35"])
    assert C.apply(MissionConfig(), got).robot.sim.camera_lift_m == 1.35
    with pytest.raises(ConfigError) as exc:
        C.apply(MissionConfig(), C.parse_set(["robot.sim.camera_lift_m=2.5"]))
    assert str(exc.value) == "--set: robot.sim: SimParams.camera_lift_m 2.5: must be 0 to 2 m"
