"""The odometry gate and pose fusion on hand-computed numbers."""

from __future__ import annotations

import math

import pytest

from core.geometry import Pose2D, compose, inverse, relative
from perception.slam.odometry_gate import GateParams, OdometryGate, PoseFusion, motion_agrees

P = GateParams()


def test_pose_algebra_on_numbers() -> None:
    a = Pose2D(1.0, 2.0, math.pi / 2)
    b = Pose2D(1.0, 0.0, 0.0)
    c = compose(a, b)  # one metre along a's x axis, which points along the map's y
    assert (c.x, c.y, c.yaw) == pytest.approx((1.0, 3.0, math.pi / 2))
    ident = compose(a, inverse(a))
    assert (ident.x, ident.y, ident.yaw) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    r = relative(a, c)
    assert (r.x, r.y, r.yaw) == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)


def test_tolerance_grows_with_the_distance_driven() -> None:
    o0, o1 = Pose2D(0.0, 0.0, 0.0), Pose2D(1.0, 0.0, 0.0)  # the wheels drove 1 m
    s0 = Pose2D(5.0, 5.0, 0.0)
    # allowed: 0.12 m + 0.10 m/m x 1 m = 0.22 m
    assert motion_agrees(s0, Pose2D(6.0, 5.21, 0.0), o0, o1, P)
    assert not motion_agrees(s0, Pose2D(6.0, 5.23, 0.0), o0, o1, P)
    # standing still: 0.12 m only
    assert motion_agrees(s0, Pose2D(5.11, 5.0, 0.0), o0, o0, P)
    assert not motion_agrees(s0, Pose2D(5.13, 5.0, 0.0), o0, o0, P)


def test_yaw_tolerance_grows_with_the_angle_turned() -> None:
    o0, o1 = Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 1.0)  # turned 1 rad on the spot
    s0 = Pose2D(0.0, 0.0, 0.0)
    # allowed: 0.12 + 0.10 x 1 = 0.22 rad
    assert motion_agrees(s0, Pose2D(0.0, 0.0, 1.21), o0, o1, P)
    assert not motion_agrees(s0, Pose2D(0.0, 0.0, 1.23), o0, o1, P)


def test_prediction_is_applied_in_the_slam_frame() -> None:
    # odometry's frame is turned 90 degrees from the map's: 1 m forward is +y in the map
    o0, o1 = Pose2D(0.0, 0.0, 0.0), Pose2D(1.0, 0.0, 0.0)
    s0 = Pose2D(0.0, 0.0, math.pi / 2)
    assert motion_agrees(s0, Pose2D(0.0, 1.0, math.pi / 2), o0, o1, P)
    assert not motion_agrees(s0, Pose2D(1.0, 0.0, math.pi / 2), o0, o1, P)


def test_a_jump_is_rejected_once_then_quietly() -> None:
    g = OdometryGate()
    o = Pose2D(0.0, 0.0, 0.0)
    assert g.check(0.0, Pose2D(0.0, 0.0, 0.0), o).accepted
    first = g.check(0.1, Pose2D(0.5, 0.0, 0.0), o)  # 0.5 m jump while standing
    assert not first.accepted and first.rejection
    assert first.event == "SLAM pose disagrees with wheel odometry"
    again = g.check(0.2, Pose2D(0.5, 0.0, 0.0), o)  # consistent with the anchor, too early
    assert not again.accepted and not again.rejection and again.event is None


def test_back_in_agreement_clears_the_anchor() -> None:
    g = OdometryGate()
    o = Pose2D(0.0, 0.0, 0.0)
    g.check(0.0, Pose2D(0.0, 0.0, 0.0), o)
    g.check(0.1, Pose2D(0.5, 0.0, 0.0), o)
    back = g.check(0.2, Pose2D(0.01, 0.0, 0.0), o)
    assert back.accepted and back.event == "SLAM agrees with wheel odometry again"
    assert g.anchor is None


def test_reaccepted_after_moving_like_the_wheels_for_reaccept_s() -> None:
    g = OdometryGate(GateParams(reaccept_s=3.0))
    g.check(0.0, Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0))
    # from t = 1 s SLAM is 1 m off to the side but moves exactly like the wheels (0.1 m/s)
    verdicts = [
        g.check(float(t), Pose2D(0.1 * t, 1.0, 0.0), Pose2D(0.1 * t, 0.0, 0.0)) for t in range(1, 6)
    ]
    assert [v.accepted for v in verdicts] == [False, False, False, True, True]
    assert verdicts[3].event == "SLAM believed again: it moved like the wheels for 3 s"
    assert len(g.history) == 2  # restarted at t = 4 s, then t = 5 s


def test_a_slam_that_keeps_jumping_is_never_believed() -> None:
    g = OdometryGate(GateParams(reaccept_s=2.0))
    o = Pose2D(0.0, 0.0, 0.0)
    g.check(0.0, Pose2D(0.0, 0.0, 0.0), o)
    for k in range(1, 40):
        v = g.check(0.5 * k, Pose2D(0.5 * (k % 2) + 1.0, 0.0, 0.0), o)
        assert not v.accepted


def test_the_baseline_window_slides() -> None:
    g = OdometryGate(GateParams(window_s=2.0))
    for t in range(6):  # trusted frames at 0..5 s, standing still
        g.check(float(t), Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0))
    # the oldest baseline kept is at most window_s old: 3 s (4 s would be too young to drop 3 s)
    assert [h[0] for h in g.history][0] == 3.0


def test_slow_drift_is_caught_against_the_old_baseline() -> None:
    g = OdometryGate()
    o = Pose2D(0.0, 0.0, 0.0)
    # SLAM creeps 0.05 m per 0.25 s while the robot stands: each step alone is within 0.12 m,
    # but against the baseline of up to 2 s ago the drift exceeds it
    accepted = [g.check(0.25 * k, Pose2D(0.05 * k, 0.0, 0.0), o).accepted for k in range(8)]
    assert accepted[:3] == [True, True, True]
    assert not all(accepted)


def test_reset_forgets_the_baselines() -> None:
    g = OdometryGate()
    g.check(0.0, Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0))
    g.check(0.1, Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0))
    g.reset()
    assert g.history == [] and g.anchor is None
    assert g.check(0.2, Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0)).accepted


def test_fusion_dead_reckons_and_takes_trusted_slam_poses() -> None:
    f = PoseFusion()
    assert f.predict(None, Pose2D(5.0, 5.0, 0.0)) == Pose2D(0.0, 0.0, 0.0)  # nothing to go by
    f.predict(Pose2D(0.0, 0.0, 0.0), Pose2D(1.0, 0.0, math.pi / 2))
    assert (f.pose.x, f.pose.y, f.pose.yaw) == pytest.approx((1.0, 0.0, math.pi / 2))
    odom = Pose2D(1.0, 0.0, math.pi / 2)
    assert f.correct(1.0, Pose2D(1.05, 0.0, math.pi / 2), odom).accepted
    assert f.pose == Pose2D(1.05, 0.0, math.pi / 2) and f.last_ok_odom == odom
    before = f.pose
    assert not f.correct(1.1, Pose2D(4.0, 0.0, math.pi / 2), odom).accepted
    assert f.pose == before and f.last_ok_pose == before
