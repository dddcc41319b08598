"""BackOut (behaviors.motion): a Waffle Pi that drove into a dead end too narrow to turn in
backs out along the trail Perceive recorded, with the robot's footprint, until it can turn;
without a trail, a grid or room to turn it fails and says why."""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.motion import BackOut, trail_behind
from behaviors.perception import Perceive
from behaviors.testing import FakeCostmap, FakeRobot, build, make_world, tick_until
from mapping.grid import OccupancyGrid
from navigation.footprint import Footprint, can_turn_around, footprint_collides
from navigation.testing import bent_dead_end
from robots.port import Pose2D
from robots.spec import TurtleBot3Spec

FP = Footprint.waffle_pi()  # 0.31 m wide; a turn in place sweeps a circle of 0.257 m radius


def _dead_end(bend_deg: float) -> tuple[OccupancyGrid, np.ndarray]:
    """``navigation.testing.bent_dead_end``: the grid and the centre line the robot drives in
    by, from (-1, 0) to 0.75 m into the bent leg (2 cm apart)."""
    d = bent_dead_end(bend_deg)
    return d.grid, d.centre_line(0.02, 0.76)


def _drive_in(bend_deg: float):
    """A world whose costmap is the dead end, with the robot moved along its centre line (one
    Perceive tick per point, 0.2 m/s: Perceive's path is the trail) to the bent leg's end."""
    grid, line = _dead_end(bend_deg)
    heading = np.arctan2(*np.diff(line, axis=0)[:, ::-1].T)
    robot = FakeRobot(Pose2D(*line[0], 0.0), spec=TurtleBot3Spec.waffle_pi())
    wm = make_world(robot=robot, costmap=FakeCostmap(grid=grid))
    perceive = build(Perceive)
    for (x, y), yaw in zip(line[1:], heading, strict=True):
        robot.true_pose = Pose2D(float(x), float(y), float(yaw))
        wm.log.tick_index += 1
        perceive.tick_once()
        robot.t += 0.1
    return wm, grid, perceive


def _back_out(wm, perceive, **ports):
    """Tick Perceive + BackOut until it ends; the leaf and the true poses it drove through."""
    node = build(BackOut, **ports)
    tree = py_trees.composites.Sequence("s", memory=False, children=[perceive, node])
    poses = []

    def done() -> bool:
        p = wm.services.robot.true_pose
        poses.append((p.x, p.y, p.yaw))
        return node.status in (Status.SUCCESS, Status.FAILURE)

    tick_until(tree, done, max_ticks=1000)
    return node, np.array(poses)


def test_backout_leaves_a_bent_dead_end_along_the_trail_and_stops_where_it_can_turn() -> None:
    wm, grid, perceive = _drive_in(25.0)
    start = wm.services.robot.true_pose
    assert not can_turn_around(grid, np.array([start.x, start.y]), FP)  # stuck at the end
    assert len(wm.perception.path) == 147  # one entry per frame on the way in
    # 1.95 m of corridor behind it, and the turn's circle must clear the corridor's mouth
    node, poses = _back_out(wm, perceive, max_dist=3.0)
    assert node.status == Status.SUCCESS, node.feedback_message
    # the polygon never touched a wall, and it stopped on the open floor, free to turn
    assert not footprint_collides(grid, poses, FP).any()
    end = poses[-1]
    assert -0.2 < end[0] < 0.0 and can_turn_around(grid, end[:2], FP)  # just out of the mouth
    # it reversed the whole way (0.75 m of bent leg, 1.2 m of straight leg, 0.15 m more),
    # turning with the bend, at 0.08 m/s: 26 s
    log = wm.services.robot.drive_log
    assert all(v <= 0.0 for _, v, _ in log) and min(v for _, v, _ in log) == pytest.approx(-0.08)
    assert abs(poses[-1][2]) < 0.15 and poses[0][2] == pytest.approx(math.radians(25.0))
    assert node.feedback_message == "backed out 2.08 m: room to turn"
    assert len(poses) == pytest.approx(2.08 / 0.08 * 10, abs=3)  # ticks of 0.1 s
    assert wm.services.robot.cmd == (0.0, 0.0)
    assert [e.text for e in wm.log.timeline if e.kind == "recovery"] == ["backout"]


def test_backout_without_a_trail_fails_at_once_and_says_why() -> None:
    grid, _ = _dead_end(25.0)
    wm = make_world(
        robot=FakeRobot(Pose2D(1.5, 0.0, 0.0), spec=TurtleBot3Spec.waffle_pi()),
        costmap=FakeCostmap(grid=grid),
    )
    wm.costmap.grid = grid  # a grid, but no Perceive has run: the path is empty
    node = build(BackOut)
    node.tick_once()
    assert node.status == Status.FAILURE
    assert node.feedback_message == "back-out: no trail to follow (no positions recorded behind)"
    assert all((v, w) == (0.0, 0.0) for _, v, w in wm.services.robot.drive_log)  # stood still
    assert not [e for e in wm.log.timeline if e.kind == "recovery"]  # nothing claims it ran


def test_backout_without_a_grid_fails_and_says_why() -> None:
    wm = make_world()  # the fake costmap's grid is a placeholder, not an occupancy grid
    wm.perception.path.extend([(0.0, 0.0, 0.0, 0.0), (0.1, 0.1, 0.0, 0.0)])
    node = build(BackOut)
    node.tick_once()
    assert node.status == Status.FAILURE and "no occupancy grid" in node.feedback_message


def test_backout_gives_up_without_room_to_turn_within_max_dist() -> None:
    wm, grid, perceive = _drive_in(0.0)
    x0 = wm.services.robot.true_pose.x
    node, poses = _back_out(wm, perceive, max_dist=0.5)
    assert node.status == Status.FAILURE
    assert (
        node.feedback_message == "back-out failed after 0.50 m: no room to turn around within 0.5 m"
    )
    assert 0.5 <= x0 - poses[-1][0] <= 0.6 and not footprint_collides(grid, poses, FP).any()
    assert wm.services.robot.cmd == (0.0, 0.0)


def test_trail_behind_thins_bounds_and_stops_at_a_map_jump() -> None:
    # 0 .. 3 m along x in steps of 1/32 m (97 frames), then 50 frames standing still at the
    # end (SLAM jitter of 1 mm)
    path = [(0.1 * i, i / 32, 0.0, 0.0) for i in range(97)]
    path += [(10.0 + 0.1 * k, 3.0, 0.001 * (k % 2), 0.0) for k in range(50)]
    trail = trail_behind(path, spacing_m=0.05, length_m=1.01)
    # oldest first, the newest position last; every second step (1/16 m >= 5 cm) over 1 m
    assert trail[-1] == pytest.approx((3.0, 0.001)) and len(trail) == 17
    assert trail[0] == pytest.approx((2.0, 0.0))
    assert np.diff(trail[:-1, 0]) == pytest.approx(np.full(15, 1 / 16))
    # a loop closure moved the map between two frames: nothing older than the jump
    jumped = [(0.0, 5.0, 0.0, 0.0), (0.1, 5.02, 0.0, 0.0)] + path[-60:]
    assert trail_behind(jumped)[0][0] == pytest.approx(88 / 32)  # of 87 .. 96: every second one
    assert trail_behind([]).shape == (0, 2)


def test_backout_takes_the_recovery_factorys_footprint_and_limits() -> None:
    """The mission's recovery factory carries the robot's footprint and the navigator's limits:
    BackOut checks that polygon. With a Burger's (a turn sweeps 0.148 m; the corridor is 0.48 m
    wide) the end of the bent leg already has room to turn: a few centimetres back and it is
    done."""
    from navigation.limits import KinematicLimits
    from navigation.recovery import RecoveryMotions

    wm, grid, perceive = _drive_in(25.0)
    wm.use(recovery_factory=RecoveryMotions(KinematicLimits(max_v=0.26), Footprint.burger()))
    node, poses = _back_out(wm, perceive)
    assert node.status == Status.SUCCESS
    travelled = float(np.hypot(*(poses[-1][:2] - poses[0][:2])))
    assert 0.02 <= travelled <= 0.05 and node.feedback_message == (
        f"backed out {travelled:.2f} m: room to turn"
    )
