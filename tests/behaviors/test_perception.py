"""Perceive (once per tick, map-frame pose, label lookup, dead reckoning while lost),
IsTrackingOk and RecoverTracking with scripted SLAM."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.perception import IsTrackingOk, Perceive, RecoverTracking, perceive_step
from behaviors.testing import FakeColumn, build, make_world, status_is, tick_until
from core.labels import Label
from perception.slam.types import TrackingState
from robots.port import Pose2D


def test_perceive_runs_once_per_tick_whatever_the_number_of_nodes() -> None:
    wm = make_world()
    tree = py_trees.composites.Sequence(
        "s", memory=False, children=[build(Perceive, name="p1"), build(Perceive, name="p2")]
    )
    tick_until(tree, lambda: wm.log.tick_index >= 5, max_ticks=5)
    assert wm.services.slam.calls == 5 and wm.services.mapper.updates == 5


def test_map_pose_comes_from_slam_through_the_camera_mount() -> None:
    wm = make_world(pose=Pose2D(1.0, -2.0, 0.3))
    wm.log.tick_index = 1
    perceive_step(wm)
    assert (wm.perception.pose.x, wm.perception.pose.y, wm.perception.pose.yaw) == pytest.approx(
        (1.0, -2.0, 0.3)
    )
    assert (
        wm.perception.tracking is TrackingState.OK
        and wm.perception.frame_tick == 1
        and len(wm.perception.path) == 1
    )


def test_observed_labels_are_read_at_the_point_pixels() -> None:
    wm = make_world()
    seen = {}

    def update(ids, labels, map_ids, map_xyz, culled_ids=None, viewpoint_xy=None):
        seen["labels"] = np.asarray(labels).tolist()
        return False

    wm.services.mapper.update = update  # type: ignore[method-assign]
    perceive_step(wm)
    assert seen["labels"] == [int(Label.COLUMN)]


def test_tracking_loss_dead_reckons_on_odometry_and_is_reported() -> None:
    wm = make_world(slam_states=["OK", "OK", "LOST", "LOST", "LOST", "OK"])
    ok = build(IsTrackingOk, grace_s=0.0)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), ok])
    wm.services.robot.drive(0.2, 0.0)
    statuses = []
    for _ in range(6):
        wm.log.tick_index += 1
        tree.tick_once()
        statuses.append(ok.status)
        wm.services.robot.step(0.1)
    assert statuses == [
        Status.SUCCESS,
        Status.SUCCESS,
        Status.FAILURE,
        Status.FAILURE,
        Status.FAILURE,
        Status.SUCCESS,
    ]
    assert [e.text for e in wm.log.timeline] == ["tracking lost", "tracking recovered"]
    # while lost, the pose advanced with the wheels: 0.2 m/s for 0.1 s per tick
    assert wm.perception.path[4][1] == pytest.approx(0.08, abs=1e-9)


def test_recover_tracking_turns_back_to_the_last_good_heading() -> None:
    # tracking is lost after the robot turned 1 rad; it comes back once the robot looks back
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    wm.services.slam.states = lambda i: (
        "OK" if i == 0 or abs(wm.services.robot.true_pose.yaw) < 0.1 else "LOST"
    )
    wm.log.tick_index = 1
    perceive_step(wm)
    wm.services.robot.true_pose = Pose2D(0.0, 0.0, 1.0)
    rec = build(RecoverTracking)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), rec])
    n = tick_until(tree, status_is(rec, Status.SUCCESS, Status.FAILURE), max_ticks=100)
    assert rec.status == Status.SUCCESS and n < 40
    assert abs(wm.services.robot.true_pose.yaw) < 0.1 and wm.services.robot.cmd == (0.0, 0.0)


def test_recover_tracking_gives_up_after_its_timeout() -> None:
    wm = make_world(slam_states=["OK", "LOST"])
    rec = build(RecoverTracking, timeout_s=2.0)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), rec])
    n = tick_until(tree, status_is(rec, Status.FAILURE), max_ticks=100)
    assert 20 <= n <= 24 and "not recovered" in rec.feedback_message
    assert wm.services.robot.cmd == (0.0, 0.0) and math.isfinite(wm.perception.pose.x)


def test_frame_period_skips_frames_and_dead_reckons_between() -> None:
    wm = make_world()
    node = build(Perceive, frame_period_s=0.3)
    wm.services.robot.drive(0.1, 0.0)
    tick_until(node, lambda: wm.log.tick_index >= 10, max_ticks=10)
    assert wm.services.slam.calls == 4  # t = 0, 0.3, 0.6, 0.9
    assert wm.perception.pose.x == pytest.approx(
        0.09, abs=1e-9
    )  # 9 steps of 0.01 m, odometry in between


def test_a_raising_slam_counts_as_tracking_loss_then_fails_the_node() -> None:
    wm = make_world()

    def broken(frame, odom=None):
        raise IndexError("boolean index did not match")

    wm.services.slam.track = broken  # type: ignore[method-assign]
    node = build(Perceive, max_errors=5)
    statuses = []
    for _ in range(5):
        wm.log.tick_index += 1
        node.tick_once()
        statuses.append(node.status)
    assert statuses == [Status.SUCCESS] * 4 + [Status.FAILURE]
    assert wm.perception.tracking is TrackingState.LOST and wm.log.stats["perception_errors"] == 5
    assert wm.log.timeline[0].text.startswith("SLAM raised IndexError")


def _slam_shifted_from_call_11(
    wm, dy_m: float, corrected: bool = False, correction: str = "loop"
) -> None:
    """From its 11th call the scripted SLAM reports the pose ``dy_m`` sideways; with
    ``corrected`` that 11th frame says a ``correction`` (loop closure or compass) moved the map."""
    real_track = wm.services.slam.track

    def shifted(frame, odom=None):
        r = real_track(frame, odom)
        if wm.services.slam.calls > 10 and r.T_map_cam is not None:
            T = r.T_map_cam.copy()
            T[1, 3] += dy_m
            first = corrected and wm.services.slam.calls == 11
            r = dataclasses.replace(
                r, T_map_cam=T, map_corrected=first, correction=correction if first else ""
            )
        return r

    wm.services.slam.track = shifted  # type: ignore[method-assign]


def _drive_ticking(wm, ticks: int) -> list:
    """Drive ahead at 0.1 m/s under Perceive + IsTrackingOk; (status, map y) per tick."""
    ok = build(IsTrackingOk, grace_s=0.0)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), ok])
    wm.services.robot.drive(0.1, 0.0)
    seen = []
    for _ in range(ticks):
        wm.log.tick_index += 1
        tree.tick_once()
        seen.append((ok.status, round(wm.perception.pose.y, 3)))
        wm.services.robot.step(0.1)
    return seen


def test_slam_that_contradicts_the_wheels_is_overruled_then_believed_again() -> None:
    wm = make_world()
    _slam_shifted_from_call_11(wm, 1.0)  # SLAM jumps 1 m sideways at call 11
    seen = _drive_ticking(wm, 170)
    assert seen[9] == (Status.SUCCESS, 0.0)
    assert all(s == (Status.FAILURE, 0.0) for s in seen[10:160])  # overruled: odometry pose, y = 0
    assert seen[160] == (Status.SUCCESS, 1.0)  # 15 s later SLAM is believed again
    assert wm.log.stats["gate_rejections"] == 1


def test_a_loop_closure_jump_is_believed_and_the_map_is_rebuilt() -> None:
    wm = make_world()
    flushed = []
    wm.services.mapper.flush = lambda: flushed.append(wm.log.tick_index) or False  # type: ignore[method-assign]
    _slam_shifted_from_call_11(wm, 0.6, corrected=True)  # from call 11 the map is 0.6 m over
    seen = _drive_ticking(wm, 30)
    # unlike a jump of its own, the corrected pose is taken at once and kept, tracking stays OK
    assert all(s == (Status.SUCCESS, 0.6) for s in seen[10:]), seen[8:14]
    assert wm.log.stats.get("gate_rejections", 0) == 0 and wm.log.stats["loop_closures"] == 1
    assert flushed == [11]  # every box refitted on the corrected points, once
    assert any(e.kind == "slam" and "loop closure" in e.text for e in wm.log.timeline)


def test_a_compass_correction_is_counted_and_reported_as_such() -> None:
    wm = make_world()
    wm.services.mapper.flush = lambda: False  # type: ignore[method-assign]
    _slam_shifted_from_call_11(wm, 0.02, corrected=True, correction="compass")
    seen = _drive_ticking(wm, 20)
    assert all(s == (Status.SUCCESS, 0.02) for s in seen[10:]), seen[8:14]
    assert wm.log.stats["compass_corrections"] == 1 and "loop_closures" not in wm.log.stats
    texts = [e.text for e in wm.log.timeline if e.kind == "slam"]
    assert len(texts) == 1 and texts[0].startswith("compass correction"), texts


def test_slow_drift_is_caught_and_a_slam_back_on_track_is_believed_at_once() -> None:
    wm = make_world()
    real_track = wm.services.slam.track
    offset = {"y": 0.0}

    def drifting(frame, odom=None):
        r = real_track(frame, odom)
        if r.T_map_cam is None:
            return r
        T = r.T_map_cam.copy()
        T[1, 3] += offset["y"]
        return type(r)(r.t, r.state, T, r.point_ids, r.pixels, r.xyz, r.is_keyframe, r.n_inliers)

    wm.services.slam.track = drifting  # type: ignore[method-assign]
    node = build(Perceive)
    wm.services.robot.drive(0.1, 0.0)
    lost_at = None
    for i in range(60):
        offset["y"] = (
            0.1 * max(0, i - 10) * 0.1 if i < 40 else 0.0
        )  # 0.1 m/s sideways from 1 s, back on track at 4 s
        wm.log.tick_index += 1
        node.tick_once()
        if wm.perception.tracking is TrackingState.LOST and lost_at is None:
            lost_at = i
        wm.services.robot.step(0.1)
        if i == 39:
            assert wm.perception.tracking is TrackingState.LOST
    # caught once the drift since the trusted pose 2 s back exceeds 0.12 m + 10 % of the 0.2 m
    # driven: offset(25) - offset(5) = 0.15 m > 0.14 m
    assert lost_at == 25
    # back on track: believed at once
    assert wm.perception.tracking is TrackingState.OK and abs(wm.perception.pose.y) < 1e-9


def test_is_tracking_ok_tolerates_a_short_loss() -> None:
    wm = make_world(slam_states=["OK"] * 3 + ["LOST"] * 5 + ["OK"] * 3 + ["LOST"] * 20)
    ok = build(IsTrackingOk, grace_s=1.0)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), ok])
    seen = []
    for _ in range(30):
        wm.log.tick_index += 1
        tree.tick_once()
        seen.append(ok.status == Status.SUCCESS)
        wm.services.robot.step(0.1)
    assert all(seen[:21])  # 0.5 s lost: tolerated
    assert seen.index(False) == 21  # lost from tick 11, failing once 1.0 s has passed


def test_the_timeline_says_which_column_the_map_added_removed_or_merged() -> None:
    from types import SimpleNamespace

    from behaviors.perception import _map_events
    from mapping.boxes import Box
    from mapping.parametric_map import MapParams, ParametricMap

    wm = make_world()
    pmap = ParametricMap(MapParams(remove_after=1))
    wm.use(mapper=SimpleNamespace(map=pmap, columns=pmap.columns))

    def box(x: float, w: float = 1.0) -> Box:
        return Box(np.array([x, 0.0]), np.array([w, 1.0]), 0.0, 0.0, 3.0, 300, 0.9)

    pmap.offer(4, box(3.0))
    pmap.offer(9, box(3.1))
    _map_events(wm, True)
    pmap.absorb(4, 9)
    pmap.offer(4, box(3.0, w=9.0))
    _map_events(wm, False)
    _map_events(wm, False)  # nothing new: nothing written twice
    assert [e.text for e in wm.log.timeline if e.kind == "map"] == [
        "column 4 found (300 points)",
        "column 9 found (300 points)",
        "column 4 absorbed 9",
        "column 4 removed: too_big",
    ]


def test_a_new_column_rebuilds_the_grid_at_once_to_hold_its_goals() -> None:
    from behaviors.testing import FakeCostmap

    built: list[int] = []
    costmap = FakeCostmap(on_build=lambda **kw: built.append(len(kw["boxes"])) or "grid")
    wm = make_world(columns=[FakeColumn(3, (6.0, 0.0), found_after_tick=3)], costmap=costmap)
    wm.services.params.grid_period_s = 1000.0  # no rebuild for time's sake in this test
    perceive = build(Perceive)
    tick_until(perceive, lambda: bool(wm.services.mapper.columns()), max_ticks=100)
    # the first grid, without the column; the column found: the grid rebuilt in the same tick
    assert built == [0, 1]
    tick_until(perceive, lambda: wm.services.mapper.updates >= 6, max_ticks=100)
    assert built == [0, 1]  # map updates without a new column wait for the grid period


def test_a_face_where_tracking_is_lost_three_times_is_skipped() -> None:
    from behaviors.world_model import Target

    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], slam_states=["OK", "LOST"])
    wm.faces.current_target = Target(1, 2)
    for n in (1, 2):
        build(RecoverTracking).initialise()
        assert wm.faces.tracking_losses[(1, 2)] == n and not wm.face_finished(1, 2)
    build(RecoverTracking).initialise()
    assert (1, 2) in wm.faces.skipped
    assert wm.log.timeline[-1].text == "column 1 face 2 skipped: tracking_lost"
    assert wm.faces.skip_reasons == {(1, 2): "tracking_lost"}
    build(RecoverTracking).initialise()  # a finished face counts no more
    assert wm.faces.tracking_losses[(1, 2)] == 3


def test_the_shipped_face_subtree_stops_when_its_face_is_skipped_meanwhile() -> None:
    from behaviors.world_model import Target
    from trees.loader import load_tree

    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    tree = load_tree("inspect_one_column")
    nav = [
        n
        for n in tree.root.iterate()
        if n.name.endswith("WhileOpen.Acquire.NavigateWithRecovery.NavigateTo")
    ][0]
    tick_until(tree.root, status_is(nav, Status.RUNNING), max_ticks=200)
    t = wm.faces.current_target
    assert isinstance(t, Target) and nav.status == Status.RUNNING
    wm.faces.skipped.add(t.key())  # what RecoverTracking does on the third loss
    tree.root.tick_once()
    assert nav.status != Status.RUNNING
    tree.root.tick_once()  # the next face is chosen
    assert wm.faces.current_target is not None and wm.faces.current_target.key() != t.key()
    assert sum(e.kind == "skip" for e in wm.log.timeline) == 0  # SkipFace does not log it again


def test_recover_tracking_turns_then_backs_then_waits_in_enum_phases() -> None:
    from behaviors.perception import RecoveryPhase

    wm = make_world(slam_states=lambda i: TrackingState.OK if i == 0 else TrackingState.LOST)
    wm.log.tick_index = 1
    perceive_step(wm)  # tracking OK at the origin, heading 0
    wm.services.robot.true_pose = Pose2D(0.3, 0.0, 1.0)  # then lost 0.3 m on, turned 1 rad
    rec = build(RecoverTracking, timeout_s=30.0)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), rec])
    phases: list[RecoveryPhase] = []

    def waiting() -> bool:
        if rec.phase is not None and (not phases or phases[-1] is not rec.phase):
            phases.append(rec.phase)
        return rec.phase is RecoveryPhase.WAIT

    tick_until(tree, waiting, max_ticks=200)
    assert phases == [RecoveryPhase.TURN, RecoveryPhase.BACK, RecoveryPhase.WAIT]
    pose = wm.services.robot.true_pose
    assert abs(pose.yaw) < 0.06  # turned back to the last good heading
    assert math.hypot(pose.x, pose.y) < 0.3 - 0.25  # and reversed most of the way it came


def test_perceive_refuses_a_tracking_state_that_is_not_the_enum() -> None:
    wm = make_world()
    real_track = wm.services.slam.track

    def text_state(frame, odom=None):
        return dataclasses.replace(real_track(frame, odom), state="OK")

    wm.services.slam.track = text_state  # type: ignore[method-assign]
    with pytest.raises(TypeError, match="ScriptedSlam.track.. returned state 'OK'"):
        perceive_step(wm)
