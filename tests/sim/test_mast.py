"""The simulated robot's camera mast (``SimParams.camera_mast_m``): the renderer, the camera
poses and the inspection stream all follow the raised mount; the config key parses and refuses
what is out of range in one line."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from core.labels import Label
from executive import config as C
from executive.config import ConfigError, MissionConfig
from robots.port import Pose2D
from robots.spec import InspectionCamera, TurtleBot3Spec
from sim.robot import OdometryNoise, SimParams, SimRobot
from sim.world import parse_world

WALL = """\
name: wall
seed: 0
bridge:
  deck: {x: 0.0, y: 0.0, length: 20.0, width: 10.0, soffit: 4.0}
  columns:
    - {id: W, x: 3.0, y: 0.0, width: 1.0, depth: 4.0}
robot: {model: burger, x: 0.0, y: 0.0, yaw_deg: 0}
camera: {width: 64, height: 48, hfov_deg: 60, rate_hz: 10}
"""
EXACT = SimParams(odometry=OdometryNoise.none(), sensor_realism=False)


@pytest.fixture(scope="module")
def wall_world():
    return parse_world(WALL, "wall.yaml")


def test_the_renderer_looks_from_the_raised_camera(wall_world) -> None:
    r = SimRobot(wall_world, options=dataclasses.replace(EXACT, camera_mast_m=1.0))
    try:
        assert r.spec.camera.z_m == pytest.approx(1.2)
        np.testing.assert_allclose(r.T_base_cam[:3, 3], [0.04, 0.0, 1.2])
        np.testing.assert_allclose(r.T_world_cam()[:3, 3], [0.04, 0.0, 1.2])
        f = r.get_frame()
        assert f is not None
        K = f.intrinsics
        # the face at x = 2.5 fills the frame: from 1.2 m up the floor would show only below
        # v = cy + 1.2 fy / 2.46 = 24 + 27.0 px, past the bottom row (at 0.2 m up it shows
        # from v = 28.5 on)
        assert 1.2 * K.fy / 2.46 > K.height - K.cy
        np.testing.assert_allclose(f.depth_m, 2.46, atol=1e-4)
        assert np.all(f.gt_labels == Label.COLUMN)
        # facing away: the top row meets the soffit (z = 4) 2.8 m above the camera
        _, depth, labels = r.render(Pose2D(0.0, 0.0, math.pi))
        assert labels[0, 32] == Label.SLAB
        assert depth[0, 32] == pytest.approx(2.8 / (K.cy / K.fy), abs=1e-3)
        assert depth[0, 32] < 3.8 / (K.cy / K.fy) - 1.0  # the 0.2 m camera's distance
    finally:
        r.close()


def test_the_inspection_stream_and_the_tilt_head_ride_on_the_mast(wall_world) -> None:
    small = dataclasses.replace(
        TurtleBot3Spec.burger(), inspection_camera=InspectionCamera(64, 48, math.radians(60.0))
    )
    options = dataclasses.replace(EXACT, camera_mast_m=0.6, tilt_head=True)
    r = SimRobot(wall_world, spec=small, options=options)
    try:
        assert r.spec.tilt_head is not None
        rgb, K = r.capture_image()
        assert rgb.shape == (48, 64, 3) and (K.width, K.height) == (64, 48)
        T = r.last_capture_T_world_cam()
        assert T is not None
        np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 0.8])
        # tilted 30 deg up, about the raised optical centre
        np.testing.assert_allclose(r.T_base_cam_at(math.radians(30.0))[:3, 3], [0.04, 0.0, 0.8])
    finally:
        r.close()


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
