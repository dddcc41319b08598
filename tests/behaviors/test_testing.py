"""The test kit itself: docs/testing.md's example (run from the page), Perceive on the real
costmap, FakeRobot kinematics and collisions, fake face goals."""

from __future__ import annotations

import functools
import math
import re
from pathlib import Path

import numpy as np
import pytest
from py_trees.common import Status

from behaviors.base import MissionBehaviour
from behaviors.beliefs import LOG_KEY, PERCEPTION_KEY
from behaviors.perception import Perceive
from behaviors.testing import (
    FakeBox,
    FakeColumn,
    FakeRobot,
    box_face_goals,
    build,
    make_world,
    tick_until,
)
from mapping.costmap import MissionCostmap
from mapping.grid import INSCRIBED_COST, GridParams, OccupancyGrid
from perception.slam.types import TrackingState
from robots.port import Pose2D

ROOT = Path(__file__).resolve().parents[2]


@functools.cache
def _doc_example() -> dict:
    """The namespace of the first Python block under "Testing your own behaviour" in
    docs/testing.md (the page's code, run as it is written)."""
    text = (ROOT / "docs" / "testing.md").read_text(encoding="utf-8")
    section = text.split("## Testing your own behaviour", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None, "docs/testing.md: no python block under 'Testing your own behaviour'"
    namespace: dict = {"__name__": "docs_testing_example"}
    exec(compile(code.group(1), "docs/testing.md", "exec"), namespace)
    return namespace


def test_readme_example() -> None:
    example = _doc_example()
    assert issubclass(example["BackAway"], MissionBehaviour)
    example["test_back_away"]()
    # the example's declared beliefs are what its blackboard client registered
    node = build(example["BackAway"])
    assert node.beliefs.read == {PERCEPTION_KEY} and node.beliefs.write == {LOG_KEY}


def test_perceive_feeds_the_real_costmap_as_the_mission_does() -> None:
    # the test kit on the mission's path: tracked frames' rays into MissionCostmap, the grid
    # rebuilt from the column boxes and the trajectory (no fake in between)
    costmap = MissionCostmap(GridParams(resolution_m=0.05), robot_radius_m=0.10)
    wm = make_world(
        columns=[FakeColumn(1, (2.0, 0.0), size=(0.6, 0.6))],
        costmap=costmap,
        slam_states=[TrackingState.OK] * 5 + [TrackingState.LOST] * 5,
    )
    node = build(Perceive)
    wm.services.robot.drive(0.1, 0.0)
    tick_until(node, lambda: wm.log.tick_index >= 10, max_ticks=10)
    # one observation per tracked frame (ScriptedSlam sees one point per frame), none while lost
    assert costmap.frames_observed == 5
    grid = wm.costmap.grid
    assert isinstance(grid, OccupancyGrid) and wm.costmap.grid_t >= 0.0
    assert grid.cost_at(np.array([2.0, 0.0])) >= INSCRIBED_COST  # the column box is an obstacle
    assert grid.is_free(np.array([0.05, 0.0]))  # where the robot drove is free
    # the point memory is the belief's: the SLAM's point id 0 was seen while tracking
    assert np.isfinite(wm.costmap.memory.seen_times(np.array([0]))[0])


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
    node = build(_doc_example()["BackAway"], distance_m=5.0)
    with pytest.raises(AssertionError, match="not reached in 5 ticks"):
        tick_until(node, lambda: node.status == Status.SUCCESS, max_ticks=5)
