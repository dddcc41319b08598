"""What the mission believes, on the blackboard: four typed state objects, one key each.

- ``/mission/perception`` (``PerceptionBelief``): the map-frame pose and its estimator, the
  tracking state, the newest frame and labels, the trajectory. Written by Perceive.
- ``/mission/costmap`` (``CostmapBelief``): the occupancy grid and the point memory it is built
  from (observation times, ClearCostmap discs).
- ``/mission/faces`` (``FaceBelief``): the inspection's progress: faces done, skipped (and
  why), the current target, per-face navigation errors, viewpoints, shifts and view plans.
- ``/mission/log`` (``MissionLog``): the tick counter, the timeline, failure counters, stats.

Each leaf registers the keys it uses with READ or WRITE access (``MissionBehaviour.BELIEFS``), so
py_trees' blackboard metadata and activity stream show who reads and writes what. The things
that do not change during a run (robot, SLAM, mapper, navigator ...) are services, handed to the
leaves at ``setup(services=...)`` (``behaviors.services``). Nothing here reads ground truth.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees

from core.camera import RgbdFrame
from core.geometry import Pose2D
from mapping.costmap import PointMemory
from navigation.errors import NavError
from navigation.viewpoints import Viewpoint
from perception.slam.api import TrackOutcome
from perception.slam.odometry_gate import PoseFusion
from perception.slam.types import TrackingState
from robots.port import Odometry

PERCEPTION_KEY = "/mission/perception"
COSTMAP_KEY = "/mission/costmap"
FACES_KEY = "/mission/faces"
LOG_KEY = "/mission/log"
CLOCK_KEY = "/mission/clock"
"""The robot's clock (``() -> s``) for the generic decorators (Delay, Timeout, RateController)
that a tree file builds without services; leaves use ``services.now()``."""

BELIEF_KEYS: dict[str, str] = {
    "perception": PERCEPTION_KEY,
    "costmap": COSTMAP_KEY,
    "faces": FACES_KEY,
    "log": LOG_KEY,
}
"""Belief name (the attribute a leaf reads) -> blackboard key."""

FaceKey = tuple[int, int]
"""(column id, face index 0..3)."""


@dataclass(frozen=True)
class Target:
    """A face to inspect: column id in the parametric map and face index 0..3."""

    column_id: int
    face: int

    def key(self) -> FaceKey:
        return (int(self.column_id), int(self.face))


@dataclass
class TimelineEvent:
    t: float
    """Mission time (s)."""
    kind: str
    text: str


@dataclass
class PerceptionBelief:
    """The robot's state as perception sees it (``/mission/perception``)."""

    fusion: PoseFusion = field(default_factory=PoseFusion)
    """The pose estimator: SLAM gated by wheel odometry (``perception.slam.odometry_gate``)."""
    tracking: TrackingState = TrackingState.INITIALISING
    """The SLAM's tracking state, LOST too when the odometry gate overrules an OK."""
    lost_since_s: float | None = None
    frame: RgbdFrame | Any = None
    """The newest processed frame (an ``RgbdFrame``)."""
    labels: np.ndarray | None = None
    """(H, W) uint8 Tokaido ids of ``frame``."""
    frame_tick: int = -1
    """Tick at which ``frame`` arrived (-1: never)."""
    track: TrackOutcome | None = None
    odom: Odometry | None = None
    path: list[tuple[float, float, float, float]] = field(default_factory=list)
    """(t, x, y, yaw) of the map-frame pose, one entry per processed frame."""
    map_t: float = -1e9
    """When the column map was last fed on schedule (``MissionParams.map_period_s``)."""
    map_version: int = 0
    """Bumped whenever the column map changed."""

    @property
    def pose(self) -> Pose2D:
        """Pose of base_footprint in the map frame (SLAM, dead-reckoned on wheel odometry)."""
        return self.fusion.pose

    @pose.setter
    def pose(self, value: Pose2D) -> None:
        self.fusion.pose = value

    @property
    def last_ok_odom(self) -> Pose2D | None:
        """Odometry pose when tracking was last trusted."""
        return self.fusion.last_ok_odom

    def velocity(self) -> tuple[float, float]:
        """(v m/s, w rad/s) from the newest odometry; zeros before the first."""
        if self.odom is None:
            return (0.0, 0.0)
        return (float(self.odom.v_mps), float(self.odom.w_radps))


@dataclass
class CostmapBelief:
    """The navigation grid and what it is built from (``/mission/costmap``)."""

    grid: Any = None
    """The occupancy grid (``mapping.grid.OccupancyGrid``; None before the first build)."""
    grid_t: float = -1e9
    """Mission time of the last build."""
    memory: PointMemory = field(default_factory=PointMemory)


@dataclass
class FaceBelief:
    """The inspection's progress, per face (column id, face) (``/mission/faces``)."""

    done: set[FaceKey] = field(default_factory=set)
    skipped: set[FaceKey] = field(default_factory=set)
    skip_reasons: dict[FaceKey, str] = field(default_factory=dict)
    """Why each skipped face was given up: a ``NavError`` value (``tracking_lost``,
    ``goal_in_collision`` ...) or ``capture_failed`` / ``unspecified``."""
    errors: dict[FaceKey, NavError] = field(default_factory=dict)
    """The last navigation failure per face, cleared when navigating there succeeds."""
    viewpoints: dict[FaceKey, Viewpoint] = field(default_factory=dict)
    """The pose of its viewpoint region each face was last reached at (absent: nominal)."""
    view_plans: dict[FaceKey, dict[str, Any]] = field(default_factory=dict)
    """Per face, what its view plan (PlanFaceViews) promises and cannot reach, and how many of
    its views were taken or missed (``behaviors.viewing.plan_record``)."""
    current_column: int | None = None
    current_target: Target | None = None
    """The face SelectTarget chose last (RecoverTracking counts its losses against it)."""
    visited_columns: list[int] = field(default_factory=list)
    tracking_losses: dict[FaceKey, int] = field(default_factory=dict)
    """Tracking losses per face while it was the current target."""
    offsets: dict[FaceKey, float] = field(default_factory=dict)
    """Shift of a face's goal (and face centre) along the face, metres along the tangent
    (-n_y, n_x), measured by AlignToFace from the image (against the box of that moment)."""
    anchors: dict[FaceKey, tuple[float, float, float]] = field(default_factory=dict)
    """(x, y, limit) per shifted face: where the face's centre was measured (map frame). While
    there is one, the shift is re-derived from it as the box moves, at most ``limit`` m."""
    standoff_anchors: dict[FaceKey, tuple[float, float, float]] = field(default_factory=dict)
    """(x, y, limit) per face whose plane CorrectStandoff measured by depth off the box's: a
    point of the face where depth saw it (map frame). The goal and the face centre follow it
    along the normal, at most ``limit`` m, and come back to the box as the box catches up."""
    lateral_corrections: dict[FaceKey, int] = field(default_factory=dict)
    captured_at: dict[FaceKey, tuple[float, float, float]] = field(default_factory=dict)
    """(x, y, face width) of each face marked done while the box's width along it was the
    square assumption: the map-frame pose the images were taken from and that width."""
    reopens: dict[FaceKey, int] = field(default_factory=dict)


@dataclass
class MissionLog:
    """The mission's record (``/mission/log``): tick counter, timeline, counters, stats."""

    tick_index: int = 0
    """Ticks so far (the runner and the test kit count them)."""
    timeline: list[TimelineEvent] = field(default_factory=list)
    nav_failures: int = 0
    nav_failures_by_kind: dict[str, int] = field(default_factory=dict)
    """Navigation failures per ``NavError`` value (they add up to ``nav_failures``)."""
    last_nav_error: tuple[int, NavError] | None = None
    """(tick, code) of the latest navigation failure (the runner logs it in ``ticks.jsonl``)."""
    stats: dict[str, float] = field(default_factory=dict)
    """Counters and timings (``slam_ms``, ``seg_ms``, ``perception_errors``, ...)."""

    def event(self, t: float, kind: str, text: str) -> None:
        """Add a line to the timeline (report, progress)."""
        self.timeline.append(TimelineEvent(float(t), kind, text))

    def count(self, name: str, by: float = 1.0) -> float:
        """Add ``by`` to the stat ``name``; returns the new value."""
        self.stats[name] = self.stats.get(name, 0.0) + by
        return self.stats[name]


@dataclass
class Beliefs:
    """The four belief objects of one mission."""

    perception: PerceptionBelief = field(default_factory=PerceptionBelief)
    costmap: CostmapBelief = field(default_factory=CostmapBelief)
    faces: FaceBelief = field(default_factory=FaceBelief)
    log: MissionLog = field(default_factory=MissionLog)

    def install(self, clock: Callable[[], float] | None = None) -> None:
        """Put every belief (and ``clock``, the robot's) on the blackboard."""
        for name, key in BELIEF_KEYS.items():
            py_trees.blackboard.Blackboard.set(key, getattr(self, name))
        if clock is not None:
            py_trees.blackboard.Blackboard.set(CLOCK_KEY, clock)

    @staticmethod
    def current() -> Beliefs:
        """The installed beliefs (a clear error when there are none)."""
        storage = py_trees.blackboard.Blackboard.storage
        try:
            return Beliefs(**{name: storage[key] for name, key in BELIEF_KEYS.items()})
        except KeyError:
            raise RuntimeError(
                "no mission beliefs on the blackboard: call Beliefs.install() (the runner and "
                "behaviors.testing.make_world do)"
            ) from None


def mission_now() -> float:
    """Mission clock: the robot's when a mission is installed, else the monotonic clock."""
    clock = py_trees.blackboard.Blackboard.storage.get(CLOCK_KEY)
    if clock is None:
        import time

        return time.monotonic()
    return float(clock())
