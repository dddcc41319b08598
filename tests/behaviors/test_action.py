"""The action-leaf base (behaviors.action.ActionLeaf): a start that fails fast, a RUNNING ->
SUCCEEDED run, the failure code on the ``error_code`` port, cancel on pre-emption, and the
shipped leaves that build on it. The leaf under test drives the test kit's FakeRobot straight
ahead, so every number below is a distance the robot really covered at 0.1 m/s, 0.1 s a tick."""

from __future__ import annotations

import math
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from behaviors.action import RUNNING, SUCCEEDED, ActionLeaf, Outcome, failed
from behaviors.align import CorrectLateral, CorrectStandoff, TurnToFace, WaitForMapSettled
from behaviors.base import READ, port
from behaviors.capture import CaptureImages, CaptureViewImage
from behaviors.motion import AdvanceUntilColumnFound, BackUp, NavigateTo, Spin, Wait
from behaviors.perception import Perceive
from behaviors.testing import FakeColumn, FakeNavigator, build, make_world, tick_until
from behaviors.world_model import Target
from navigation.errors import NavError, NavState


class DriveDistance(ActionLeaf):
    """Drive straight at ``speed_mps`` until odometry has covered ``distance_m``; FAILURE
    ``NO_GOAL`` at once for a distance <= 0, ``TIMEOUT`` after ``timeout_s``."""

    INPUT_PORTS = {
        "distance_m": port(float, 0.3, "how far"),
        "speed_mps": port(float, 0.1, "how fast", gt=0.0),
        "timeout_s": port(float, 10.0, "give up after", gt=0.0),
    }
    OUTPUT_PORTS = {"error_code": port(NavError, NavError.NONE, "why it failed")}
    BELIEFS = {"log": READ}

    def __init__(self, name: str = "", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.steps = 0
        self.cancels: list[Status] = []

    def start(self) -> Outcome:
        if self.inp("distance_m") <= 0:
            return failed(NavError.NO_GOAL, "nothing to drive")
        self._t0 = self.world.now()
        self._from = self.services.robot.get_odometry().pose
        return RUNNING

    def step(self) -> Outcome:
        self.steps += 1
        p = self.services.robot.get_odometry().pose
        if math.hypot(p.x - self._from.x, p.y - self._from.y) >= self.inp("distance_m") - 1e-9:
            return SUCCEEDED
        if self.world.now() - self._t0 > self.inp("timeout_s"):
            return failed(NavError.TIMEOUT, "drive timed out")
        self.services.robot.drive(self.inp("speed_mps"), 0.0)
        return Outcome.running("driving")

    def cancel(self) -> None:
        self.cancels.append(self.status)


class NoCodeLeaf(ActionLeaf):
    """Fails on its first step without a code (it has no ``error_code`` port)."""

    INPUT_PORTS: dict = {}
    OUTPUT_PORTS: dict = {}

    def step(self) -> Outcome:
        return failed(None, "gave up")


class NoCodeLeafWithPort(NoCodeLeaf):
    """The same with an ``error_code`` port: a failure must carry a code."""

    OUTPUT_PORTS = {"error_code": port(NavError, NavError.NONE, "why it failed")}


def _error() -> NavError:
    return py_trees.blackboard.Blackboard.get("/err")  # type: ignore[no-any-return]


def test_a_start_that_fails_ends_the_leaf_on_its_first_tick_without_a_step() -> None:
    wm = make_world()
    leaf = build(DriveDistance, distance_m=-1.0, error_code="{err}")
    leaf.tick_once()
    assert leaf.status == Status.FAILURE and leaf.steps == 0
    assert _error() is NavError.NO_GOAL and leaf.feedback_message == "nothing to drive"
    assert leaf.last_outcome == Outcome(NavState.FAILED, NavError.NO_GOAL, "nothing to drive")
    assert wm.services.robot.drive_log == [(0.0, 0.0, 0.0)]  # only the stop of the ending
    assert wm.services.robot.true_pose.x == 0.0


def test_running_until_succeeded_drives_the_distance_and_clears_the_code() -> None:
    wm = make_world()
    leaf = build(DriveDistance, distance_m=0.3, speed_mps=0.1, error_code="{err}")
    py_trees.blackboard.Blackboard.set("/err", NavError.DEADLOCK)  # left by an earlier run
    statuses: list[Status] = []
    tick_until(leaf, lambda: statuses.append(leaf.status) or leaf.status != Status.RUNNING)
    # 0.01 m a tick: 30 ticks driving, the 31st finds the 0.3 m covered
    assert statuses == [Status.RUNNING] * 30 + [Status.SUCCESS]
    assert leaf.steps == 31 and leaf.feedback_message == "driving"
    assert wm.services.robot.true_pose.x == pytest.approx(0.3)
    assert _error() is NavError.NONE and wm.services.robot.cmd == (0.0, 0.0)


def test_a_failure_mid_run_writes_its_code_and_the_next_success_resets_it() -> None:
    wm = make_world()
    slow = build(DriveDistance, distance_m=1.0, speed_mps=0.1, timeout_s=0.5, error_code="{err}")
    n = tick_until(slow, lambda: slow.status == Status.FAILURE)
    assert n == 7  # now() passes 0.5 s on the 7th tick (t = 0.6 s)
    assert _error() is NavError.TIMEOUT and slow.feedback_message == "drive timed out"
    assert wm.services.robot.true_pose.x == pytest.approx(0.06)
    assert wm.services.robot.cmd == (0.0, 0.0)
    short = build(DriveDistance, name="short", distance_m=0.05, error_code="{err}")
    tick_until(short, lambda: short.status == Status.SUCCESS)
    assert _error() is NavError.NONE


def test_preemption_cancels_the_running_action_and_stops_the_robot() -> None:
    wm = make_world()
    guard = py_trees.behaviours.StatusQueue(
        "guard", queue=[Status.SUCCESS] * 5, eventually=Status.FAILURE
    )
    leaf = build(DriveDistance, distance_m=1.0, error_code="{err}")
    tree = py_trees.composites.Sequence("reactive", memory=False, children=[guard, leaf])
    tick_until(tree, lambda: tree.status == Status.FAILURE, max_ticks=10)
    assert leaf.status == Status.INVALID and leaf.cancels == [Status.RUNNING]
    assert leaf.steps == 5 and wm.services.robot.cmd == (0.0, 0.0)
    assert wm.services.robot.drive_log[-2][1:] == (0.1, 0.0)  # it was driving until then
    assert _error() is NavError.NONE  # pre-emption is no failure of the leaf


def test_a_reset_after_it_finished_cancels_with_the_finished_status() -> None:
    make_world()
    leaf = build(DriveDistance, distance_m=0.02)
    tick_until(leaf, lambda: leaf.status == Status.SUCCESS)
    leaf.stop(Status.INVALID)
    assert leaf.cancels == [Status.SUCCESS]


def test_failing_without_a_code_is_refused_only_where_there_is_a_port() -> None:
    make_world()
    plain = build(NoCodeLeaf)
    plain.tick_once()
    assert plain.status == Status.FAILURE and plain.feedback_message == "gave up"
    assert plain.last_outcome is not None and plain.last_outcome.error is None
    with pytest.raises(ValueError, match="NoCodeLeafWithPort name='x'.*without a code"):
        build(NoCodeLeafWithPort, name="x").tick_once()


def test_preempting_navigate_to_cancels_the_navigators_goal() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], navigator=FakeNavigator())
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    nav = build(NavigateTo, target="{target}", error_code="{err}")
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), nav])
    tick_until(tree, lambda: wm.services.robot.cmd != (0.0, 0.0), max_ticks=20)
    assert nav.status == Status.RUNNING and wm.services.navigator.goal is not None
    tree.stop(Status.INVALID)
    assert wm.services.navigator.cancelled == 1 and wm.services.navigator.goal is None
    assert wm.services.robot.cmd == (0.0, 0.0)


@pytest.mark.parametrize(
    "cls",
    [
        TurnToFace,
        CorrectStandoff,
        WaitForMapSettled,
        CorrectLateral,
        NavigateTo,
        AdvanceUntilColumnFound,
        Spin,
        BackUp,
        Wait,
        CaptureImages,
        CaptureViewImage,
    ],
)
def test_the_long_running_leaves_are_action_leaves(cls: type) -> None:
    # they take the base's lifecycle whole: none overrides initialise, update or terminate
    assert issubclass(cls, ActionLeaf)
    for hook in ("initialise", "update", "terminate"):
        assert getattr(cls, hook) is getattr(ActionLeaf, hook), (cls.__name__, hook)
