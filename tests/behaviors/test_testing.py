"""The test kit itself: the README example, FakeRobot kinematics and collisions, fake face goals."""

from __future__ import annotations

import math

import pytest
from py_trees.common import Status

from behaviors.base import MissionBehaviour, port
from behaviors.testing import (
    FakeBox,
    FakeColumn,
    FakeRobot,
    box_face_goals,
    build,
    make_world,
    tick_until,
)
from robots.port import Pose2D


class BackAway(MissionBehaviour):
    """The README's example behaviour: reverse until ``distance_m`` from the origin."""

    INPUT_PORTS = {"distance_m": port(float, 0.5)}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        if abs(self.world.services.robot.get_odometry().pose.x) >= self.inp("distance_m"):
            self.world.services.robot.stop()
            return Status.SUCCESS
        self.world.services.robot.drive(-0.1, 0.0)
        return Status.RUNNING


def test_readme_example() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    node = build(BackAway, distance_m=0.3)
    ticks = tick_until(node, lambda: node.status == Status.SUCCESS, max_ticks=50)
    # 0.1 m/s for 0.1 s per tick: 0.3 m after 30 steps (+ float round-off: the 31st tick sees it)
    assert ticks == 31 and wm.services.robot.cmd == (0.0, 0.0)


def test_fake_robot_integrates_arcs_and_counts_collisions() -> None:
    r = FakeRobot(obstacles=[(1.0, 0.0, 0.2)])
    r.drive(0.5, 0.0)  # clipped to the Burger's 0.22 m/s
    for _ in range(10):
        r.step(0.1)
    assert r.true_pose.x == pytest.approx(0.22) and r.collisions() == 0
    for _ in range(40):
        r.step(0.1)
    assert r.collisions() == 1 and r.true_pose.x < 1.0 - 0.2 - 0.1 + 0.03
    r2 = FakeRobot()
    r2.drive(0.0, 1.0)
    for _ in range(10):
        r2.step(0.1)
    assert r2.true_pose.yaw == pytest.approx(1.0)


def test_box_face_goals_follow_the_design_numbering() -> None:
    goals = box_face_goals(
        7, FakeBox(center_xy=(0.0, 0.0), size=(2.0, 1.0), yaw_rad=math.pi / 2), standoff_m=1.0
    )
    # yaw 90 deg: face 0 (+x of the box) points to world +y, half extent 1.0 -> goal at y = 2
    assert [g.face for g in goals] == [0, 1, 2, 3]
    assert (goals[0].x, goals[0].y) == pytest.approx((0.0, 2.0))
    assert goals[0].yaw == pytest.approx(-math.pi / 2)
    assert (goals[1].x, goals[1].y) == pytest.approx((-1.5, 0.0))


def test_tick_until_reports_when_the_predicate_is_never_met() -> None:
    make_world(pose=Pose2D(0.0, 0.0, 0.0))
    node = build(BackAway, distance_m=5.0)
    with pytest.raises(AssertionError, match="not reached in 5 ticks"):
        tick_until(node, lambda: node.status == Status.SUCCESS, max_ticks=5)
