"""What the mission asks of its navigator and recovery motions (``navigation.Navigator`` and
``navigation.recovery`` are the implementations; the test kit's fakes are others), in the spirit
of Nav2's ``nav2_core`` interfaces. Structural: anything with these members fits, and mypy checks
it where the mission's services are built."""

from __future__ import annotations

import enum
from typing import Any, Protocol

from navigation.errors import NavError, NavState

__all__ = ["GoalNavigator", "NavOutcome", "NavPhase", "RecoveryFactory", "RecoveryMotion"]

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
    """A bounded recovery (Spin, BackUp, Wait): started once, stepped until it ends."""

    def start(self, t: float, pose: Pose) -> None: ...

    def step(self, t: float, pose: Pose, grid: Any) -> tuple[float, float, NavState]:
        """(v, w, state): the command and RUNNING, SUCCEEDED or FAILED."""


class RecoveryFactory(Protocol):
    """``factory(kind, **params)``: a recovery motion of ``kind`` (``"Spin"``: ``angle_rad``;
    ``"BackUp"``: ``distance_m``, ``speed_mps``; ``"Wait"``: ``duration_s``)."""

    def __call__(self, kind: str, **params: float) -> RecoveryMotion: ...
