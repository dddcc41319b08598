"""What the mission asks of a SLAM (``perception.slam.Slam`` is the implementation; the test kit's
``ScriptedSlam`` is another). Structural: anything with these members fits, and mypy checks it
where the mission's services are built."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np

from core.camera import RgbdFrame
from core.geometry import Pose2D
from perception.slam.types import TrackingState

__all__ = ["SlamSystem", "TrackOutcome"]


class TrackOutcome(Protocol):
    """One frame's tracking result (``perception.slam.TrackResult`` documents every field)."""

    @property
    def t(self) -> float: ...
    @property
    def state(self) -> TrackingState: ...
    @property
    def T_map_cam(self) -> np.ndarray | None:
        """(4, 4) camera in the map frame; None unless ``state`` is OK."""

    @property
    def point_ids(self) -> np.ndarray:
        """(N,) int64 ids of the map points observed (inliers)."""

    @property
    def pixels(self) -> np.ndarray:
        """(N, 2) where they were observed (u, v)."""

    @property
    def xyz(self) -> np.ndarray:
        """(N, 3) their map-frame positions."""

    @property
    def is_keyframe(self) -> bool: ...
    @property
    def map_corrected(self) -> bool:
        """A loop closure or compass correction moved the map in this frame."""

    @property
    def correction(self) -> str:
        """``"loop"`` or ``"compass"`` when ``map_corrected``."""

    @property
    def keyframe(self) -> int:
        """The keyframe this pose is tracked against (-1: none)."""

    @property
    def keyframe_corrections(self) -> Mapping[int, np.ndarray] | None:
        """With ``map_corrected``: how each moved keyframe moved (None: not said)."""


class SlamSystem(Protocol):
    """RGB-D SLAM as the tree's Perceive calls it, and the runner at the end of a mission."""

    def track(self, frame: RgbdFrame, odom: Pose2D | None = None) -> TrackOutcome:
        """Place one frame in the map; ``odom`` (wheel odometry) predicts the motion."""

    def map_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids (M,), xyz (M, 3)) of the whole map."""

    def pop_culled_ids(self) -> np.ndarray:
        """Ids of the map points removed since the last call."""

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps (K,), camera poses (K, 4, 4)) of the tracked frames."""

    def close(self) -> None: ...
