"""ExploreForColumns: looks across the viaduct for the partners of unpaired columns, then past
the last known column, and stops when a new one is mapped."""

from __future__ import annotations

import math

import py_trees
import pytest
from py_trees.common import Status

from behaviors.explore import ExploreForColumns
from behaviors.motion import NavigateTo  # noqa: F401 - registry import order as in the trees
from behaviors.perception import Perceive
from behaviors.testing import FakeColumn, FakeCostmap, build, make_world, status_is, tick_until


def _tree(node):
    return py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), node])


def test_explore_succeeds_when_a_new_column_appears() -> None:
    wm = make_world(
        columns=[
            FakeColumn(1, (3.0, -1.0)),
            FakeColumn(2, (3.0, 1.0)),
            FakeColumn(3, (9.0, 0.0), found_after_tick=30),
        ]
    )
    ex = build(ExploreForColumns, step_m=4.0)
    n = tick_until(_tree(ex), status_is(ex, Status.SUCCESS, Status.FAILURE), max_ticks=200)
    assert ex.status == Status.SUCCESS and n == 30
    assert wm.services.navigator.goals_set[0] == pytest.approx(
        (7.0, 0.0, 0.0)
    )  # 4 m past x = 3, mid-row


def test_explore_looks_all_around_at_the_goal_and_finds_a_column_behind() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0)), FakeColumn(2, (3.0, -3.0))])
    wm.services.mapper._columns[1].found_after_tick = 10**6  # only once the robot turns to face it
    ex = build(ExploreForColumns, step_m=2.0, xy_tol_m=0.2, sweep_radps=0.5)
    tree = _tree(ex)
    facing_it = False

    def seen() -> bool:
        nonlocal facing_it
        # column 2 is behind and to the right of the goal (5, 0): mapped once the robot faces -y
        if abs(math.remainder(wm.services.robot.true_pose.yaw + math.pi / 2, 2 * math.pi)) < 0.3:
            facing_it = True
            wm.services.mapper._columns[1].found_after_tick = 0
        return ex.status in (Status.SUCCESS, Status.FAILURE)

    tick_until(tree, seen, max_ticks=600)
    assert facing_it and ex.status == Status.SUCCESS
    assert wm.services.robot.true_pose.x == pytest.approx(5.0, abs=0.2)
    assert ("explore", "looking around") in [(e.kind, e.text) for e in wm.log.timeline]


def test_explore_fails_when_nothing_more_is_found_or_out_of_range() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    ex = build(ExploreForColumns, step_m=2.0, xy_tol_m=0.2, sweep_deg=0.0)
    tick_until(_tree(ex), status_is(ex, Status.FAILURE), max_ticks=300)
    assert (
        wm.services.robot.true_pose.x == pytest.approx(5.0, abs=0.2)
        and ex.feedback_message == "no new column"
    )
    swept = build(ExploreForColumns, step_m=2.0, xy_tol_m=0.2, sweep_radps=0.5)
    n = tick_until(_tree(swept), status_is(swept, Status.FAILURE), max_ticks=600)
    assert swept.feedback_message == "no new column"
    assert n >= 2 * math.pi / (0.5 * 0.1)  # a full turn at 0.5 rad/s, 10 Hz ticks
    far = build(ExploreForColumns, step_m=100.0)
    far.tick_once()
    assert far.status == Status.FAILURE and "range" in far.feedback_message


def test_the_grid_is_rebuilt_for_the_exploration_goal_before_the_first_plan() -> None:
    """The grid's bounds follow the navigator's goal; one built before the goal was set would put
    a goal beyond the known columns off the grid (read as blocked)."""
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    built_for = []
    nav = wm.services.navigator
    wm.use(
        costmap=FakeCostmap(on_build=lambda **kw: built_for.append(nav.goals_set[-1:]) or "grid")
    )
    ex = build(ExploreForColumns, step_m=4.0)
    ex.tick_once()
    assert built_for and built_for[-1] == [pytest.approx((7.0, 0.0, 0.0))]


def test_an_unpaired_column_sends_the_robot_across_the_viaduct_first() -> None:
    # the fault benchmark's failure: only C2 of viaduct_2's pier was mapped (4.5, 2.5), and the
    # explorer looked 4 m further along its row, 6.4 m from C1 at (4.5, -2.5)
    wm = make_world(columns=[FakeColumn(1, (4.5, 2.5)), FakeColumn(2, (4.5, -2.5))])
    wm.services.mapper._columns[1].found_after_tick = 10**6
    ex = build(ExploreForColumns, xy_tol_m=0.2, sweep_radps=0.5)
    tree = _tree(ex)

    def seen() -> bool:
        p = wm.services.robot.true_pose
        facing = abs(math.remainder(p.yaw + math.pi / 2, 2 * math.pi)) < 0.5
        if facing and math.hypot(p.x - 4.5, p.y + 2.5) < 2.7:
            wm.services.mapper._columns[1].found_after_tick = 0
        return ex.status in (Status.SUCCESS, Status.FAILURE)

    tick_until(tree, seen, max_ticks=1500)
    assert ex.status == Status.SUCCESS
    # the viewpoint is on the axis, 2.5 m from the mirror image; nothing further along was tried
    assert wm.services.navigator.goals_set == [pytest.approx((4.5, 0.0, 0.0))]
    texts = [e.text for e in wm.log.timeline if e.kind == "explore"]
    assert texts[0] == "looking for more columns across the viaduct at (4.5, 0.0)"


def test_viewpoints_are_tried_in_turn_and_never_twice() -> None:
    wm = make_world(columns=[FakeColumn(1, (4.5, 2.5)), FakeColumn(2, (9.0, 0.3))])
    ex = build(ExploreForColumns, xy_tol_m=0.2, sweep_deg=0.0)
    tree = _tree(ex)
    tick_until(tree, status_is(ex, Status.FAILURE), max_ticks=800)
    assert ex.feedback_message == "no new column"
    # across from (4.5, 2.5) first; (9.0, 0.3) is too near the axis to have a mirror image;
    # then 4 m past the farthest column, between the rows (mean across 1.4 m)
    assert wm.services.navigator.goals_set == [
        pytest.approx((4.5, 0.0, 0.0)),
        pytest.approx((13.0, 1.4, 0.0)),
    ]
    again = tick_until(tree, status_is(ex, Status.FAILURE), max_ticks=5)
    assert again == 1 and ex.feedback_message == "every viewpoint explored"
    assert len(wm.services.navigator.goals_set) == 2
    far = build(ExploreForColumns, step_m=100.0, look_across=False)
    far.tick_once()
    assert far.status == Status.FAILURE and "range" in far.feedback_message
