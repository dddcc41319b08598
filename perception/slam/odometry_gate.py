"""The mission's pose estimate: SLAM poses, checked against wheel odometry, dead-reckoned on the
wheels in between.

A visual SLAM that relocalises in the wrong place, drifts fast or runs backwards while the wheels
roll forwards must not move the mission's pose. ``OdometryGate`` is an innovation gate: the SLAM
pose must agree with a trusted pose of up to ``window_s`` ago moved by the wheel odometry since;
the tolerance grows with the distance and the angle driven, because odometry drifts too. A SLAM
the gate overruled is believed again once it has moved like the wheels for ``reaccept_s`` (the
wheels can be wrong as well: slip, a robot carried elsewhere); one that keeps jumping never is.

``PoseFusion`` holds the estimate: ``predict`` dead-reckons on odometry, ``correct`` takes a SLAM
pose through the gate. Pure: poses and times in, verdicts out (the timeline lines are text the
caller records). Map frame, metres, radians, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from core.geometry import Pose2D, compose, relative, wrap_angle

__all__ = ["GateParams", "GateVerdict", "OdometryGate", "PoseFusion", "motion_agrees"]


@dataclass(frozen=True)
class GateParams:
    """Tolerances of the odometry gate."""

    xy_m: float = 0.12
    """SLAM may differ this much from the odometry prediction (plus ``xy_per_m`` per metre
    driven since the baseline pose)."""
    xy_per_m: float = 0.10
    yaw_rad: float = 0.12
    """Heading difference allowed (plus ``yaw_per_rad`` per radian turned)."""
    yaw_per_rad: float = 0.10
    window_s: float = 2.0
    """The prediction starts from the trusted pose this long ago, so slow drift is caught too."""
    reaccept_s: float = 15.0
    """An overruled SLAM is believed again once it has moved like the wheels for this long."""


def motion_agrees(
    a_from: Pose2D, a_to: Pose2D, b_from: Pose2D, b_to: Pose2D, params: GateParams
) -> bool:
    """Does the motion ``a_from -> a_to`` (SLAM) match ``b_from -> b_to`` (odometry) applied at
    ``a_from``, within the tolerances of ``params`` for the odometry's own motion?"""
    step = relative(b_from, b_to)
    predicted = compose(a_from, step)
    dist = math.hypot(step.x, step.y)
    ok_xy = math.hypot(a_to.x - predicted.x, a_to.y - predicted.y) <= (
        params.xy_m + params.xy_per_m * dist
    )
    ok_yaw = abs(wrap_angle(a_to.yaw - predicted.yaw)) <= (
        params.yaw_rad + params.yaw_per_rad * abs(step.yaw)
    )
    return ok_xy and ok_yaw


@dataclass(frozen=True)
class GateVerdict:
    """What the gate made of one SLAM pose."""

    accepted: bool
    event: str | None = None
    """A line for the mission timeline when the gate changed its mind (None: it did not)."""
    rejection: bool = False
    """True on the first rejection of a run of them (the count of gate rejections)."""


@dataclass
class OdometryGate:
    """Innovation gate of SLAM poses against wheel odometry (see the module docstring)."""

    params: GateParams = field(default_factory=GateParams)
    history: list[tuple[float, Pose2D, Pose2D]] = field(default_factory=list)
    """(t, trusted map pose, odometry pose) of recent trusted frames: the gate's baselines."""
    anchor: tuple[float, Pose2D, Pose2D] | None = None
    """(t, SLAM pose, odometry pose) since which an overruled SLAM has moved like the wheels."""

    def reset(self) -> None:
        """Forget the baselines: a loop closure moved the map (and the pose) on purpose."""
        self.history.clear()
        self.anchor = None

    def check(self, t: float, slam_pose: Pose2D, odom_pose: Pose2D) -> GateVerdict:
        """Judge the SLAM pose of time ``t`` (s) with the odometry pose of the same time."""
        p = self.params
        hist = self.history
        if not hist:
            hist.append((t, slam_pose, odom_pose))
            return GateVerdict(True)
        while len(hist) > 1 and t - hist[1][0] >= p.window_s:
            hist.pop(0)
        _, base_pose, base_odom = hist[0]
        if motion_agrees(base_pose, slam_pose, base_odom, odom_pose, p):
            event = "SLAM agrees with wheel odometry again" if self.anchor is not None else None
            self.anchor = None
            hist.append((t, slam_pose, odom_pose))
            return GateVerdict(True, event)
        if self.anchor is None:
            self.anchor = (t, slam_pose, odom_pose)
            return GateVerdict(False, "SLAM pose disagrees with wheel odometry", rejection=True)
        t_a, slam_a, odom_a = self.anchor
        if not motion_agrees(slam_a, slam_pose, odom_a, odom_pose, p):
            self.anchor = (t, slam_pose, odom_pose)  # still jumping: start over
            return GateVerdict(False)
        if t - t_a >= p.reaccept_s - 1e-6:
            self.anchor = None
            hist[:] = [(t, slam_pose, odom_pose)]
            return GateVerdict(
                True, f"SLAM believed again: it moved like the wheels for {p.reaccept_s:g} s"
            )
        return GateVerdict(False)


@dataclass
class PoseFusion:
    """The mission's map-frame pose of base_footprint: SLAM when the gate trusts it, wheel
    odometry (dead reckoning) in between and while SLAM is lost or overruled."""

    pose: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    last_ok_pose: Pose2D | None = None
    """The last pose taken from SLAM."""
    last_ok_odom: Pose2D | None = None
    """The odometry pose of that moment (where a recovery turns back to)."""
    gate: OdometryGate = field(default_factory=OdometryGate)

    def predict(self, prev_odom: Pose2D | None, odom: Pose2D) -> Pose2D:
        """Move the pose by the wheel motion ``prev_odom -> odom`` (nothing without a previous
        odometry pose); returns the new pose."""
        if prev_odom is not None:
            self.pose = compose(self.pose, relative(prev_odom, odom))
        return self.pose

    def correct(self, t: float, slam_pose: Pose2D, odom: Pose2D) -> GateVerdict:
        """Take the SLAM pose of time ``t`` when the gate accepts it (the pose is left alone,
        for ``predict``, when it does not)."""
        verdict = self.gate.check(t, slam_pose, odom)
        if verdict.accepted:
            self.pose = slam_pose
            self.last_ok_pose = slam_pose
            self.last_ok_odom = odom
        return verdict
