"""The alignment leaves (behaviors.align) one by one and composed as trees/align.xml composes
them (TurnToFace, CorrectStandoff, WaitForMapSettled, TurnToFace, CorrectLateral), with the
fakes: failure codes on the port, the depth and lateral corrections, the map-settle wait."""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.align import CorrectLateral, CorrectStandoff, TurnToFace, WaitForMapSettled
from behaviors.perception import Perceive
from behaviors.testing import FakeColumn, FakeRobot, build, make_world, status_is, tick_until
from behaviors.world_model import Target
from core.camera import RgbdFrame
from core.labels import Label
from navigation.errors import NavError
from robots.port import Pose2D


def _with_perceive(*nodes: py_trees.behaviour.Behaviour) -> py_trees.composites.Sequence:
    body = py_trees.composites.Sequence("align", memory=True, children=list(nodes))
    return py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), body])


def _align(settle: dict | None = None, **common) -> list:
    """The leaves of the AlignToFace subtree, wired to ``/target`` and ``/align_error``."""
    ports = {"target": "{target}", "error_code": "{align_error}", **common}
    return [
        build(TurnToFace, **ports),
        build(CorrectStandoff, **ports),
        build(WaitForMapSettled, **ports, **(settle or {})),
        build(TurnToFace, name="TurnAgain", **ports),
        build(CorrectLateral, **ports),
    ]


def _run(nodes: list, on_tick=None, max_ticks: int = 200) -> py_trees.behaviour.Behaviour:
    """Tick the composed nodes (with Perceive) until the sequence ends; the sequence."""
    tree = _with_perceive(*nodes)
    body = tree.children[1]

    def done() -> bool:
        if on_tick is not None:
            on_tick()
        return body.status in (Status.SUCCESS, Status.FAILURE)

    tick_until(tree, done, max_ticks=max_ticks)
    return body


def _face_frame(centre_y: float, width_m: float = 1.0, labelled: bool = True):
    """A frame function: the face plane x = 2.5, ``width_m`` wide centred at y = ``centre_y``,
    0..3 m high, seen from the robot's true pose (nothing else has depth); without
    ``labelled`` every pixel is ``Label.UNLABELED`` (segmentation off)."""

    def frame(robot):
        K = robot.intrinsics
        T = robot.true_pose.T() @ robot.T_base_cam
        vv, uu = np.mgrid[0 : K.height, 0 : K.width]
        rays = np.stack([(uu - K.cx) / K.fx, (vv - K.cy) / K.fy, np.ones_like(uu, float)], -1)
        d = rays @ T[:3, :3].T
        t = (2.5 - T[0, 3]) / d[..., 0]
        p = T[:3, 3] + t[..., None] * d
        on = (t > 0) & (np.abs(p[..., 1] - centre_y) <= width_m / 2) & (p[..., 2] >= 0)
        on &= p[..., 2] <= 3.0
        depth = np.where(on, t, 0.0).astype(np.float32)
        labels = np.where(on, int(Label.COLUMN), int(Label.NONBRIDGE)).astype(np.uint8)
        if not labelled:
            labels = np.zeros_like(labels)
        return RgbdFrame(robot.t, robot._texture, depth, K, labels)

    return frame


def _target() -> None:
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))


def test_turn_to_face_looks_at_the_face_centre() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], pose=Pose2D(1.5, 0.1, 0.5))
    _target()
    turn = build(TurnToFace, target="{target}", error_code="{align_error}")
    tick_until(_with_perceive(turn), status_is(turn, Status.SUCCESS), max_ticks=100)
    desired = math.atan2(0.0 - 0.1, 2.5 - 1.5)  # towards the face centre (2.5, 0)
    assert abs(wm.services.robot.true_pose.yaw - desired) <= 0.04 + 1e-6
    assert py_trees.blackboard.Blackboard.get("/align_error") is NavError.NONE


def test_a_faster_turn_limit_turns_faster() -> None:
    ticks = []
    for w_max in (0.5, 1.0):
        make_world(columns=[FakeColumn(1, (3.0, 0.0))], pose=Pose2D(1.5, 0.0, 1.2))
        _target()
        turn = build(TurnToFace, target="{target}", max_w_radps=w_max)
        ticks.append(tick_until(_with_perceive(turn), status_is(turn, Status.SUCCESS), 200))
    assert ticks[1] < ticks[0]


def test_turn_to_face_far_from_the_goal_fails_not_aligned_on_the_port() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], pose=Pose2D(0.0, 0.0, 0.0))
    _target()
    turn = build(TurnToFace, target="{target}", error_code="{align_error}")
    tick_until(_with_perceive(turn), status_is(turn, Status.FAILURE), max_ticks=3)
    assert py_trees.blackboard.Blackboard.get("/align_error") is NavError.NOT_ALIGNED
    assert wm.faces.errors[(1, 2)] is NavError.NOT_ALIGNED
    assert wm.services.robot.cmd == (0.0, 0.0)


def test_a_column_that_left_the_map_fails_no_goal() -> None:
    make_world(columns=[FakeColumn(1, (3.0, 0.0))], pose=Pose2D(1.5, 0.0, 0.0))
    py_trees.blackboard.Blackboard.set("/target", Target(7, 2))
    for cls in (TurnToFace, CorrectStandoff, WaitForMapSettled, CorrectLateral):
        node = build(cls, target="{target}", error_code="{align_error}")
        node.tick_once()
        assert node.status == Status.FAILURE, cls.__name__
        assert py_trees.blackboard.Blackboard.get("/align_error") is NavError.NO_GOAL


def test_correct_standoff_drives_until_the_depth_says_the_stand_off() -> None:
    def wall_frame(robot):
        """The face plane x = 2.5 seen from the robot (heading along +x): depth = distance."""
        K = robot.intrinsics
        d = 2.5 - (robot.true_pose.x + 0.04)
        depth = np.full((K.height, K.width), d, dtype=np.float32)
        labels = np.full((K.height, K.width), int(Label.COLUMN), dtype=np.uint8)
        return RgbdFrame(robot.t, robot._texture, depth, K, labels)

    # the map says the goal is at x = 1.5, the robot believes it is there but stands at 1.3
    robot = FakeRobot(pose=Pose2D(1.3, 0.0, 0.0), frame_fn=wall_frame)
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    _target()
    body = _run(_align())
    assert body.status == Status.SUCCESS
    # camera-to-face distance 0.96 +- 0.04 m: the robot drove forward to x = 1.5 +- 0.04
    assert wm.services.robot.true_pose.x == pytest.approx(1.5, abs=0.045)
    # a correction of at most 5 cm: it stops after that however far the depth says
    robot = FakeRobot(pose=Pose2D(1.3, 0.0, 0.0), frame_fn=wall_frame)
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    _target()
    step = build(CorrectStandoff, target="{target}", max_depth_adjust_m=0.05)
    tick_until(_with_perceive(step), status_is(step, Status.SUCCESS), max_ticks=100)
    assert wm.services.robot.true_pose.x == pytest.approx(1.35, abs=0.01)


def test_the_goal_follows_the_face_where_depth_sees_it_beyond_the_turn_limit() -> None:
    def wall_frame(robot):
        """The true face plane x = 2.85, 0.35 m beyond the box's face (x = 2.5)."""
        K = robot.intrinsics
        d = 2.85 - (robot.true_pose.x + 0.04)
        depth = np.full((K.height, K.width), d, dtype=np.float32)
        labels = np.zeros((K.height, K.width), dtype=np.uint8)  # segmentation off
        return RgbdFrame(robot.t, robot._texture, depth, K, labels)

    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), frame_fn=wall_frame)
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    _target()
    body = _run(_align())
    # depth drove the robot 0.35 m on, beyond TurnAgain's 0.3 m from the box's goal: the goal
    # moved with the face, so the alignment holds instead of failing NOT_ALIGNED
    assert body.status == Status.SUCCESS
    assert wm.services.robot.true_pose.x == pytest.approx(1.85, abs=0.045)
    goal = wm.goal_for(Target(1, 2))
    assert goal is not None
    assert goal.x == pytest.approx(1.85, abs=0.01)
    assert goal.face_center_xy[0] == pytest.approx(2.85, abs=0.01)
    assert goal.standoff_m == pytest.approx(1.0, abs=1e-6)
    # the box catches up with the face: the goal is the box's, not moved a second time
    wm.services.mapper._columns[0].center_xy = (3.35, 0.0)
    goal = wm.goal_for(Target(1, 2))
    assert goal is not None and goal.x == pytest.approx(1.85, abs=0.01)
    # a face where the box has it leaves no anchor
    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), frame_fn=_face_frame(0.0, labelled=False))
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    _target()
    assert _run(_align()).status == Status.SUCCESS
    assert wm.faces.standoff_anchors == {}


def test_a_face_beyond_the_longest_correction_is_reached_on_the_next_alignment() -> None:
    def wall_frame(robot):
        """The true face plane x = 3.14, 0.64 m beyond the box's face (x = 2.5)."""
        K = robot.intrinsics
        depth = np.full((K.height, K.width), 3.14 - (robot.true_pose.x + 0.04), np.float32)
        return RgbdFrame(robot.t, robot._texture, depth, K, np.zeros_like(depth, np.uint8))

    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), frame_fn=wall_frame)
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    _target()
    assert _run(_align()).status == Status.SUCCESS
    # the longest correction (0.4 m) and the goal moved as far, the face still 0.24 m further
    assert wm.services.robot.true_pose.x == pytest.approx(1.9, abs=0.02)
    assert wm.goal_for(Target(1, 2)).x == pytest.approx(1.9, abs=0.01)
    # the images fail on distance there; a failed capture undoes shifts along the face only
    assert not wm.clear_shift((1, 2)) and (1, 2) in wm.faces.standoff_anchors
    # the retry corrects the rest from the moved goal: the camera at the stand-off
    assert _run(_align()).status == Status.SUCCESS
    assert 3.14 - (wm.services.robot.true_pose.x + 0.04) == pytest.approx(0.96, abs=0.045)
    assert wm.goal_for(Target(1, 2)).x == pytest.approx(1.9, abs=0.01)


def test_the_wait_ends_a_map_update_after_arrival_when_the_map_is_quiet() -> None:
    # at the goal of face 2, looking at it: only the map can hold the capture back
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], pose=Pose2D(1.5, 0.0, 0.0))
    _target()
    t0 = wm.now()
    wait = build(WaitForMapSettled, target="{target}", settle_s=0.5)
    tick_until(_with_perceive(wait), status_is(wait, Status.SUCCESS), max_ticks=100)
    assert 0.5 <= wm.now() - t0 <= 0.7  # half a second of a quiet map, fed since arrival


def test_the_wait_restarts_when_a_box_near_the_face_changes() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], pose=Pose2D(1.5, 0.0, 0.0))
    _target()
    t0 = wm.now()

    def satellite_merged() -> None:  # 0.8 s in, the box grows 10 cm along the face
        if wm.now() - t0 >= 0.8:
            wm.services.mapper._columns[0].size = (1.0, 1.1)

    body = _run(_align(settle={"settle_s": 1.0}), on_tick=satellite_merged)
    assert body.status == Status.SUCCESS
    assert 1.8 <= wm.now() - t0 <= 2.2  # a second after the change


def test_the_wait_wants_a_measured_face_width_but_not_forever() -> None:
    # the width along face 2 (extent across the yaw, index 1) is the square assumption
    col = FakeColumn(1, (3.0, 0.0), observed=(True, False))
    wm = make_world(columns=[col], pose=Pose2D(1.5, 0.0, 0.0))
    _target()
    t0 = wm.now()

    def measured() -> None:
        if wm.now() - t0 >= 2.5:
            col.observed = (True, True)

    body = _run(_align(settle={"settle_s": 1.0, "max_settle_s": 10.0}), on_tick=measured)
    assert body.status == Status.SUCCESS and 2.5 <= wm.now() - t0 <= 2.8
    wm = make_world(
        columns=[FakeColumn(1, (3.0, 0.0), observed=(True, False))], pose=Pose2D(1.5, 0.0, 0.0)
    )
    _target()
    t0 = wm.now()
    body = _run(_align(settle={"settle_s": 1.0, "max_settle_s": 3.0}))
    assert body.status == Status.SUCCESS and 3.0 <= wm.now() - t0 <= 3.3


def test_correct_lateral_shifts_the_goal_fails_goal_shifted_and_holds_the_shift() -> None:
    # the map's face 2 is centred at y = 0; the real face is centred 0.25 m further along +y
    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), size=(160, 120), frame_fn=_face_frame(0.25))
    col = FakeColumn(1, (3.0, 0.0))
    wm = make_world(columns=[col], robot=robot)
    _target()
    body = _run(_align(settle={"settle_s": 0.5}))
    assert body.status == Status.FAILURE
    assert py_trees.blackboard.Blackboard.get("/align_error") is NavError.GOAL_SHIFTED
    assert (1, 2) not in wm.faces.errors  # a shift is no failure of the face
    assert wm.goal_for(Target(1, 2)).y == pytest.approx(0.25, abs=0.03)
    col.center_xy = (3.0, 0.25)  # the map catches up with the same view: the goal stays
    assert wm.goal_for(Target(1, 2)).y == pytest.approx(0.25, abs=0.03)
    # one correction per face: at the shifted goal the alignment succeeds
    robot.true_pose = Pose2D(1.5, 0.25, 0.0)
    body = _run(_align(settle={"settle_s": 0.5}))
    assert body.status == Status.SUCCESS
    assert py_trees.blackboard.Blackboard.get("/align_error") is NavError.NONE


def test_correct_lateral_with_segmentation_off_shifts_the_goal_by_depth() -> None:
    # the same face 0.25 m along +y, every pixel unlabelled: the depth on the face plane shows it
    robot = FakeRobot(
        pose=Pose2D(1.5, 0.0, 0.0), size=(160, 120), frame_fn=_face_frame(0.25, labelled=False)
    )
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    _target()
    body = _run(_align(settle={"settle_s": 0.5}))
    assert body.status == Status.FAILURE
    assert py_trees.blackboard.Blackboard.get("/align_error") is NavError.GOAL_SHIFTED
    assert wm.goal_for(Target(1, 2)).y == pytest.approx(0.25, abs=0.03)


def test_correct_lateral_within_tolerance_or_switched_off_succeeds() -> None:
    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), size=(160, 120), frame_fn=_face_frame(0.05))
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    _target()
    lat = build(CorrectLateral, target="{target}")
    tick_until(_with_perceive(lat), status_is(lat, Status.SUCCESS, Status.FAILURE), 10)
    assert lat.status == Status.SUCCESS and not wm.faces.offsets
    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), size=(160, 120), frame_fn=_face_frame(0.25))
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    _target()
    off = build(CorrectLateral, target="{target}", max_lateral_adjust_m=0.0)
    tick_until(_with_perceive(off), status_is(off, Status.SUCCESS, Status.FAILURE), 10)
    assert off.status == Status.SUCCESS and not wm.faces.offsets


def test_halting_an_alignment_leaf_stops_the_robot() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], pose=Pose2D(1.5, 0.0, 1.0))
    _target()
    turn = build(TurnToFace, target="{target}")
    tree = _with_perceive(turn)
    tick_until(tree, lambda: wm.services.robot.cmd != (0.0, 0.0), max_ticks=5)
    tree.stop(Status.INVALID)
    assert wm.services.robot.cmd == (0.0, 0.0)


def test_the_wait_holds_until_the_view_from_here_has_reached_the_map() -> None:
    from behaviors.world_model import MissionParams

    # the map is fed every 2 s: a quiet map alone does not end the wait before that
    params = MissionParams(map_period_s=2.0)
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], pose=Pose2D(1.5, 0.0, 0.0), params=params)
    _target()
    warm_up = _with_perceive(build(Perceive))
    tick_until(warm_up, lambda: wm.now() >= 0.3, max_ticks=10)  # fed at the start, not since
    t0 = wm.now()
    wait = build(WaitForMapSettled, target="{target}", settle_s=0.5)
    tick_until(_with_perceive(wait), status_is(wait, Status.SUCCESS), max_ticks=100)
    fed_at = wm.perception.map_t
    assert fed_at >= t0 and wm.now() - t0 >= 0.5
    assert wm.now() - t0 > 1.0  # waited for the next feed, not just half a second


def test_correct_standoff_stops_short_of_an_obstacle_the_grid_has() -> None:
    """The face's pixels say "0.2 m closer", but a crate stands in front of the face (x 1.5 ..
    1.8, in the grid): the correction stops where the navigator's Burger footprint or its
    0.10 m circle 5 cm on would touch it, instead of driving the robot into it (gen:103: a
    Waffle Pi drove into a crate so, aligning at a column face behind it; its 0.15 m circle,
    what the simulator collides, reaches past the polygon's front edge)."""
    from behaviors.testing import FakeCostmap
    from mapping.grid import GridParams, build_grid
    from navigation.footprint import Footprint, body_collides
    from navigation.limits import KinematicLimits
    from navigation.navigator import Navigator

    def wall_frame(robot):
        K = robot.intrinsics
        d = 2.5 - (robot.true_pose.x + 0.04)
        depth = np.full((K.height, K.width), d, dtype=np.float32)
        labels = np.full((K.height, K.width), int(Label.COLUMN), dtype=np.uint8)
        return RgbdFrame(robot.t, robot._texture, depth, K, labels)

    crate = ((1.65, 0.0), (0.3, 1.0), 0.0)
    grid = build_grid(None, [crate], GridParams(assume_free=True), 0.10, (-1.0, -2.0, 4.0, 2.0))
    fp = Footprint.burger()
    robot = FakeRobot(pose=Pose2D(1.2, 0.0, 0.0), frame_fn=wall_frame)
    wm = make_world(
        columns=[FakeColumn(1, (3.0, 0.0))], robot=robot, costmap=FakeCostmap(grid=grid)
    )
    wm.use(navigator=Navigator(KinematicLimits(), footprint=fp))
    _target()
    step = build(CorrectStandoff, target="{target}")
    tick_until(_with_perceive(step), status_is(step, Status.SUCCESS), max_ticks=100)
    assert step.feedback_message == "stand-off correction stopped: an obstacle in the way"
    x = wm.services.robot.true_pose.x
    assert 1.2 < x < 1.4  # it drove, and stopped short of the crate
    radius = KinematicLimits().radius_m
    assert not body_collides(grid, np.array([x, 0.0, 0.0]), fp, radius)[0]
    assert body_collides(grid, np.array([x + 0.05 + 0.01, 0.0, 0.0]), fp, radius)[0]
    assert x + radius < 1.5 - 0.04  # the circle's front stays clear of the crate's face
