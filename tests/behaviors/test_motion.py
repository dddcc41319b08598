"""NavigateTo (goal follows the box, failure reasons, stop on halt),
AdvanceUntilColumnFound (search circle), Spin / BackUp / Wait, the shipped recovery subtree
(BackOut in it: tests/behaviors/test_backout.py), with the fakes."""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.align import TurnToFace
from behaviors.motion import (
    AdvanceUntilColumnFound,
    BackUp,
    NavigateTo,
    Spin,
    Wait,
    depth_clearance_m,
)
from behaviors.perception import Perceive
from behaviors.testing import (
    FakeColumn,
    FakeCostmap,
    FakeNavigator,
    build,
    make_world,
    status_is,
    tick_until,
)
from behaviors.world_model import Target
from navigation.errors import NavError, NavState


def _with_perceive(node: py_trees.behaviour.Behaviour) -> py_trees.composites.Sequence:
    return py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), node])


def test_navigate_to_reaches_the_face_goal_and_stops() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    nav = build(NavigateTo, target="{target}")
    tree = _with_perceive(nav)
    tick_until(tree, status_is(nav, Status.SUCCESS), max_ticks=200)
    p = wm.services.robot.true_pose
    assert math.hypot(p.x - 1.5, p.y) <= wm.services.params.goal_xy_tol_m + 1e-9
    assert wm.services.robot.cmd == (0.0, 0.0)


def test_goal_follows_the_box_when_the_map_moves_it() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    nav = build(NavigateTo, target="{target}")
    tree = _with_perceive(nav)
    tick_until(tree, lambda: wm.services.robot.true_pose.x > 0.5, max_ticks=100)
    wm.services.mapper.move_column(1, 0.0, 0.4)  # the box estimate moves 0.4 m in y
    tick_until(tree, status_is(nav, Status.SUCCESS), max_ticks=300)
    goals = wm.services.navigator.goals_set
    assert goals[0][:2] == pytest.approx((1.5, 0.0)) and goals[-1][:2] == pytest.approx((1.5, 0.4))
    assert wm.services.robot.true_pose.y == pytest.approx(0.4, abs=0.08)


def test_navigation_failure_is_reported_and_halting_stops_the_robot() -> None:
    wm = make_world(
        columns=[FakeColumn(1, (3.0, 0.0))],
        navigator=FakeNavigator(fail_first=1, reason=NavError.DEADLOCK),
    )
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    nav = build(NavigateTo, target="{target}", error_code="{nav_error}")
    assert py_trees.blackboard.Blackboard.get("/nav_error") is NavError.NONE  # seeded
    tree = _with_perceive(nav)
    tick_until(tree, status_is(nav, Status.FAILURE), max_ticks=50)
    assert "deadlock" in nav.feedback_message and wm.log.nav_failures == 1
    assert py_trees.blackboard.Blackboard.get("/nav_error") is NavError.DEADLOCK
    assert wm.log.nav_failures_by_kind == {"deadlock": 1}
    assert wm.faces.errors[(1, 2)] is NavError.DEADLOCK
    wm.services.robot.drive(0.2, 0.0)
    nav.tick_once()  # a new goal run starts and drives ...
    assert nav.status == Status.RUNNING
    nav.stop(Status.INVALID)  # ... then the tree halts it
    assert wm.services.robot.cmd == (0.0, 0.0) and wm.services.navigator.cancelled >= 1


def test_navigate_to_fails_without_a_valid_goal() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0), invalid_faces=frozenset({0}))])
    py_trees.blackboard.Blackboard.set("/target", Target(1, 0))
    nav = build(NavigateTo, target="{target}")
    nav.tick_once()
    assert nav.status == Status.FAILURE and "goal blocked" in nav.feedback_message
    # the timeline says why, like any other navigation failure
    assert wm.log.nav_failures == 1
    assert [e.text for e in wm.log.timeline if e.kind == "navigation"] == [
        "C1 f0: goal_in_collision"
    ]


def test_advance_until_column_found_stops_when_a_column_appears() -> None:
    wm = make_world(columns=[FakeColumn(1, (5.0, 0.0), found_after_tick=20)], wall_depth_m=5.0)
    adv = build(AdvanceUntilColumnFound, speed_mps=0.1)
    # the fake map reveals the column after 20 mapper updates (one per processed frame)
    tick_until(_with_perceive(adv), status_is(adv, Status.SUCCESS), max_ticks=60)
    assert wm.services.robot.true_pose.x == pytest.approx(0.1 * 0.1 * 20, abs=0.05)


def test_advance_turns_a_search_circle_after_max_distance_then_gives_up() -> None:
    wm = make_world(columns=[], wall_depth_m=5.0)
    adv = build(
        AdvanceUntilColumnFound,
        speed_mps=0.2,
        max_distance_m=0.5,
        max_searches=1,
        search_w_radps=1.0,
        search_sweep_deg=180.0,
    )
    tick_until(_with_perceive(adv), status_is(adv, Status.FAILURE), max_ticks=200)
    turned = [w for _, v, w in wm.services.robot.drive_log if v == 0.0 and w > 0]
    assert len(turned) * 0.1 * 1.0 >= 2 * math.pi - 0.1  # one full circle of search
    assert wm.services.robot.true_pose.x == pytest.approx(1.0, abs=0.21)  # 0.5 m, circle, 0.5 m


def test_advance_looks_left_and_right_then_goes_on() -> None:
    wm = make_world(columns=[], wall_depth_m=5.0)
    adv = build(
        AdvanceUntilColumnFound,
        speed_mps=0.2,
        max_distance_m=0.4,
        max_searches=1,
        search_w_radps=0.5,
        search_sweep_deg=90.0,
    )
    yaws = []
    tree = _with_perceive(adv)
    for _ in range(200):
        wm.log.tick_index += 1
        tree.tick_once()
        yaws.append(wm.services.robot.true_pose.yaw)
        if adv.status == Status.FAILURE:
            break
        wm.services.robot.step(0.1)
    assert adv.status == Status.FAILURE
    assert max(yaws) == pytest.approx(math.pi / 2, abs=0.06) and min(yaws) == pytest.approx(
        -math.pi / 2, abs=0.06
    )
    assert abs(yaws[-1]) < 0.06 and wm.services.robot.true_pose.x == pytest.approx(0.8, abs=0.1)


def test_advance_does_not_drive_into_an_obstacle_ahead() -> None:
    wm = make_world(columns=[], wall_depth_m=0.5)
    adv = build(AdvanceUntilColumnFound, stop_distance_m=0.7, max_searches=1)
    tree = _with_perceive(adv)
    for _ in range(30):
        wm.log.tick_index += 1
        tree.tick_once()
        wm.services.robot.step(0.1)
    assert all(v == 0.0 for _, v, _ in wm.services.robot.drive_log)


def test_depth_clearance_uses_the_central_band() -> None:
    from core.camera import CameraIntrinsics, RgbdFrame

    K = CameraIntrinsics.from_hfov(60, 40, 1.0)
    depth = np.full((40, 60), 3.0, dtype=np.float32)
    depth[12:20, 25:35] = 0.4  # something close straight ahead
    depth[35:, :] = 0.2  # floor near the bottom is ignored
    frame = RgbdFrame(0.0, np.zeros((40, 60, 3), np.uint8), depth, K)
    assert depth_clearance_m(frame) == pytest.approx(0.4)
    assert depth_clearance_m(None) == math.inf


@pytest.mark.parametrize(
    ("cls", "ports", "check"),
    [
        (Spin, {"spin_dist": 1.0}, lambda p: abs(p.yaw - 1.0) < 0.15),
        (BackUp, {"backup_dist": 0.2, "backup_speed": 0.1}, lambda p: abs(p.x + 0.2) < 0.02),
        (Wait, {"wait_duration": 1.0}, lambda p: p.x == 0.0 and p.yaw == 0.0),
    ],
)
def test_recovery_motions_run_bounded_and_stop(cls: type, ports: dict, check) -> None:
    wm = make_world()
    node = build(cls, **ports)
    n = tick_until(_with_perceive(node), status_is(node, Status.SUCCESS), max_ticks=100)
    assert n < 30 and check(wm.services.robot.true_pose) and wm.services.robot.cmd == (0.0, 0.0)


def test_navigate_to_is_bounded_in_time() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    wm.use(costmap=None)  # no grid ever arrives
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    nav = build(NavigateTo, target="{target}", timeout_s=3.0)
    n = tick_until(_with_perceive(nav), status_is(nav, Status.FAILURE), max_ticks=100)
    assert n == 31 and nav.feedback_message.startswith("navigation failed: timeout")
    assert wm.services.robot.cmd == (0.0, 0.0) and wm.log.nav_failures_by_kind == {"timeout": 1}


def test_navigate_to_gives_up_past_its_budget_for_the_distance() -> None:
    # a robot that keeps moving (so the progress checker is content) but never gets there
    from types import SimpleNamespace

    class Circling:  # drives round and round, never arriving
        goal = None

        def set_goal(self, goal, xy_tol_m, yaw_tol_rad):
            self.goal = goal

        def update(self, t, pose, vel, grid):
            return SimpleNamespace(
                state=NavState.RUNNING, error=NavError.NONE, reason="approach", v=0.1, w=0.5,
                path=None,
            )  # fmt: skip

        def cancel(self):
            pass

    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    wm.use(navigator=Circling())
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    nav = build(NavigateTo, target="{target}", budget_base_s=2.0, budget_s_per_m=1.0)
    goal = wm.goal_for(Target(1, 2), wm.services.params.standoff_m)
    d0 = math.hypot(goal.x - wm.perception.pose.x, goal.y - wm.perception.pose.y)
    n = tick_until(_with_perceive(nav), status_is(nav, Status.FAILURE), max_ticks=300)
    assert n == pytest.approx(10 * (2.0 + d0), abs=1.5)  # 10 Hz ticks
    assert nav.feedback_message.startswith("navigation failed: over_budget")
    assert wm.log.timeline[-1].text == "C1 f2: over_budget" and wm.log.nav_failures == 1


def test_clear_costmap_drops_points_not_seen_since_until_they_are_seen_again() -> None:
    from behaviors.motion import ClearCostmap

    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    ids = np.array([0, 1, 2, 3])
    xyz = np.array([[1.0, 0.0, 0.5], [1.5, 0.5, 0.5], [9.0, 0.0, 0.5], [2.0, -1.0, 0.5]])
    wm.costmap.memory.note_observed(np.array([0, 1, 2, 3]), 1.0)
    builds = []
    wm.use(
        costmap=FakeCostmap(on_build=lambda memory, **kw: builds.append(memory.cleared(ids, xyz)))
    )
    wm.services.robot.t = 5.0
    wm.costmap.memory.note_observed(np.array([3]), 5.0)  # in view right now
    node = build(ClearCostmap, radius_m=3.0, goal_radius_m=0.0)
    node.tick_once()
    assert node.status == Status.SUCCESS and len(builds) == 1  # the grid was rebuilt at once
    # near and unseen since: cleared; far (9 m) or seen now: kept
    assert builds[0].tolist() == [True, True, False, False]
    wm.costmap.memory.note_observed(np.array([1]), 6.0)  # the camera sees point 1 again: it is back
    assert wm.costmap.memory.cleared(ids, xyz).tolist() == [True, False, False, False]
    assert [e.text for e in wm.log.timeline if e.kind == "recovery"] == ["clear costmap"]


def test_the_grid_remembers_only_points_observed_recently() -> None:
    wm = make_world()
    wm.costmap.memory.note_observed(np.array([0, 2]), 10.0)
    wm.costmap.memory.note_observed(np.array([2, 5]), 100.0)
    ids = np.array([0, 2, 5, 7, -1])  # 7: never observed
    assert wm.costmap.memory.recently_seen(ids, 100.0 - 60.0).tolist() == [
        False,
        True,
        True,
        False,
        False,
    ]
    assert wm.costmap.memory.recently_seen(ids, -np.inf).tolist() == [
        True,
        True,
        True,
        False,
        False,
    ]


# --- error codes and viewpoint regions ------------------------------------------------------------
FACE_TREE = """<root BTCPP_format="4" main_tree_to_execute="Face">
  <include path="recoveries.xml"/>
  <BehaviorTree ID="Face">
    <ReactiveSequence name="Mission">
    <Perceive name="Perceive"/>
    <Fallback name="FaceOrSkip">
      <RecoveryNode name="NavigateWithRecovery" number_of_retries="2">
        <NavigateTo name="NavigateTo" target="{target}" error_code="{nav_error}"
                    standoff_band_m="0.1" max_lateral_m="0.2" max_view_angle_deg="15"/>
        <SubTree ID="NavigationRecovery" name="NavRecovery" error_code="{nav_error}"/>
      </RecoveryNode>
      <SkipFace name="SkipFace" target="{target}"/>
    </Fallback>
    </ReactiveSequence>
  </BehaviorTree>
</root>"""
"""The shipped face subtree's navigation part, with the shipped NavigationRecovery."""


def _face_tree(navigator: FakeNavigator, grid: object = "grid"):
    from trees.loader import load_tree_string

    wm = make_world(
        columns=[FakeColumn(1, (3.0, 0.0))], navigator=navigator, costmap=FakeCostmap(grid=grid)
    )
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))  # goal (1.5, 0), facing +x
    tree = load_tree_string(FACE_TREE, provided_keys=["target"])
    return wm, tree


def _recoveries(wm) -> list[str]:
    return [e.text for e in wm.log.timeline if e.kind == "recovery"]


def test_a_deadlock_backs_out_along_the_trail_then_replans_and_reaches_the_goal() -> None:
    """The Stuck branch's first choice: BackOut reverses along the way the robot came (0.2 m
    in one second of driving before the deadlock) until it can turn, here on open floor after
    a few centimetres; BackUp and Spin are not needed."""
    from mapping.grid import GridParams, build_grid

    grid = build_grid(None, [], GridParams(assume_free=True), 0.1, (-3.0, -3.0, 6.0, 3.0))
    wm, tree = _face_tree(FakeNavigator(fail_first=1, reason=NavError.DEADLOCK), grid)
    root = tree.root
    back_out = next(n for n in root.iterate() if type(n).__name__ == "BackOut")
    x_stuck: list[float] = []

    def done() -> bool:
        if back_out.status == Status.RUNNING and not x_stuck:
            x_stuck.append(wm.services.robot.true_pose.x)
        return root.status in (Status.SUCCESS, Status.FAILURE)

    tick_until(root, done, max_ticks=400)
    assert root.status == Status.SUCCESS and not wm.faces.skipped
    assert _recoveries(wm) == ["backout"]  # no back-up, no spin
    assert x_stuck[0] == pytest.approx(0.2, abs=0.03)  # 1 s at 0.2 m/s, then the deadlock
    assert back_out.feedback_message.startswith("backed out 0.0")
    assert any(v < 0 for _, v, _ in wm.services.robot.drive_log)  # it did drive backwards
    p = wm.services.robot.true_pose
    assert math.hypot(p.x - 1.5, p.y) <= wm.services.params.goal_xy_tol_m + 1e-9


def test_a_deadlock_backs_up_then_replans_and_reaches_the_goal() -> None:
    """Without an occupancy grid (the fake costmap's placeholder) BackOut fails at once and
    says why; the straight BackUp after it in the Stuck branch backs up instead."""
    wm, tree = _face_tree(FakeNavigator(fail_first=1, reason=NavError.DEADLOCK))
    root = tree.root
    tick_until(root, lambda: root.status in (Status.SUCCESS, Status.FAILURE), max_ticks=400)
    assert root.status == Status.SUCCESS and not wm.faces.skipped
    assert _recoveries(wm) == ["backup"]  # no back-out, no costmap clearing, no spin
    back_out = next(n for n in root.iterate() if type(n).__name__ == "BackOut")
    assert "no occupancy grid" in back_out.feedback_message
    assert any(v < 0 for _, v, _ in wm.services.robot.drive_log)  # it did drive backwards
    assert wm.log.nav_failures_by_kind == {"deadlock": 1}
    p = wm.services.robot.true_pose
    assert math.hypot(p.x - 1.5, p.y) <= wm.services.params.goal_xy_tol_m + 1e-9
    assert (1, 2) not in wm.faces.errors  # reached: the failure is history
    # re-planned: the same (nominal) goal sent again after the back-up
    goals = {tuple(round(c, 6) for c in g) for g in wm.services.navigator.goals_set}
    assert goals == {(1.5, 0.0, 0.0)}


def test_a_region_inside_an_obstacle_skips_the_face_without_recovery_motions() -> None:
    """Every pose fails as GOAL_IN_COLLISION: NavigateTo tries the nominal pose and then the
    nearest ones of the region (5 cm lattice, stand-offs 0.9..1.1 m x shifts -0.2..0.2 m: 45
    poses) until its retry budget (``max_tries`` = 4) is spent, each pose once; then the
    recovery subtree fails at once and the face is skipped with the reason."""
    nav = FakeNavigator(fail_when=lambda g: NavError.GOAL_IN_COLLISION, fail_after_s=0.0)
    wm, tree = _face_tree(nav)
    root = tree.root
    tick_until(root, lambda: root.status in (Status.SUCCESS, Status.FAILURE), max_ticks=200)
    assert root.status == Status.SUCCESS  # the Fallback's SkipFace
    assert wm.faces.skipped == {(1, 2)}
    assert wm.faces.skip_reasons == {(1, 2): "goal_in_collision"}
    assert _recoveries(wm) == []
    assert all(v == 0.0 and w == 0.0 for _, v, w in wm.services.robot.drive_log)  # never moved
    tried = [(round(g[0], 3), round(g[1], 3)) for g in nav.goals_set]
    # nominal first, then the 5 cm neighbours in the region's order (a failed goal cell rules
    # out that pose alone): the nearest stand-off 1.0 m ones, then 0.95 m
    assert tried == [(1.5, 0.0), (1.5, -0.05), (1.5, 0.05), (1.55, 0.0)]
    assert wm.log.nav_failures_by_kind == {"goal_in_collision": 4}
    assert py_trees.blackboard.Blackboard.get("/nav_error") is NavError.GOAL_IN_COLLISION
    assert wm.log.timeline[-1].text == "column 1 face 2 skipped: goal_in_collision"


def test_detour_failures_back_off_remember_the_poses_and_give_up() -> None:
    """Issue 29: every goal fails as DETOUR on the first plan (a map that walls the face in).
    Before, NavigateTo sent a new pose every tick (45 per start, 135 over the two recoveries)
    and the same poses again after each recovery. Now each start tries at most ``max_tries`` =
    4 poses, holds still 0.5, 1 and 2 s between them, no pose is sent twice over the starts, and
    a pose whose way failed rules out its neighbours within 0.1 m: 3 starts x 4 = 12 goals, all
    at least 0.1 m apart in (stand-off, shift), then the face is skipped as ``detour``."""
    nav = FakeNavigator(fail_when=lambda g: NavError.DETOUR, fail_after_s=0.0)
    wm, tree = _face_tree(nav)
    root = tree.root
    t_goal: list[float] = []
    set_goal = nav.set_goal

    def timed(goal, xy, yaw):  # type: ignore[no-untyped-def]
        t_goal.append(wm.now())
        set_goal(goal, xy, yaw)

    nav.set_goal = timed  # type: ignore[method-assign]
    tick_until(root, lambda: root.status in (Status.SUCCESS, Status.FAILURE), max_ticks=2000)
    assert wm.faces.skip_reasons == {(1, 2): "detour"}
    assert _recoveries(wm) == ["clear costmap", "spin", "backup"]  # the two recoveries
    assert wm.log.nav_failures_by_kind == {"detour": 12}
    assert len(nav.goals_set) == 12
    # face at x = 2.5 facing -x: stand-off 2.5 - x, shift -y
    sl = [(2.5 - g[0], -g[1]) for g in nav.goals_set]
    assert sl[0] == pytest.approx((1.0, 0.0))
    gaps = [math.hypot(a[0] - b[0], a[1] - b[1]) for i, a in enumerate(sl) for b in sl[:i]]
    assert min(gaps) >= 0.1 - 1e-6
    # the back-off within the first start: 0.5, 1, 2 s (ticks of 0.1 s)
    waits = np.diff(t_goal[:4])
    assert waits == pytest.approx([0.5, 1.0, 2.0], abs=0.11)


def test_an_exhausted_region_fails_at_once_on_the_next_start() -> None:
    """A small region (stand-off 0.95..1.05 m, shift -0.05..0.05 m: 9 poses) whose nominal
    pose fails as NO_PATH: every other pose lies within 0.1 m of it, so the region is exhausted
    after one goal; started again (after a recovery, say), NavigateTo fails at once with the
    remembered code and sends no goal. Reaching the face later clears the memory."""
    nav = FakeNavigator(fail_first=1, reason=NavError.NO_PATH, fail_after_s=0.0)
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], navigator=nav)
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    node = build(
        NavigateTo, target="{target}", standoff_band_m=0.05, max_lateral_m=0.05, error_code="{e}"
    )
    tree = _with_perceive(node)
    tick_until(tree, status_is(node, Status.FAILURE), max_ticks=50)
    assert len(nav.goals_set) == 1 and "viewpoint region exhausted" in node.feedback_message
    assert py_trees.blackboard.Blackboard.get("/e") is NavError.NO_PATH
    tree.stop(Status.INVALID)
    n = tick_until(tree, status_is(node, Status.FAILURE), max_ticks=5)
    assert n == 1 and len(nav.goals_set) == 1  # no goal sent again
    assert [f.error for f in node.memory(Target(1, 2)).failed] == [NavError.NO_PATH]
    assert wm.log.nav_failures == 2  # each failure counted once


def test_nominal_pose_in_collision_the_next_pose_of_the_region_is_used_and_aligned_to() -> None:
    """The nominal goal (1.5, 0) is inside an obstacle; the first pose of the region nearest it
    (the same 1 m stand-off, 5 cm along the face's tangent (0, -1): (1.5, -0.05)) is reached,
    remembered for the face, and TurnToFace aligns from there (its distance check is against
    that pose, not the nominal one)."""

    def blocked(g):
        return NavError.GOAL_IN_COLLISION if math.hypot(g[0] - 1.5, g[1]) < 0.01 else None

    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], navigator=FakeNavigator(fail_when=blocked))
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    nav = build(
        NavigateTo, target="{target}", standoff_band_m=0.05, max_lateral_m=0.1, error_code="{e}"
    )
    tick_until(_with_perceive(nav), status_is(nav, Status.SUCCESS), max_ticks=300)
    vp = wm.faces.viewpoints[(1, 2)]
    assert (vp.standoff_m, vp.lateral_m) == pytest.approx((1.0, 0.05))
    assert wm.services.navigator.goals_set[-1] == pytest.approx((1.5, -0.05, math.atan2(0.05, 1.0)))
    p = wm.services.robot.true_pose
    assert math.hypot(p.x - 1.5, p.y + 0.05) <= wm.services.params.goal_xy_tol_m + 1e-9
    assert wm.log.nav_failures_by_kind == {"goal_in_collision": 1}
    assert [e.kind for e in wm.log.timeline][-2:] == ["navigation", "viewpoint"]
    assert wm.viewpoint_goal(Target(1, 2)).y == pytest.approx(-0.05)
    # it stopped within the 8 cm tolerance of the pose, more than 8.5 cm from the nominal goal
    assert math.hypot(p.x - 1.5, p.y + 0.05) < 0.085 < math.hypot(p.x - 1.5, p.y)
    al = build(TurnToFace, target="{target}", max_offset_m=0.085)
    tick_until(_with_perceive(al), status_is(al, Status.SUCCESS, Status.FAILURE), max_ticks=100)
    assert al.status == Status.SUCCESS


def test_nav_error_is_branches_on_codes_and_refuses_unknown_names() -> None:
    from behaviors.motion import NavErrorIs

    make_world()
    py_trees.blackboard.Blackboard.set("/e", NavError.PROGRESS_TIMEOUT)
    yes = build(NavErrorIs, error_code="{e}", codes="DEADLOCK;PROGRESS_TIMEOUT")
    no = build(NavErrorIs, error_code="{e}", codes="GOAL_IN_COLLISION")
    yes.tick_once()
    no.tick_once()
    assert (yes.status, no.status) == (Status.SUCCESS, Status.FAILURE)
    bad = build(NavErrorIs, error_code="{e}", codes="STUCK")
    with pytest.raises(ValueError, match="'STUCK'"):
        bad.tick_once()


def test_advance_phases_are_an_enum_advance_search_advance() -> None:
    from behaviors.motion import AdvancePhase

    wm = make_world(columns=[], wall_depth_m=5.0)
    adv = build(
        AdvanceUntilColumnFound,
        speed_mps=0.2,
        max_distance_m=0.4,
        max_searches=2,
        search_w_radps=1.0,
        search_sweep_deg=180.0,
    )
    phases: list[AdvancePhase] = []

    def advancing_again() -> bool:
        if adv.phase is not None and (not phases or phases[-1] is not adv.phase):
            phases.append(adv.phase)
        return phases[-2:] == [AdvancePhase.SEARCH, AdvancePhase.ADVANCE]

    tick_until(_with_perceive(adv), advancing_again, max_ticks=200)
    # the way ahead is clear after the search: CLEAR hands over to ADVANCE in the same tick
    assert phases == [AdvancePhase.ADVANCE, AdvancePhase.SEARCH, AdvancePhase.ADVANCE]
    assert wm.services.robot.cmd[0] > 0.0
