"""SelectTarget (paper order, fastest tour), FaceDone, AllColumnsDone, SkipFace with the fake map."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.targets import (
    AllColumnsDone,
    FaceDone,
    SelectTarget,
    SkipFace,
    tour_rates,
)
from behaviors.testing import FakeColumn, build, make_world
from behaviors.world_model import Target
from robots.port import Pose2D


def _select(order: str = "paper") -> tuple[SelectTarget, Target | None]:
    node = build(SelectTarget, order=order, target="{target}")
    node.tick_once()
    return node, (node.get_last_output("target") if node.status == Status.SUCCESS else None)


def test_paper_order_picks_column_with_most_points_then_its_nearest_face() -> None:
    wm = make_world(
        columns=[FakeColumn(1, (3.0, 2.0), n_points=50), FakeColumn(2, (4.0, -2.0), n_points=80)]
    )
    node, target = _select()
    # goals at stand-off 1 m: face 2 (-x) at (2.5, -2) is 3.20 m away, face 1 (+y) at (4, -0.5) 4.03 m
    assert target == Target(2, 2)
    assert wm.faces.current_column == 2 and wm.faces.visited_columns == [2]


def test_current_column_is_finished_before_the_next_one() -> None:
    wm = make_world(
        columns=[FakeColumn(1, (3.0, 0.0), n_points=200), FakeColumn(2, (8.0, 0.0), n_points=10)]
    )
    _, t = _select()
    assert t == Target(1, 2)  # the -x face is nearest to the origin
    wm.mark_done(t)
    wm.perception.pose = Pose2D(1.5, 0.0, 0.0)
    _, t2 = _select()
    assert t2 is not None and t2.column_id == 1 and t2.face in (1, 3)
    for f in range(4):
        wm.mark_done(Target(1, f))
    _, t3 = _select()
    assert t3 is not None and t3.column_id == 2


def test_invalid_and_skipped_faces_are_not_selected_and_nothing_open_fails() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0), invalid_faces=frozenset({2}))])
    _, t = _select()
    assert t is not None and t.face != 2
    for f in range(4):
        wm.faces.skipped.add((1, f))
    node, t = _select()
    assert t is None and node.status == Status.FAILURE


def test_tour_order_goes_to_the_first_column_of_the_shortest_tour() -> None:
    # from the origin: near (2, 0), far (10, 0) and (2.5, 6): the shortest tour starts at (2, 0)
    make_world(
        columns=[
            FakeColumn(1, (10.0, 0.0), n_points=500),
            FakeColumn(2, (2.0, 0.0), n_points=5),
            FakeColumn(3, (2.5, 6.0), n_points=9),
        ]
    )
    _, t = _select("tour")
    assert t is not None and t.column_id == 2


def test_tour_order_takes_the_tours_next_face_across_columns() -> None:
    # column 1 (current, one face left: +x, goal (11.5, 0)) lies far along +x, column 2 (3, 0)
    # right ahead of the robot at the origin. The paper order goes to column 1's last face;
    # the tour clears column 2 on the way, starting with its -x face (goal (1.5, 0), straight
    # ahead: 1.5 m and no turn; starting at its -y face instead is 0.2 m longer and turns).
    cols = [FakeColumn(1, (10.0, 0.0), n_points=500), FakeColumn(2, (3.0, 0.0), n_points=5)]
    for order, expected in (("paper", Target(1, 0)), ("tour", Target(2, 2))):
        wm = make_world(columns=cols, pose=Pose2D(0.0, 0.0, 0.0))
        wm.faces.done.update({(1, 1), (1, 2), (1, 3)})
        wm.faces.current_column = 1
        wm.faces.visited_columns.append(1)
        _, t = _select(order)
        assert t == expected, order
    assert wm.faces.current_column == 2 and wm.faces.visited_columns == [1, 2]
    assert [e.text for e in wm.log.timeline if e.kind == "target"] == ["column 2 (5 points)"]


def test_tour_rates_are_the_navigators_speed_and_in_place_turn_cap() -> None:
    from navigation.limits import KinematicLimits
    from navigation.navigator import Navigator, NavParams

    nav = Navigator(KinematicLimits(), NavParams(max_w_radps=1.2, rotate_max_w=0.9))
    assert tour_rates(nav) == pytest.approx((0.22, 0.9))
    assert tour_rates(object()) == pytest.approx((0.22, 2.84))


def test_tour_order_with_max_columns_finishes_the_visited_ones_only() -> None:
    cols = [FakeColumn(1, (3.0, 0.0)), FakeColumn(2, (3.0, 5.0))]
    wm = make_world(columns=cols, pose=Pose2D(3.0, 1.5, -1.5708))
    wm.faces.visited_columns.append(1)
    wm.faces.done.add((1, 1))
    node = build(SelectTarget, order="tour", max_columns=1, target="{target}")
    node.tick_once()
    assert node.status == Status.SUCCESS and node.get_last_output("target").column_id == 1
    for f in range(4):
        wm.faces.done.add((1, f))
    node.tick_once()
    assert node.status == Status.FAILURE and "1 column(s) inspected" in node.feedback_message


def test_unknown_order_is_an_error_naming_the_node() -> None:
    make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    node = build(SelectTarget, order="random", target="{target}")
    with pytest.raises(ValueError, match="order must be one of"):
        node.tick_once()


def test_all_columns_done_face_done_and_skip_face() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    done = build(AllColumnsDone)
    done.tick_once()
    assert done.status == Status.FAILURE
    wm.services.mapper._columns = []  # no column mapped yet: not done either
    done.tick_once()
    assert done.status == Status.FAILURE
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    import py_trees

    py_trees.blackboard.Blackboard.set("/target", Target(1, 0))
    fd = build(FaceDone, target="{target}")
    fd.tick_once()
    assert fd.status == Status.FAILURE
    skip = build(SkipFace, target="{target}")
    skip.tick_once()
    fd.tick_once()
    assert skip.status == Status.SUCCESS and fd.status == Status.SUCCESS
    for f in (1, 2, 3):
        wm.mark_done(Target(1, f))
    done = build(AllColumnsDone)
    done.tick_once()
    assert done.status == Status.SUCCESS
    assert wm.services.mapper.columns()[0].faces_done == {1, 2, 3}


def test_max_columns_limits_the_mission_to_the_first_column() -> None:
    wm = make_world(
        columns=[FakeColumn(1, (3.0, 0.0), n_points=90), FakeColumn(2, (6.0, 0.0), n_points=10)]
    )
    node = build(SelectTarget, target="{target}", max_columns=1)
    node.tick_once()
    for f in range(4):
        wm.mark_done(Target(1, f))
    node.tick_once()
    assert node.status == Status.FAILURE
    done = build(AllColumnsDone, max_columns=1)
    done.tick_once()
    assert done.status == Status.SUCCESS


def test_goals_on_blocked_cells_are_pushed_out_with_the_real_mapper_goals() -> None:
    from mapping.boxes import Box
    from mapping.goals import face_goals
    from mapping.grid import INSCRIBED_COST

    class Grid:
        """An obstacle band 1.4 <= x <= 1.7 right where the -x face's goal (x = 1.5) is."""

        def cost_at(self, xy, outside=0):
            return np.asarray(INSCRIBED_COST if 1.4 - 1e-9 <= xy[0] <= 1.7 else 0)

    class Mapper:
        def face_goals(self, column_id, standoff_m, occupied=None):
            box = Box(np.array([3.0, 0.0]), np.array([1.0, 1.0]), 0.0, 0.0, 4.0)
            return face_goals(column_id, box, standoff_m, occupied=occupied)

    wm = make_world()
    wm.use(mapper=Mapper())
    wm.costmap.grid = Grid()
    g = wm.face_goals(1, 1.0)[2]
    # pushed in 5 cm steps along the normal (-x) until free: 1.50, 1.45, 1.40 blocked, 1.35 free
    assert g.valid and g.x == pytest.approx(1.35) and g.note == "pushed 0.15 m"
    wm.costmap.grid = None
    assert wm.face_goals(1, 1.0)[2].x == pytest.approx(1.5)


def test_a_column_that_leaves_the_map_is_no_target_any_more() -> None:
    wm = make_world(
        columns=[FakeColumn(1, (3.0, 0.0), n_points=90), FakeColumn(2, (6.0, 0.0), n_points=10)]
    )
    _, t = _select()
    assert t is not None and t.column_id == 1
    real = wm.services.mapper.face_goals

    def merged(column_id, standoff_m, occupied=None):
        if column_id == 1:
            raise KeyError(f"no column {column_id} in the map")  # as mapping.ColumnMapper does
        return real(column_id, standoff_m)

    wm.services.mapper.face_goals = merged  # type: ignore[method-assign]
    wm.services.mapper._columns = wm.services.mapper._columns[1:]
    assert wm.goal_for(t) is None
    _, t2 = _select()
    assert t2 is not None and t2.column_id == 2


def test_a_face_captured_while_its_column_left_the_map_still_counts_as_done() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0), n_points=90)])
    wm.services.mapper._columns = []  # merged away while the robot was photographing face 2
    wm.mark_done(Target(1, 2))
    assert (1, 2) in wm.faces.done and wm.face_finished(1, 2)


def test_a_face_photographed_from_a_wrong_width_is_opened_again_once() -> None:
    # face 2 (-x) of a 1 m column photographed from its goal (1.5, 0) while the map thought the
    # column 1 m wide along that face (the square assumption: extent 1 not observed); then the
    # map measures 2 m and the centre moves 0.5 m
    col = FakeColumn(1, (3.0, 0.0), size=(1.0, 1.0), observed=(True, False))
    wm = make_world(columns=[col], pose=Pose2D(1.5, 0.0, 0.0))
    wm.perception.pose = wm.services.robot.true_pose  # what Perceive would have set
    t = Target(1, 2)
    wm.mark_done(t)
    assert wm.reopen_stale_faces() == [] and wm.face_finished(1, 2)
    col.size, col.center_xy = (1.0, 2.0), (3.0, 0.5)
    assert wm.reopen_stale_faces() == [t]
    assert not wm.face_finished(1, 2) and 2 not in col.faces_done
    assert [g.face for g in wm.open_faces(1)] == [0, 1, 2, 3]
    assert "face width 1.00 -> 2.00 m, goal 0.50 m from the images" in wm.log.timeline[-1].text
    # photographed again at the new goal; a further change does not open it a second time
    col.observed = (True, True)
    wm.services.robot.true_pose = Pose2D(1.5, 0.5, 0.0)
    wm.perception.pose = wm.services.robot.true_pose
    wm.mark_done(t)
    col.size, col.center_xy = (1.0, 1.0), (3.0, 0.0)
    assert wm.reopen_stale_faces() == [] and wm.face_finished(1, 2)


def test_a_measured_width_or_a_map_that_only_moves_reopens_nothing() -> None:
    # a measured width that grows later (drift copies merging in) is not a reason to go back
    col = FakeColumn(1, (3.0, 0.0), size=(1.0, 1.0))
    wm = make_world(columns=[col], pose=Pose2D(1.5, 0.0, 0.0))
    wm.perception.pose = wm.services.robot.true_pose
    wm.mark_done(Target(1, 2))
    col.size, col.center_xy = (1.0, 2.0), (3.0, 0.5)
    assert wm.reopen_stale_faces() == [] and wm.face_finished(1, 2)

    col = FakeColumn(1, (3.0, 0.0), size=(1.0, 1.0), observed=(True, False))
    wm = make_world(columns=[col], pose=Pose2D(1.5, 0.0, 0.0))
    wm.perception.pose = wm.services.robot.true_pose
    wm.mark_done(Target(1, 2))
    col.center_xy = (3.0, 0.6)  # a loop closure's shift, or a box that only slid: same width
    assert wm.reopen_stale_faces() == [] and wm.face_finished(1, 2)
    col.size = (1.0, 1.1)  # a small width change: under reopen_width_change_m (0.15 m)
    assert wm.reopen_stale_faces() == []
    wm.services.params.reopen_width_change_m = 0.0  # off
    col.size = (1.0, 3.0)
    assert wm.reopen_stale_faces() == []


def test_skip_face_records_why_the_face_was_given_up() -> None:
    from navigation.errors import NavError

    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    py_trees.blackboard.Blackboard.set("/t", Target(1, 0))
    wm.note_nav_failure(Target(1, 0), NavError.NO_PATH)  # as NavigateTo does
    build(SkipFace, target="{t}").tick_once()
    py_trees.blackboard.Blackboard.set("/t", Target(1, 1))
    wm.event("capture", "C1 f1: failed ['sharpness']")  # as CaptureImages does
    build(SkipFace, target="{t}").tick_once()
    py_trees.blackboard.Blackboard.set("/t", Target(1, 3))
    build(SkipFace, target="{t}").tick_once()
    assert wm.faces.skip_reasons == {
        (1, 0): "no_path",
        (1, 1): "capture_failed",
        (1, 3): "unspecified",
    }
    assert wm.log.nav_failures == 1 and wm.log.nav_failures_by_kind == {"no_path": 1}
    skips = [e.text for e in wm.log.timeline if e.kind == "skip"]
    assert skips[0] == "column 1 face 0 skipped: no_path"


def test_a_face_skipped_while_its_column_was_dropped_opens_again_when_it_returns() -> None:
    from behaviors.perception import Perceive
    from behaviors.testing import tick_until
    from navigation.errors import NavError

    col = FakeColumn(5, (3.0, 0.0), n_points=233)
    wm = make_world(columns=[col])
    mapper = wm.services.mapper
    perceive = build(Perceive)
    # the mapper drops column 5 (too small) while the robot drives to its face 2: NO_GOAL, and
    # the tree skips the face
    mapper._columns = [FakeColumn(1, (8.0, 0.0))]
    wm.note_nav_failure(Target(5, 2), NavError.NO_GOAL)
    py_trees.blackboard.Blackboard.set("/t", Target(5, 2))
    build(SkipFace, target="{t}").tick_once()
    assert wm.faces.skip_reasons == {(5, 2): "no_goal"}
    # a map change without column 5 (column 7 found): nothing to reopen
    mapper._columns.append(FakeColumn(7, (9.0, 0.0), found_after_tick=mapper.updates + 1))
    tick_until(perceive, lambda: len(mapper.columns()) == 2, max_ticks=50)
    assert wm.face_finished(5, 2)
    # column 5 comes back under the same id, 841 points: its face 2 is open again
    col.n_points, col.found_after_tick = 841, mapper.updates + 1
    mapper._columns.append(col)
    tick_until(perceive, lambda: not wm.face_finished(5, 2), max_ticks=50)
    assert [g.face for g in wm.open_faces(5)] == [0, 1, 2, 3]
    assert wm.faces.skip_reasons == {} and (5, 2) not in wm.faces.errors
    assert wm.log.timeline[-1].text == "C5 f2: its column is back: face opened again"
    # dropped and skipped a second time: a flickering column is not chased again
    wm.faces.skipped.add((5, 2))
    wm.faces.skip_reasons[(5, 2)] = "no_goal"
    assert wm.reopen_returned_faces() == [] and wm.face_finished(5, 2)
    # faces skipped for another reason stay skipped though their column is there
    wm.faces.skipped.add((5, 0))
    wm.faces.skip_reasons[(5, 0)] = "not_aligned"
    assert wm.reopen_returned_faces() == [] and wm.face_finished(5, 0)
