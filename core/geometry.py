"""Planar poses and angle arithmetic (metres, radians)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import overload

import numpy as np


@overload
def wrap_angle(a_rad: float) -> float: ...
@overload
def wrap_angle(a_rad: np.ndarray) -> np.ndarray: ...
def wrap_angle(a_rad: float | np.ndarray) -> float | np.ndarray:
    """The angle in [-pi, pi): a float for a number, an array for an array."""
    if isinstance(a_rad, np.ndarray):
        return (a_rad + np.pi) % (2 * np.pi) - np.pi
    return float((a_rad + math.pi) % (2 * math.pi) - math.pi)


@overload
def angle_diff(a_rad: float, b_rad: float) -> float: ...
@overload
def angle_diff(a_rad: np.ndarray, b_rad: float | np.ndarray) -> np.ndarray: ...
def angle_diff(a_rad: float | np.ndarray, b_rad: float | np.ndarray) -> float | np.ndarray:
    """Absolute difference of two angles, in [0, pi]."""
    return (
        np.abs(wrap_angle(np.asarray(a_rad) - b_rad))
        if isinstance(a_rad, np.ndarray)
        else abs(
            wrap_angle(float(a_rad) - float(b_rad))  # type: ignore[arg-type]
        )
    )


@dataclass(frozen=True)
class Pose2D:
    """Planar pose: metres and radians."""

    x: float
    y: float
    yaw: float

    def as_list(self) -> list[float]:
        return [float(self.x), float(self.y), float(self.yaw)]

    def T(self) -> np.ndarray:
        """4x4 homogeneous transform of this pose (z = 0)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[0, 3], T[1, 3] = self.x, self.y
        return T


def compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """a ∘ b: pose ``b`` expressed in ``a``'s frame, moved into ``a``'s parent frame."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2D(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, wrap_angle(a.yaw + b.yaw))


def inverse(a: Pose2D) -> Pose2D:
    """The pose that undoes ``a`` (``compose(a, inverse(a))`` is the identity)."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2D(-(c * a.x + s * a.y), -(-s * a.x + c * a.y), wrap_angle(-a.yaw))


def relative(a: Pose2D, b: Pose2D) -> Pose2D:
    """Pose of ``b`` in ``a``'s frame (a⁻¹ ∘ b): the motion from ``a`` to ``b``."""
    return compose(inverse(a), b)
