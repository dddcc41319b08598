"""What the mission asks of its navigator and recovery motions (``navigation.Navigator`` and
``navigation.recovery`` are the implementations; the test kit's fakes are others), in the spirit
of Nav2's ``nav2_core`` interfaces. Structural: anything with these members fits, and mypy checks
it where the mission's services are built."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from navigation.errors import NavError, NavState

__all__ = [
    "BackOutRequest",
    "BackUpRequest",
    "GoalNavigator",
    "NavOutcome",
    "NavPhase",
    "RecoveryFactory",
    "RecoveryMotion",
    "RecoveryRequest",
    "SpinRequest",
    "WaitRequest",
]

Pose = tuple[float, float, float]
"""(x, y, yaw) in the map frame: metres, radians."""


class NavPhase(enum.StrEnum):
    """What a RUNNING navigator is doing this step (``NavOutcome.phase``). A ``StrEnum`` like
    ``NavState``: the member is its value, so text and JSON read as before."""

    NONE = ""
    """Not running (SUCCEEDED or FAILED)."""
    APPROACH = "approach"
    """Driving along the global path with the local planner (DWA)."""
    BLOCKED = "blocked"
    """The local planner found no collision-free trajectory this step (it brakes)."""
    SHIM = "shim"
    """Turning in place to face the path before driving along it (Nav2's RotationShim)."""
    ROTATE = "rotate"
    """Within the position tolerance: turning in place to the goal's heading."""


class NavOutcome(Protocol):
    """One navigator step (``navigation.NavStatus``)."""

    @property
    def state(self) -> NavState: ...
    @property
    def error(self) -> NavError:
        """Why it failed (``NavError.NONE`` unless ``state`` is FAILED)."""

    @property
    def v(self) -> float:
        """Linear velocity to command (m/s)."""

    @property
    def w(self) -> float:
        """Angular velocity to command (rad/s)."""

    @property
    def path(self) -> Any:
        """(N, 2) the global path, or None."""

    @property
    def phase(self) -> NavPhase:
        """What it is doing while RUNNING (``NONE`` otherwise)."""

    @property
    def reason(self) -> str:
        """The error's value when FAILED, else the phase (text for people)."""


class GoalNavigator(Protocol):
    """Goal in, one velocity command per step out."""

    @property
    def goal(self) -> Any:
        """(x, y, yaw) of the current goal, or None."""

    def set_goal(self, goal: Pose, xy_tol_m: float, yaw_tol_rad: float) -> None: ...

    def cancel(self) -> None: ...

    def update(self, t: float, pose: Pose, vel: tuple[float, float], grid: Any) -> NavOutcome:
        """One control step at mission time ``t`` from ``pose`` moving at ``vel`` (v, w)."""


class RecoveryMotion(Protocol):
    """A bounded recovery (Spin, BackUp, Wait, BackOut): started once, stepped until it ends."""

    reason: str
    """After a failure, why (``timeout``, ``collision_ahead``, ``no_room_to_turn``); else ""."""

    def start(self, t: float, pose: Pose) -> None: ...

    def step(self, t: float, pose: Pose, grid: Any) -> tuple[float, float, NavState]:
        """(v, w, state): the command and RUNNING, SUCCEEDED or FAILED."""


@dataclass(frozen=True)
class SpinRequest:
    """Turn in place by ``angle_rad`` (positive: counter-clockwise)."""

    angle_rad: float


@dataclass(frozen=True)
class BackUpRequest:
    """Reverse straight for ``distance_m`` at ``speed_mps``."""

    distance_m: float
    speed_mps: float


@dataclass(frozen=True)
class WaitRequest:
    """Stand still for ``duration_s`` of mission time."""

    duration_s: float


@dataclass(frozen=True)
class BackOutRequest:
    """Reverse along ``trail`` ((N, 2) map-frame positions the robot passed, oldest first) until
    the footprint can turn in place; give up after ``max_distance_m``."""

    trail: np.ndarray
    max_distance_m: float
    speed_mps: float


RecoveryRequest = SpinRequest | BackUpRequest | WaitRequest | BackOutRequest
"""What a recovery leaf asks for; the factory adds what the mission knows (the kinematic limits,
the footprint the navigator plans with)."""


class RecoveryFactory(Protocol):
    """``factory(request)``: the motion for a ``RecoveryRequest``, built with the mission's
    limits and footprint (``navigation.recovery.RecoveryMotions``; the test kit's fakes)."""

    def __call__(self, request: RecoveryRequest) -> RecoveryMotion: ...
