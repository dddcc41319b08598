"""Captures on a camera mast: the record stores the inspection camera's pose (on the mast, at
the head's tilt), not the perception camera's on the base; the perception frame's checks
expect that camera level whatever the view's tilt."""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.capture import CaptureImages, CaptureViewImage
from behaviors.perception import Perceive
from behaviors.testing import FakeColumn, FakeRobot, build, make_world, status_is, tick_until
from behaviors.viewing import FaceViews
from behaviors.world_model import Target
from core.camera import CameraIntrinsics
from mapping.coverage import FaceSurface
from mapping.viewplan import ViewPlan, Viewpoint
from robots.port import Pose2D
from robots.spec import TiltHead, TurtleBot3Spec
from tests.behaviors.test_capture import plane_frame

MAST = TurtleBot3Spec.burger().with_tilt_head(TiltHead(min_rad=math.radians(-30))).with_mast(1.35)


def _world(
    spec: TurtleBot3Spec,
    tilt_rad: float,
    robot_cls: type[FakeRobot] = FakeRobot,
    perception_m: float = 0.96,
):
    frame = plane_frame(perception_m)  # the perception camera's level view of the face
    robot = robot_cls(
        pose=Pose2D(1.5, 0.0, 0.0), frame_fn=lambda r: frame, spec=spec, capture_size=(192, 108)
    )
    robot.tilt = robot.tilt_cmd = tilt_rad  # the head already stands at the view's tilt
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    stored: list = []
    wm.use(capture_sink=lambda t, f, lab, meta: stored.append((meta, f)))
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    return wm, robot, stored


def _capture(wm, node) -> None:
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), node])
    tick_until(tree, status_is(node, Status.SUCCESS), max_ticks=40)


def test_a_capture_on_a_mast_stores_the_inspection_cameras_pose() -> None:
    up = math.radians(20.0)
    wm, robot, stored = _world(MAST, up)
    _capture(wm, build(CaptureImages, target="{target}", count=1, settle_s=0.3, reaim_deg=0.0))
    assert len(stored) == 1
    meta, image = stored[0]
    assert meta["stream"] == "inspection" and image.rgb.shape == (108, 192, 3)
    assert meta["tilt_rad"] == pytest.approx(up, abs=1e-5)
    T = np.asarray(meta["T_map_cam"]).reshape(4, 4)
    x, y, yaw = meta["pose"]
    # the optical centre 0.2 + 1.35 m up, 0.04 m ahead of the base; the axis 20 deg up
    np.testing.assert_allclose(T[:3, 3], [x + 0.04 * math.cos(yaw), y, 1.55], atol=1e-5)
    np.testing.assert_allclose(T[:3, 2], [math.cos(up), 0.0, math.sin(up)], atol=1e-5)
    np.testing.assert_allclose(T, Pose2D(x, y, yaw).T() @ robot.T_base_inspection_at(up), atol=1e-5)
    # not the perception camera's pose (level, 0.2 m up)
    assert robot.T_base_cam_at(up)[2, 3] == pytest.approx(0.2)
    assert robot.T_base_cam_at(up)[2, 2] == pytest.approx(0.0)


def test_without_a_mast_the_record_is_the_shared_cameras_pose() -> None:
    up = math.radians(20.0)
    wm, robot, stored = _world(TurtleBot3Spec.burger().with_tilt_head(), up)
    _capture(wm, build(CaptureImages, target="{target}", count=1, settle_s=0.3, reaim_deg=0.0))
    T = np.asarray(stored[0][0]["T_map_cam"]).reshape(4, 4)
    assert T[2, 3] == pytest.approx(0.2, abs=1e-5)
    assert T[2, 2] == pytest.approx(math.sin(up), abs=1e-5)


def test_a_tilted_view_on_a_mast_checks_the_level_perception_frame() -> None:
    # a view planned 25 deg down at a 0.96 m stand-off: the perception frame stays level on the
    # base and shows the face 0.96 m ahead, square on, and the checks expect it so (not
    # 0.96 / cos 25 = 1.06 m off and tilted 25 deg, as a camera on the head would be)
    down = math.radians(-25.0)
    wm, robot, stored = _world(MAST, down)
    # map frame: the robot at (1.5, 0) (the scripted SLAM's pose is the odometry's), the camera
    # 0.04 m ahead, the face 0.96 m on
    face = FaceSurface(1, 2, (2.5, 0.0), (-1.0, 0.0), 1.0, 0.0, 3.1)
    view = Viewpoint(1.5, 0.0, 0.0, down, 0.96, 0.0, 1.0)
    plan = ViewPlan(1, 2, (view,), 1.0, 0.0, 0.0, 0.0, "", 3.1, (0.0, 3.1))
    views = FaceViews(Target(1, 2), face, plan, "port", pending=[], current=view)
    py_trees.blackboard.Blackboard.set("/views", views)
    node = build(CaptureViewImage, target="{target}", views="{views}", settle_s=0.3)
    _capture(wm, node)
    meta = stored[0][0]
    assert meta["retakes"] == 0
    T = np.asarray(meta["T_map_cam"]).reshape(4, 4)
    assert T[2, 3] == pytest.approx(1.55, abs=1e-5)
    assert T[2, 2] == pytest.approx(math.sin(down), abs=1e-5)
    # the record scores the inspection camera: its axis meets the face 0.96 / cos 25 deg =
    # 1.059 m ahead, 0.45 m below it; GSD there up the face is range / (f cos 25 deg) with
    # f = 96 / tan 30 deg = 166.3 px: 7.03 mm (the level camera on the base would give 5.77)
    f = 96 / math.tan(math.radians(30.0))
    rng = 0.96 / math.cos(down)
    assert meta["gsd_mm"] == pytest.approx(rng / (f * math.cos(down)) * 1e3, rel=1e-3)
    assert meta["view_angle_deg"] == pytest.approx(25.0, abs=0.01)


def test_on_a_mast_perceive_keeps_tracking_while_the_head_tilts() -> None:
    """The head turns only the inspection camera: the perception frames stay level, so SLAM
    takes every one of them (without a mast it holds them while the head is off level)."""
    wm, robot, _ = _world(MAST, 0.0)
    perceive = build(Perceive)
    tick_until(perceive, lambda: wm.services.slam.calls >= 2, max_ticks=5)
    calls = wm.services.slam.calls
    robot.set_tilt(-0.4)
    for _ in range(8):
        wm.log.tick_index += 1
        perceive.tick_once()
        robot.step(0.1)
    assert abs(robot.tilt_rad()) > 0.3
    assert wm.services.slam.calls == calls + 8


class MastDepthRobot(FakeRobot):
    """A fake robot whose mast camera has a depth stream of its own: the face plane
    ``face_m`` ahead of the camera, seen at the head's measured tilt."""

    face_m = 0.96

    def capture_depth(self):  # type: ignore[override]
        K = CameraIntrinsics.from_hfov(96, 54, math.radians(60.0))
        v = np.arange(K.height, dtype=np.float64)[:, None].repeat(K.width, 1)
        b = (v - K.cy) / K.fy  # y down; the ray's forward part is cos t + b sin t
        t = self.tilt
        return (self.face_m / (math.cos(t) + b * math.sin(t))).astype(np.float32), K


def _tilted_view(robot_cls: type[FakeRobot], perception_m: float):
    """A view planned 25 deg down, 0.96 m off the face, on a mast; the perception frame shows
    a plane ``perception_m`` ahead."""
    down = math.radians(-25.0)
    wm, robot, stored = _world(MAST, down, robot_cls, perception_m)
    face = FaceSurface(1, 2, (2.5, 0.0), (-1.0, 0.0), 1.0, 0.0, 3.1)
    view = Viewpoint(1.5, 0.0, 0.0, down, 0.96, 0.0, 1.0)
    plan = ViewPlan(1, 2, (view,), 1.0, 0.0, 0.0, 0.0, "", 3.1, (0.0, 3.1))
    views = FaceViews(Target(1, 2), face, plan, "port", pending=[], current=view)
    py_trees.blackboard.Blackboard.set("/views", views)
    node = build(CaptureViewImage, target="{target}", views="{views}", settle_s=0.3)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), node])
    tick_until(tree, lambda: node.status in (Status.SUCCESS, Status.FAILURE), max_ticks=80)
    return node, stored


def test_a_mast_view_is_checked_on_the_mast_cameras_own_depth() -> None:
    # the perception frame, on the base, sees something 1.6 m off (another part of the scene);
    # the mast camera's depth shows the face where the view was planned: the image is taken
    node, stored = _tilted_view(MastDepthRobot, 1.6)
    assert node.status is Status.SUCCESS and len(stored) == 1
    assert stored[0][0]["retakes"] == 0
    # without that depth the perception frame decides, and fails the distance check
    node, stored = _tilted_view(FakeRobot, 1.6)
    assert node.status is Status.FAILURE and not stored
    # the mast's depth is checked against the tilted camera: a face 1.3 m off fails it
    MastDepthRobot.face_m = 1.3
    try:
        node, stored = _tilted_view(MastDepthRobot, 0.96)
    finally:
        MastDepthRobot.face_m = 0.96
    assert node.status is Status.FAILURE and not stored
