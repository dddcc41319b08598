"""What the mission asks of its column map, dense depth points and costmap
(``mapping.ColumnMapper``, ``mapping.dense.DepthPoints``, ``mapping.costmap.MissionCostmap`` are
the implementations; the test kit's fakes are others). Structural: anything with these members
fits, and mypy checks it where the mission's services are built."""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from core.camera import CameraIntrinsics
from mapping.costmap import PointMemory
from mapping.goals import FaceGoal

__all__ = ["ColumnBox", "ColumnMap", "Costmap", "DenseMap", "MappedColumn"]


class ColumnBox(Protocol):
    """A column's oriented box (``mapping.boxes.Box``), map frame, metres."""

    @property
    def center_xy(self) -> np.ndarray: ...
    @property
    def size(self) -> np.ndarray:
        """(2,) extent along the box's own x and y axes."""

    @property
    def yaw_rad(self) -> float: ...
    @property
    def z_min(self) -> float: ...
    @property
    def z_max(self) -> float: ...
    @property
    def observed(self) -> tuple[bool, bool]:
        """Which extents were measured (False: the square assumption filled it)."""


class MappedColumn(Protocol):
    """One column of the map (``mapping.ColumnEntry``)."""

    @property
    def id(self) -> int: ...
    @property
    def n_points(self) -> int: ...
    @property
    def box(self) -> ColumnBox: ...
    @property
    def faces_done(self) -> Collection[int]: ...


class ColumnMap(Protocol):
    """Label votes in, column boxes and face goals out (``mapping.ColumnMapper``)."""

    def update(
        self,
        observed_ids: np.ndarray,
        observed_labels: np.ndarray,
        map_ids: np.ndarray,
        map_xyz: np.ndarray,
        culled_ids: np.ndarray | None = None,
        viewpoint_xy: np.ndarray | None = None,
    ) -> bool:
        """One frame's votes; True when the column set or a box changed."""

    def flush(self) -> bool:
        """Every pending refit now (after a map correction, at the end)."""

    def columns(self) -> Sequence[MappedColumn]: ...

    def face_goals(
        self,
        column_id: int,
        standoff_m: float,
        occupied: Callable[[np.ndarray], bool] | None = None,
    ) -> Sequence[FaceGoal]:
        """The column's four face goals (KeyError: no such column)."""

    def mark_face_done(self, column_id: int, face: int) -> None: ...

    def unmark_face_done(self, column_id: int, face: int) -> None: ...

    def to_json(self) -> dict[str, Any]: ...


class DenseMap(Protocol):
    """Depth voxels voting beside the SLAM points (``mapping.dense.DepthPoints``)."""

    @property
    def last_xyz(self) -> np.ndarray:
        """(K, 3) the depth points of the last frame, and those of earlier frames out of its
        view (live obstacles)."""

    @property
    def last_labels(self) -> np.ndarray:
        """(K,) the label of each ``last_xyz`` point."""

    def observe(
        self,
        depth_m: np.ndarray,
        labels: np.ndarray,
        T_map_cam: np.ndarray,
        K: CameraIntrinsics,
        keyframe: int = -1,
        live: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]: ...

    def points(self) -> tuple[np.ndarray, np.ndarray]: ...

    def move(self, corrections: Mapping[int, np.ndarray]) -> int: ...

    def reset(self) -> np.ndarray: ...


class Costmap(Protocol):
    """The mission's grid pipeline (``mapping.costmap.MissionCostmap``): evidence per tracked
    frame, rebuilds of the current map. ``build`` returns the grid the navigator plans on (an
    ``OccupancyGrid``; test stand-ins return what their navigator expects)."""

    def observe(self, points_xyz: np.ndarray, camera_xyz: np.ndarray) -> None: ...

    def build(
        self,
        now_s: float,
        map_ids: np.ndarray,
        map_xyz: np.ndarray,
        memory: PointMemory,
        boxes: Sequence[Any] = (),
        path_xy: np.ndarray | None = None,
        goal_xy: Any = None,
        robot_xy: tuple[float, float] | None = None,
        live_xyz: np.ndarray | None = None,
        live_labels: np.ndarray | None = None,
    ) -> Any: ...
