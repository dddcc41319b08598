"""ExploreForColumns: looks across the viaduct for the partners of unpaired columns, then past
the last known column, and stops when a new one is mapped."""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.explore import OUTSIDE_CORRIDOR, Corridor, DismissStrayColumns, ExploreForColumns
from behaviors.motion import NavigateTo  # noqa: F401 - registry import order as in the trees
from behaviors.perception import Perceive
from behaviors.targets import AllColumnsDone
from behaviors.testing import FakeColumn, FakeCostmap, build, make_world, status_is, tick_until
from robots.port import Pose2D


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


# --- the corridor: columns past the bridge's end (issue 29) ---------------------------------------
# viaduct_6's six inspected columns as the map had them in the clean campaign's attempt 2 (map
# frame: the start is the origin, the viaduct along +x), and the phantoms the segmenter made of
# the scenery past the deck's end: C16 9.0 m past the last pier, C18 a 3.5 m box 7.3 m beside
# the rows (and 10.2 m past the last pier). Then the mission chased them until the 900 s limit.
PIERS = [
    (1, (4.68, -2.47)),
    (2, (4.61, 2.50)),
    (4, (10.74, -2.49)),
    (5, (10.74, 2.53)),
    (10, (16.73, 2.54)),
    (13, (16.75, -2.51)),
]


def _viaduct(extra: list[FakeColumn]):
    cols = [FakeColumn(i, xy, faces_done={0, 1, 2, 3}) for i, xy in PIERS]
    return make_world(columns=cols + extra, pose=Pose2D(17.5, 0.0, 0.0))


def test_phantoms_past_the_end_are_set_aside_and_exploration_stops() -> None:
    wm = _viaduct(
        [
            FakeColumn(16, (25.72, -1.59), n_points=83, found_after_tick=20),
            FakeColumn(18, (26.98, -9.84), size=(3.5, 3.5), n_points=440, found_after_tick=40),
        ]
    )
    ex = build(ExploreForColumns, step_m=4.0, xy_tol_m=0.3, sweep_radps=0.5)
    tick_until(_tree(ex), status_is(ex, Status.SUCCESS, Status.FAILURE), max_ticks=600)
    assert ex.status == Status.FAILURE and ex.feedback_message == "no new column"
    # one viewpoint, 4 m past the farthest pier; the phantoms never moved it on
    assert wm.services.navigator.goals_set == [pytest.approx((20.75, 0.0, 0.0), abs=0.02)]
    reasons = set(wm.faces.skip_reasons.values())
    assert reasons == {OUTSIDE_CORRIDOR} and wm.faces.skipped == {
        (c, f) for c in (16, 18) for f in range(4)
    }
    texts = [e.text for e in wm.log.timeline if e.kind == "explore"]
    assert "column 16 at (25.7, -1.6) is outside the corridor (9.0 m past the farthest " in (
        " ".join(texts)
    )
    assert any("column 18 at (27.0, -9.8)" in t and "(10.2 m past the" in t for t in texts)
    done = build(AllColumnsDone)
    done.tick_once()
    assert done.status == Status.SUCCESS  # the mission ends here, not at its time limit


def test_the_next_pier_inside_the_corridor_is_a_new_column() -> None:
    wm = _viaduct([FakeColumn(20, (22.7, 2.5), found_after_tick=20)])
    dismiss = build(DismissStrayColumns, corridor="{corridor}")
    ex = build(ExploreForColumns, step_m=4.0, xy_tol_m=0.3, corridor="{corridor}")
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), dismiss, ex])
    tick_until(tree, status_is(ex, Status.SUCCESS, Status.FAILURE), max_ticks=600)
    assert ex.status == Status.SUCCESS and not wm.faces.skipped
    corridor = py_trees.blackboard.Blackboard.get("/corridor")
    assert isinstance(corridor, Corridor) and corridor.active and 20 in corridor.accepted


def test_corridor_limits_along_and_across_the_axis() -> None:
    wm = _viaduct([])
    c = Corridor(end_gap_m=8.0, margin_m=4.0)
    c.begin(0.0, [i for i, _ in PIERS])
    ref = c.reference(wm)
    assert len(ref) == 6
    assert c.outside(np.array([24.7, 0.0]), ref) is None  # 7.95 m past the last pier
    assert c.outside(np.array([24.8, 0.0]), ref) == "8.1 m past the farthest inspected column"
    assert c.outside(np.array([-3.4, 2.5]), ref) == "8.0 m before the first inspected column"
    assert c.outside(np.array([10.0, -6.5]), ref) is None  # 3.96 m beside the -y row
    assert c.outside(np.array([10.0, 6.6]), ref) == "4.1 m beside the rows"
    assert Corridor(0.0, 0.0).outside(np.array([1e3, 1e3]), ref) is None  # no limits
    # a viaduct along 90 deg: along is +y, across is x
    turned = Corridor()
    turned.begin(math.pi / 2, [])
    assert turned.outside(np.array([0.0, 30.0]), [FakeColumn(1, (2.5, 20.0))]) == (
        "10.0 m past the farthest inspected column"
    )


def test_dismiss_stray_columns_before_the_target_is_chosen() -> None:
    """A column mapped past the end while the robot inspects one exploration found is set
    aside in front of SelectTarget. Before the first exploration the corridor is inactive and
    every column counts."""
    wm = _viaduct([FakeColumn(30, (40.0, 0.0))])
    dismiss = build(DismissStrayColumns, corridor="{corridor}")
    dismiss.tick_once()
    corridor = py_trees.blackboard.Blackboard.get("/corridor")
    assert dismiss.status == Status.SUCCESS and not wm.faces.skipped and not corridor.active
    corridor.begin(0.0, [i for i, _ in PIERS])  # what the first exploration does
    dismiss.tick_once()
    assert wm.faces.skip_reasons == {(30, f): OUTSIDE_CORRIDOR for f in range(4)}
    assert corridor.dismissed == {30}
    assert py_trees.blackboard.Blackboard.get("/corridor") is corridor  # one, shared
