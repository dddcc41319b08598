"""Kinematic limits of a differential-drive robot, as plain numbers (no ``robots`` import)."""

from __future__ import annotations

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
