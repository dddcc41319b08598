"""The faces' height in a mission: Perceive feeds the frames taken with the camera tilted up to the
depth voxels (at the held pose and the measured tilt), so that PlanFaceViews plans up to the cap
beam's underside; level frames alone leave the height at the column points' top."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.perception import Perceive, perceive_step
from behaviors.testing import FakeBox, FakeColumn, FakeRobot, build, make_world
from behaviors.viewing import (
    FaceViews,
    NextView,
    PlanFaceViews,
    TiltCamera,
    _map_xyz,
    estimate_face,
)
from behaviors.world_model import Target, World
from core.camera import RgbdFrame
from core.labels import Label
from mapping.dense import DepthPoints
from robots.port import Pose2D
from robots.spec import TiltHead, TurtleBot3Spec
from tests.mapping.test_dense_overhead import CAP_Z, COLUMN_XY, K, render_depth

TILT_SPEC = TurtleBot3Spec.burger().with_tilt_head()


@dataclass
class LowColumn(FakeColumn):
    """The fake column whose labelled points reach 1.6 m (the cap is at 3.1 m)."""

    @property
    def box(self) -> FakeBox:
        return FakeBox(np.asarray(self.center_xy, float), np.asarray(self.size, float), z_max=1.6)


def cap_frame(robot: FakeRobot) -> RgbdFrame:
    """The column at (3, 0) under its cap seen by the perception camera from the robot's true
    pose and measured tilt (level on a mast, where the head turns the inspection camera alone)."""
    T = robot.true_pose.T() @ robot.T_base_cam_at(robot.tilt)
    depth = render_depth(T)
    labels = np.full(depth.shape, int(Label.COLUMN), np.uint8)
    rgb = np.zeros(depth.shape + (3,), np.uint8)
    return RgbdFrame(robot.t, rgb, depth, K, labels)


def mission(
    tilt_rad: float, spec: TurtleBot3Spec = TILT_SPEC, robot_cls: type[FakeRobot] = FakeRobot
) -> tuple[World, FakeRobot]:
    """1.3 m off the column's -x face; level frames, then (tilt_rad > 0) the head goes up and
    stands there for a second."""
    robot = robot_cls(
        pose=Pose2D(COLUMN_XY[0] - 0.5 - 1.3 - 0.04, 0.0, 0.0),
        size=(K.width, K.height),
        spec=spec,
        capture_size=(1920, 1080),
        frame_fn=cap_frame,
    )
    fakes = make_world(columns=[LowColumn(1, COLUMN_XY)], robot=robot)
    wm = World(fakes.services.replace(dense=DepthPoints()))
    wm.install()

    def ticks(n: int) -> None:
        for _ in range(n):
            wm.log.tick_index += 1
            perceive_step(wm)
            robot.step(0.1)

    ticks(3)
    if tilt_rad > 0:
        robot.set_tilt(tilt_rad)
        ticks(int(math.ceil(tilt_rad / 1.0 / 0.1)) + 10)  # the head's 1 rad/s
    return wm, robot


def plan(wm: World) -> FaceViews:
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    node = build(PlanFaceViews, target="{target}", views="{views}")
    node.setup(services=wm.services)
    node.tick_once()
    return py_trees.blackboard.Blackboard.get("/views")


def plan_from_afar(wm: World, robot: FakeRobot) -> FaceViews:
    """Face 2's plan made 3.5 m off the column's footprint: too far to look up, planned to the
    column points' top."""
    robot.true_pose = Pose2D(COLUMN_XY[0] - 4.0, 0.0, 0.0)
    wm.log.tick_index += 1
    perceive_step(wm)
    return plan(wm)


def stand_at(wm: World, robot: FakeRobot, pose: Pose2D) -> None:
    """The robot driven to ``pose`` and tracked there (two perception ticks)."""
    robot.true_pose = pose
    for _ in range(2):
        wm.log.tick_index += 1
        perceive_step(wm)
        robot.step(0.1)


def test_tilted_frames_show_the_cap_and_the_plan_reaches_it() -> None:
    wm, robot = mission(math.radians(35.0))
    dense = wm.services.dense
    assert dense is not None
    xyz = dense.points()[1]
    assert xyz[:, 2].max() == pytest.approx(CAP_Z, abs=0.05)  # the cap, where it is
    updates = wm.services.mapper.updates
    views = plan(wm)
    assert views.height_source == "structure above"
    assert views.face.z1_m == pytest.approx(CAP_Z, abs=0.05)
    assert wm.faces.view_plans[(1, 2)]["height_source"] == "structure above"
    # the tilted frames voted nothing (the mapper was fed by the 3 level frames and the one of
    # the tick the head was commanded, still level) and left the live obstacle layer as the
    # last level frame set it
    assert updates == 4
    assert len(dense.last_xyz) and dense.last_xyz[:, 2].max() < 1.5
    # frames taken while the head moved, or just after, were left out
    assert 0 < wm.log.stats["overhead_frames"] < 10


def test_level_frames_alone_leave_the_column_points_top() -> None:
    wm, _ = mission(0.0)
    dense = wm.services.dense
    assert dense is not None and len(dense) > 0 and dense.points()[1][:, 2].max() < 2.0
    face, source = estimate_face(wm.column(1), 2, points_xyz=_map_xyz(wm))
    assert source == "column points" and face.z1_m == pytest.approx(1.6)
    # planning there looks up first (the robot is 1.3 m off the face, facing it)
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    node = build(PlanFaceViews, target="{target}", views="{views}")
    node.setup(services=wm.services)
    node.tick_once()
    assert node.status is Status.RUNNING and wm.services.robot.tilt_cmd > 0.5


def test_plan_face_views_looks_up_first_where_the_height_is_not_known() -> None:
    wm, robot = mission(0.0)  # level frames only: the cap is not in the map yet
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    perceive = build(Perceive)
    planner = build(PlanFaceViews, target="{target}", views="{views}")
    root = py_trees.composites.Sequence("tick", memory=False, children=[perceive, planner])
    for node in (perceive, planner):
        node.setup(services=wm.services)
    statuses = []
    for _ in range(60):
        wm.log.tick_index += 1
        root.tick_once()
        statuses.append(planner.status)
        if planner.status is not Status.RUNNING:
            break
        robot.step(0.1)
    # the head goes up at its speed, then stands for the whole look although the cap shows in
    # its first frames there (the lowest surface of all the look's frames wins)
    probe = PlanFaceViews.PROBE
    up_ticks = math.ceil(probe.tilt_rad / TILT_SPEC.tilt_head.max_speed_radps / 0.1)
    assert statuses[-1] is Status.SUCCESS
    assert statuses.count(Status.RUNNING) >= up_ticks + round(probe.look_s / 0.1)
    views: FaceViews = py_trees.blackboard.Blackboard.get("/views")
    assert views.height_source == "structure above"
    assert views.face.z1_m == pytest.approx(CAP_Z, abs=0.05)
    assert robot.tilt_cmd == 0.0  # levelled for the drive (TiltCamera waits for it)
    assert robot.tilt > 0.5  # it did look up ...
    assert all(v == 0.0 for _, v, _ in robot.drive_log)  # ... standing where it was
    # the next face of the column: the height is known now, no second look
    py_trees.blackboard.Blackboard.set("/target", Target(1, 1))
    robot.tilt = 0.0
    wm.log.tick_index += 1
    root.tick_once()
    assert planner.status is Status.SUCCESS


def test_no_look_up_from_far_away() -> None:
    wm, robot = mission(0.0)
    robot.true_pose = Pose2D(COLUMN_XY[0] - 4.0, 0.0, 0.0)  # 3.5 m off the footprint
    wm.log.tick_index += 1
    perceive_step(wm)
    assert wm.perception.pose.x == pytest.approx(COLUMN_XY[0] - 4.0)
    views = plan(wm)
    assert views.height_source == "column points" and robot.tilt_cmd == 0.0


def test_a_face_planned_to_the_column_points_is_replanned_when_a_later_view_sees_the_cap() -> None:
    wm, robot = mission(0.0)
    near = robot.true_pose
    views = plan_from_afar(wm, robot)
    assert views.height_source == "column points" and views.face.z1_m == pytest.approx(1.6)
    nxt = build(NextView, views="{views}", goal="{goal}", tilt="{tilt}")
    nxt.setup(services=wm.services)
    nxt.tick_once()  # nothing new seen yet: the first planned view, no re-plan
    assert nxt.status is Status.SUCCESS and views.replans == 0
    views.note_taken()
    assert len(views.done) == 1 and views.taken == 1
    # the robot took that view near the face with the head up: its frames show the cap
    robot.true_pose = near
    robot.set_tilt(math.radians(35.0))
    up_ticks = math.ceil(math.radians(35.0) / TILT_SPEC.tilt_head.max_speed_radps / 0.1)
    for _ in range(up_ticks + 10):
        wm.log.tick_index += 1
        perceive_step(wm)
        robot.step(0.1)
    nxt.tick_once()
    assert nxt.status is Status.SUCCESS
    assert views.replans == 1
    assert views.height_source == "structure above"
    assert views.face.z1_m == pytest.approx(CAP_Z, abs=0.05)
    # the taller face needs views the low plan never had; the summary's record follows
    assert views.plan.predicted_coverage > 0 and len(views.plan.views) >= 1
    rec = wm.faces.view_plans[(1, 2)]
    assert rec["height_source"] == "structure above"
    assert rec["face_height_m"] == pytest.approx(CAP_Z, abs=0.05)
    assert any("re-planned" in e.text for e in wm.log.timeline)
    # once per face: a second call leaves the plan alone
    plan_before = views.plan
    nxt.tick_once()
    assert views.replans == 1 and views.plan is plan_before


MAST_SPEC = (
    TurtleBot3Spec.burger().with_tilt_head(TiltHead(min_rad=math.radians(-30))).with_mast(1.35)
)


def test_on_a_mast_the_plan_uses_the_inspection_camera_and_tilts_down() -> None:
    wm, robot = mission(0.0, MAST_SPEC)
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    node = build(PlanFaceViews, target="{target}", views="{views}", face_height_m=3.1)
    node.setup(services=wm.services)
    node.tick_once()
    # no look up: the head does not turn the perception camera, its frames would show nothing new
    assert node.status is Status.SUCCESS and robot.tilt_cmd == 0.0
    views: FaceViews = py_trees.blackboard.Blackboard.get("/views")
    plan = views.plan
    # planned from 1.55 m with the head's -30 deg: the whole 3.1 m face (the coverage model's
    # 100 % row), the foot by views tilted down
    assert plan.reached_m == pytest.approx((0.0, 3.1))
    assert plan.unreachable == 0.0 and plan.predicted_coverage >= 0.99
    tilts = [v.tilt_rad for v in plan.views]
    assert min(tilts) < math.radians(-15) and min(tilts) >= math.radians(-30) - 1e-9
    rec = wm.faces.view_plans[(1, 2)]
    assert rec["reached_m"] == [0.0, 3.1]


def test_at_the_base_mount_the_plan_starts_level_and_says_where_it_stops() -> None:
    wm, robot = mission(0.0, TurtleBot3Spec.burger().with_tilt_head())
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    node = build(PlanFaceViews, target="{target}", views="{views}", face_height_m=3.1)
    node.setup(services=wm.services)
    node.tick_once()
    assert node.status is Status.SUCCESS
    plan = py_trees.blackboard.Blackboard.get("/views").plan
    assert min(v.tilt_rad for v in plan.views) >= 0.0  # the -10 deg head plans from level
    lo, hi = plan.reached_m
    # the 0.2 m camera's reach: 1.75 m with the D435's 69 deg stream (test_viewplan), a little
    # more with the fake's 60 deg one (f = 1663 px, not 1398)
    assert lo == 0.0 and 1.7 <= hi <= 2.1
    line = [e.text for e in wm.log.timeline if e.kind == "viewplan"][-1]
    pct = f"{100 * plan.unreachable:.0f} %"
    assert line.endswith(f"not reachable: above the optics' reach ({pct} above {hi:.2f} m)")


class MastRobot(FakeRobot):
    """The fake robot with a depth stream on its inspection camera (a D435 on the mast): the
    column and its cap seen from the inspection camera's pose at the measured tilt."""

    depth_calls = 0

    def capture_depth(self):  # type: ignore[override]
        self.depth_calls += 1
        T = self.true_pose.T() @ self.T_base_inspection_at(self.tilt)
        return render_depth(T), K


def mast_mission(robot_cls: type[FakeRobot] = MastRobot) -> tuple[World, FakeRobot]:
    """``mission(0.0, MAST_SPEC)`` with ``robot_cls`` for the robot: level frames from 1.3 m
    off the column's -x face, the cap not in the map."""
    return mission(0.0, MAST_SPEC, robot_cls)


def run_planner(wm: World, robot: FakeRobot, target: Target, ticks: int = 80) -> PlanFaceViews:
    """Tick Perceive + PlanFaceViews for ``target`` until the planner is done."""
    py_trees.blackboard.Blackboard.set("/target", target)
    perceive = build(Perceive)
    planner = build(PlanFaceViews, target="{target}", views="{views}")
    root = py_trees.composites.Sequence("tick", memory=False, children=[perceive, planner])
    for node in (perceive, planner):
        node.setup(services=wm.services)
    for _ in range(ticks):
        wm.log.tick_index += 1
        root.tick_once()
        if planner.status is not Status.RUNNING:
            break
        robot.step(0.1)
    return planner


def test_on_a_mast_the_look_up_reads_the_inspection_cameras_depth() -> None:
    wm, robot = mast_mission()
    dense = wm.services.dense
    assert dense is not None and dense.points()[1][:, 2].max() < 2.0  # the base camera's view
    planner = run_planner(wm, robot, Target(1, 2))
    assert planner.status is Status.SUCCESS
    views: FaceViews = py_trees.blackboard.Blackboard.get("/views")
    # the perception frames stayed level on the base; the mast's camera, 1.55 m up and tilted
    # 60 deg, saw the cap's underside beside the column
    assert views.height_source == "structure above"
    assert views.face.z1_m == pytest.approx(CAP_Z, abs=0.05)
    assert robot.depth_calls >= 3 and wm.log.stats["inspection_depth_frames"] == robot.depth_calls
    assert "overhead_frames" not in wm.log.stats
    assert robot.tilt_cmd == 0.0 and robot.tilt > 0.5
    # planned with the mast's optics: the whole face, from the floor to the cap
    assert views.plan.reached_m == pytest.approx((0.0, CAP_Z), abs=0.06)


def test_a_mast_without_depth_looks_once_and_plans_from_the_column_points() -> None:
    wm, robot = mast_mission(FakeRobot)  # capture_depth: the port's None
    planner = run_planner(wm, robot, Target(1, 2))
    assert planner.status is Status.SUCCESS
    views: FaceViews = py_trees.blackboard.Blackboard.get("/views")
    assert views.height_source == "column points" and views.face.z1_m == pytest.approx(1.6)
    # the next face: no second look (nothing to look with)
    robot.tilt = 0.0
    py_trees.blackboard.Blackboard.set("/target", Target(1, 1))
    wm.log.tick_index += 1
    planner.tick_once()
    assert planner.status is Status.SUCCESS and robot.tilt_cmd == 0.0


def test_on_a_mast_a_view_looking_up_feeds_the_height_for_a_replan() -> None:
    wm, robot = mast_mission()
    near = robot.true_pose
    views = plan_from_afar(wm, robot)
    assert views.height_source == "column points"
    stand_at(wm, robot, near)  # driven to the view: the pose is tracked there
    tilt = build(TiltCamera, tilt=math.radians(40.0))
    tilt.setup(services=wm.services)
    for _ in range(20):
        tilt.tick_once()
        if tilt.status is not Status.RUNNING:
            break
        robot.step(0.1)
    assert tilt.status is Status.SUCCESS and robot.depth_calls == 1
    level = build(TiltCamera, tilt=0.0)
    level.setup(services=wm.services)
    level.tick_once()
    assert robot.depth_calls == 1  # levelling reads no depth
    views.note_taken()
    nxt = build(NextView, views="{views}", goal="{goal}", tilt="{tilt}")
    nxt.setup(services=wm.services)
    nxt.tick_once()
    assert views.replans == 1 and views.height_source == "structure above"
    assert views.face.z1_m == pytest.approx(CAP_Z, abs=0.05)


def test_a_face_planned_from_afar_is_looked_up_at_from_its_first_view() -> None:
    wm, robot = mast_mission()
    near = robot.true_pose
    views = plan_from_afar(wm, robot)
    assert views.height_source == "column points" and not views.looked_up
    nxt = build(NextView, views="{views}", goal="{goal}", tilt="{tilt}")
    nxt.setup(services=wm.services)
    nxt.tick_once()  # not at the face yet: the first view, no look
    assert nxt.status is Status.SUCCESS and robot.tilt_cmd == 0.0
    # the first view was taken level, at the face: nothing showed the cap
    stand_at(wm, robot, near)
    views.note_taken()
    statuses = []
    for _ in range(40):
        nxt.tick_once()
        statuses.append(nxt.status)
        if nxt.status is not Status.RUNNING:
            break
        robot.step(0.1)
    # a look (the head up at 1 rad/s, 0.6 s there), then the face re-planned to the cap
    assert statuses[-1] is Status.SUCCESS and statuses.count(Status.RUNNING) >= 10
    assert views.looked_up and views.replans == 1 and robot.depth_calls >= 3
    assert views.height_source == "structure above"
    assert views.face.z1_m == pytest.approx(CAP_Z, abs=0.05)
    assert robot.tilt_cmd == 0.0
    # once per face: the next view follows at once
    views.note_taken()
    nxt.tick_once()
    assert nxt.status is Status.SUCCESS and robot.tilt_cmd == 0.0
