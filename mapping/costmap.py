"""The mission's costmap pipeline: which map points count as obstacles, and the incremental grid
built from them (``mapping.grid.GridBuilder``).

Two parts, both pure:

- ``PointMemory``: when each SLAM map point (by id) was last observed, and the discs a
  ClearCostmap recovery cleared (Nav2's clear-costmap, kept per point). Points of a drifting map
  that were not observed for ``memory_s`` sit where surfaces were seen from a pose that has
  drifted since, and wall goals in; cleared points stay out until the camera sees them again.
- ``MissionCostmap``: the grid builder of one mission. ``observe`` adds one tracked frame's
  ray-cast free space (evidence), ``build`` rebuilds the occupancy grid of the current map:
  remembered points, column boxes, the robot's trajectory as free space, a workspace limit round
  the columns, and live depth obstacles near the robot.

Map frame, metres, seconds of mission time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.labels import Label
from mapping.grid import GridBuilder, GridParams, OccupancyGrid, workspace_bounds

__all__ = ["FLOOR_OBJECT_LABELS", "CostmapParams", "MissionCostmap", "PointMemory"]

FLOOR_OBJECT_LABELS = np.array([Label.NONBRIDGE, Label.NONSTRUCTURAL, Label.OTHER], np.uint8)
"""Labels of things that stand on the floor beside the bridge (crates, walls, posts): their
live depth samples near a column box are obstacles, not the column's."""


@dataclass
class PointMemory:
    """Observation times of map points and the ClearCostmap discs."""

    seen_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Mission time each map point (indexed by id) was last observed (-inf: never)."""
    clears: list[tuple[float, float, float, float]] = field(default_factory=list)
    """(t, x, y, radius) of each clear: points in the disc not observed since t are left out."""
    max_clears: int = 64
    """Only the newest clears are kept: the points of older ones have mostly been seen again."""

    def note_observed(self, point_ids: np.ndarray, t: float) -> None:
        """Record that the map points ``point_ids`` were observed at mission time ``t``."""
        ids = np.asarray(point_ids, dtype=np.int64)
        ids = ids[ids >= 0]
        if not ids.size:
            return
        need = int(ids.max()) + 1
        if need > self.seen_t.size:
            grown = np.full(max(need, 2 * self.seen_t.size), -np.inf)
            grown[: self.seen_t.size] = self.seen_t
            self.seen_t = grown
        self.seen_t[ids] = float(t)

    def seen_times(self, point_ids: np.ndarray) -> np.ndarray:
        """(N,) mission time each map point was last observed (-inf: never)."""
        ids = np.asarray(point_ids, dtype=np.int64)
        seen = np.full(ids.shape[0], -np.inf)
        known = (ids >= 0) & (ids < self.seen_t.size)
        seen[known] = self.seen_t[ids[known]]
        return seen

    def recently_seen(self, point_ids: np.ndarray, since_t: float) -> np.ndarray:
        """(N,) True for the map points observed at or after mission time ``since_t``."""
        seen = self.seen_times(point_ids)
        return np.isfinite(seen) & (seen >= since_t)

    def add_clear(self, t: float, x: float, y: float, radius_m: float) -> None:
        """Leave the points within ``radius_m`` of (x, y) out until they are observed after
        ``t``."""
        self.clears.append((float(t), float(x), float(y), float(radius_m)))
        del self.clears[: -self.max_clears]

    def cleared(self, point_ids: np.ndarray, xyz: np.ndarray) -> np.ndarray:
        """(N,) True for the map points a clear removed: inside a cleared disc and not observed
        since that clear."""
        ids = np.asarray(point_ids, dtype=np.int64)
        out = np.zeros(ids.shape[0], dtype=bool)
        if not self.clears or not ids.size:
            return out
        seen = self.seen_times(ids)
        xy = np.asarray(xyz, dtype=float)[:, :2]
        for t_c, x, y, r in self.clears:
            inside = (xy[:, 0] - x) ** 2 + (xy[:, 1] - y) ** 2 <= r * r
            out |= inside & (seen < t_c)
        return out

    def obstacles(
        self, point_ids: np.ndarray, xyz: np.ndarray, now_s: float, memory_s: float
    ) -> np.ndarray:
        """(N,) True for the points that go into the grid: observed in the last ``memory_s``
        (every point when it is infinite) and not cleared."""
        ids = np.asarray(point_ids, dtype=np.int64)
        keep = np.ones(ids.shape[0], dtype=bool)
        if np.isfinite(memory_s):
            keep = self.recently_seen(ids, now_s - memory_s)
        if self.clears:
            keep &= ~self.cleared(ids, xyz)
        return keep


@dataclass(frozen=True)
class CostmapParams:
    """How the mission turns its map into a navigation grid (the executive fills these from
    ``MissionParams`` and the dense-points section)."""

    memory_s: float = 120.0
    """Map points observed in the last this many seconds are obstacles (inf: forever)."""
    workspace_margin_m: float = 3.0
    """The grid stops this far beyond the column boxes (0: unbounded)."""
    live_obstacles: bool = True
    """Mark the depth points of the current frame near the robot (``live_range_m``)."""
    live_range_m: float = 3.0
    live_box_margin_m: float = 0.5
    """Live points this close to a column box are left to the box, unless their pixels were
    labelled as a thing standing on the floor (``FLOOR_OBJECT_LABELS``, ``live_labels``): a
    post or a crate beside a face is an obstacle of its own (gen:103: the robot drove into a
    post 0.47 m from the face it was going to image, its depth samples dropped as the
    column's). The structure the column carries (a beam low over it) stays the box's."""
    trajectory_points: int = 2000
    """The newest this many trajectory poses are free space the robot stood on."""


class MissionCostmap:
    """The grid of one mission: ray-cast evidence per tracked frame and rebuilds of the current
    map (see the module docstring). ``builder`` is the underlying ``GridBuilder``."""

    def __init__(
        self,
        grid: GridParams | None = None,
        robot_radius_m: float = 0.10,
        params: CostmapParams | None = None,
    ) -> None:
        self.params = params or CostmapParams()
        self.robot_radius_m = float(robot_radius_m)
        self.builder = GridBuilder(grid, robot_radius_m=self.robot_radius_m)
        self.frames_observed = 0
        """Frames whose evidence went into the grid."""

    def observe(self, points_xyz: np.ndarray, camera_xyz: np.ndarray) -> None:
        """One tracked frame: the map points it observed (N, 3) and the camera position (3,)."""
        pts = np.asarray(points_xyz, dtype=float).reshape(-1, 3)
        if not len(pts):
            return
        self.builder.observe(pts, np.asarray(camera_xyz, dtype=float))
        self.frames_observed += 1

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
    ) -> OccupancyGrid:
        """The occupancy grid of the current map at mission time ``now_s``: ``map_ids`` (N,)
        and ``map_xyz`` (N, 3) the SLAM map, filtered by ``memory``; ``boxes`` the column boxes;
        ``path_xy`` (M, 2) the trajectory; ``goal_xy`` the navigation goal (kept inside the
        workspace limit; None: none); ``live_xyz`` (K, 3) depth points of the current frame
        and ``live_labels`` (K,) their labels (None: all may be a column's)."""
        p = self.params
        xyz = np.asarray(map_xyz, dtype=float).reshape(-1, 3)
        xyz = xyz[memory.obstacles(map_ids, xyz, now_s, p.memory_s)]
        boxes = list(boxes)
        free = None
        if path_xy is not None and len(path_xy):
            free = np.asarray(path_xy, dtype=float).reshape(-1, 2)[-p.trajectory_points :]
        anchors = [] if goal_xy is None else [(float(goal_xy[0]), float(goal_xy[1]))]
        keep_in = workspace_bounds(boxes, anchors, p.workspace_margin_m, robot_xy=robot_xy)
        live = None
        if p.live_obstacles and live_xyz is not None and len(live_xyz) and robot_xy is not None:
            live = np.asarray(live_xyz, dtype=float).reshape(-1, 3)
            near = np.hypot(live[:, 0] - robot_xy[0], live[:, 1] - robot_xy[1])
            # the columns are in the grid as boxes already: only what the map does not explain
            # (their faces seen live from a pose that drifted a little would fatten them); a
            # sample labelled as something else is not the column's
            columnar = np.ones(len(live), dtype=bool)
            if live_labels is not None and len(live_labels) == len(live):
                columnar = ~np.isin(np.asarray(live_labels), FLOOR_OBJECT_LABELS)
            keep = near <= p.live_range_m
            for b in boxes:
                if not keep.any():
                    break
                keep &= ~columnar | (b.distance_xy(live[:, :2]) > p.live_box_margin_m)
            live = live[keep]
        return self.builder.build(
            xyz,
            boxes,
            free_xy=free,
            free_radius_m=self.robot_radius_m,
            keep_in=keep_in,
            live_xyz=live,
        )
