"""Kinematic limits of a differential-drive robot, as plain numbers (no ``robots`` import)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class KinematicLimits:
    """Velocity, acceleration and footprint limits; defaults are the TurtleBot3 Burger's."""

    max_v: float = 0.22
    """Maximum forward speed, m/s."""
    max_w: float = 2.84
    """Maximum yaw rate, rad/s."""
    acc_v: float = 2.5
    """Linear acceleration limit, m/s^2 (TurtleBot3 DWB ``acc_lim_x``)."""
    acc_w: float = 3.2
    """Angular acceleration limit, rad/s^2 (TurtleBot3 DWB ``acc_lim_theta``)."""
    radius_m: float = 0.10
    """Circular footprint radius (Nav2 ``robot_radius``)."""
    min_v: float = 0.0
    """Slowest forward speed the local planner samples (0: it never reverses; recoveries may)."""

    def __post_init__(self) -> None:
        for name in ("max_v", "max_w", "acc_v", "acc_w", "radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"KinematicLimits.{name} must be > 0, got {getattr(self, name)}")
        if self.min_v > self.max_v:
            raise ValueError("KinematicLimits.min_v must not exceed max_v")

    def turn_rate(
        self,
        err_rad: float,
        w_now: float,
        dt_s: float,
        max_w: float | None = None,
        brake_fraction: float = 0.5,
        min_w: float = 0.1,
    ) -> float:
        """Yaw rate (rad/s) of a turn in place by ``err_rad`` that stops on it in about the
        least time the limits allow: the cap (``max_w``, at most ``max_w`` of the robot) until
        the angle left is the braking angle at ``brake_fraction`` of ``acc_w``, then the rate
        that halves the error each control period of ``dt_s`` seconds (the command acts one
        period after the pose it was computed from), never below ``min_w`` (a slower command
        may not move the wheels) unless that would overshoot within one period; changed from
        ``w_now`` by at most ``acc_w`` over the period."""
        if not 0.0 < brake_fraction <= 1.0:
            raise ValueError(f"turn_rate: brake_fraction must be in (0, 1], got {brake_fraction}")
        cap = self.max_w if max_w is None else min(float(max_w), self.max_w)
        e, dt = abs(float(err_rad)), max(float(dt_s), 1e-3)
        mag = min(cap, math.sqrt(2.0 * brake_fraction * self.acc_w * e), e / (2.0 * dt))
        mag = max(mag, min(min_w, e / dt))
        dw = self.acc_w * dt
        w = math.copysign(mag, err_rad) if e > 0.0 else 0.0
        return min(max(w, w_now - dw), w_now + dw)

    @staticmethod
    def from_numbers(
        max_linear_mps: float,
        max_angular_radps: float,
        max_linear_accel_mps2: float,
        max_angular_accel_radps2: float,
        footprint_radius_m: float,
    ) -> KinematicLimits:
        """Limits from the numbers a robot spec holds (the names of ``robots.spec.TurtleBot3Spec``)."""
        return KinematicLimits(
            max_v=float(max_linear_mps),
            max_w=float(max_angular_radps),
            acc_v=float(max_linear_accel_mps2),
            acc_w=float(max_angular_accel_radps2),
            radius_m=float(footprint_radius_m),
        )

    @staticmethod
    def from_spec(spec: Any) -> KinematicLimits:
        """Limits from any object with ``TurtleBot3Spec``'s attribute names (duck-typed)."""
        return KinematicLimits.from_numbers(
            spec.max_linear_mps,
            spec.max_angular_radps,
            spec.max_linear_accel_mps2,
            spec.max_angular_accel_radps2,
            spec.footprint_radius_m,
        )
