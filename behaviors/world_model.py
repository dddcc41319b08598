"""The object every behaviour shares through the blackboard (key ``/world_model``).

It holds the connections (robot, SLAM, segmenter, mapper, navigator, capture sink, live view) and
the mission's latest beliefs (map-frame pose, tracking state, frame and labels, occupancy grid,
faces done or skipped, the timeline). Behaviours read and write it; the runner creates it.
Nothing here reads ground truth.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees

from core.geometry import wrap_angle  # noqa: F401  (re-exported: behaviors use it from here)
from mapping.goals import face_tangent
from navigation.errors import NavError
from navigation.viewpoints import Viewpoint, ViewpointRegion
from perception.slam.types import TrackingState
from robots.port import Odometry, Pose2D, Robot

WORLD_MODEL_KEY = "/world_model"
"""Blackboard key under which the runner (or the test kit) stores the ``WorldModel``."""


@dataclass
class MissionParams:
    """Mission-wide settings; the tree's ports override them per node."""

    standoff_m: float = 1.0
    """Distance from a column face to the image-taking pose (DESIGN: face goal)."""
    goal_xy_tol_m: float = 0.08
    """Position tolerance the navigator must reach at a face goal."""
    goal_yaw_tol_rad: float = 0.10
    """Heading tolerance at a face goal."""
    grid_period_s: float = 1.0
    """Rebuild the occupancy grid at most this often (mission time)."""
    map_period_s: float = 0.5
    """Feed SLAM's map points to the column mapper at most this often (and on every keyframe)."""
    min_column_points: int = 0
    """Ignore column boxes with fewer points than this when choosing targets."""
    grid_memory_s: float = 120.0
    """The occupancy grid uses the map points the camera observed in the last this many seconds
    (plus the column boxes, always): older points of a drifting map sit where the surfaces were
    seen from a pose that has drifted since, and wall goals in; what lies ahead is seen again
    before the robot drives there (the rotation shim turns it to face its path). inf: forever."""
    live_obstacle_range_m: float = 3.0
    """Depth samples of the current frame within this distance of the robot are obstacles in
    the grid even where the robot drove before (people, things moved into the way)."""
    live_box_margin_m: float = 0.5
    """Live samples this close to a column box are left to the box."""
    max_tracking_losses_per_face: int = 3
    """A face on the way to (or at) which tracking was lost this many times is skipped: the
    tracking guard recovers and the face's subtree resumes, and a goal facing a bare surface from
    too close (a drift copy of a column can put it a few decimetres from a real face) loses
    tracking again at once; without a limit the mission can spend the rest of its time there."""
    reopen_width_change_m: float = 0.15
    """A face photographed while the box's width along it was the square assumption is opened
    again when that width has changed by more than this and its goal has moved
    ``reopen_shift_m`` from where the images were taken: a long face of an oblong column, first
    photographed from a box filled square from its short face, was photographed off its centre.
    0 turns it off."""
    reopen_shift_m: float = 0.2
    max_reopens_per_face: int = 1
    workspace_margin_m: float = 3.0
    """Once columns are known, the navigation grid stops this far beyond their boxes (widened
    to hold the goal with 1 m and the robot with 0.3 m to spare): a drifting map cannot lead the robot away from the bridge
    round phantom obstacles. 0 leaves the grid unbounded."""


@dataclass(frozen=True)
class Target:
    """A face to inspect: column id in the parametric map and face index 0..3."""

    column_id: int
    face: int

    def key(self) -> tuple[int, int]:
        return (int(self.column_id), int(self.face))


@dataclass
class TimelineEvent:
    t: float
    kind: str
    text: str


@dataclass
class WorldModel:
    """Shared state of one mission. ``robot`` is any ``robots.port.Robot``; the perception,
    mapping and navigation objects follow docs/interfaces.md (duck-typed, so fakes fit)."""

    robot: Robot
    slam: Any
    segmenter: Any
    mapper: Any
    navigator: Any
    params: MissionParams = field(default_factory=MissionParams)
    grid_builder: Callable[[WorldModel], Any] | None = None
    """``f(world_model) -> OccupancyGrid``; None keeps ``grid`` as it is (tests)."""
    recovery_factory: Callable[..., Any] | None = None
    """``f(kind, **params) -> recovery motion`` (``navigation.Spin`` ...)."""
    capture_sink: Callable[..., Any] | None = None
    """``f(target, frame, labels, meta) -> record`` stores one image (the capture store)."""
    viz: Any = None
    dense: Any = None
    """``mapping.dense.DepthPoints`` or None: depth-sampled voxels voting beside the SLAM points."""
    on_frame: Callable[[WorldModel], None] | None = None
    """Called after each processed frame (the runner records evaluation data and grid evidence)."""

    # beliefs, updated by Perceive
    tick_index: int = 0
    pose: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    """Pose of base_footprint in the map frame (SLAM, dead-reckoned on wheel odometry while lost)."""
    tracking: TrackingState = TrackingState.INITIALISING
    """The SLAM's tracking state, LOST too when the odometry gate overrules an OK."""
    frame: Any = None
    labels: np.ndarray | None = None
    frame_tick: int = -1
    """Tick at which ``frame`` arrived (-1: never)."""
    track: Any = None
    odom: Odometry | None = None
    last_ok_pose: Pose2D | None = None
    last_ok_odom: Pose2D | None = None
    lost_since_s: float | None = None
    gate_history: list[tuple[float, Pose2D, Pose2D]] = field(default_factory=list)
    """(t, trusted map pose, odometry pose) of recent trusted frames (the odometry gate's baseline)."""
    gate_anchor: tuple[float, Pose2D, Pose2D] | None = None
    """(t, SLAM pose, odometry pose) since which an overruled SLAM has moved like the wheels."""
    grid: Any = None
    grid_t: float = -1e9
    map_t: float = -1e9
    map_version: int = 0
    path: list[tuple[float, float, float, float]] = field(default_factory=list)
    """(t, x, y, yaw) of the map-frame pose, one entry per processed frame."""
    faces_skipped: set[tuple[int, int]] = field(default_factory=set)
    faces_skipped_reasons: dict[tuple[int, int], str] = field(default_factory=dict)
    """Why each skipped face was given up: a ``NavError`` value (``tracking_lost``,
    ``goal_in_collision`` ...) or ``capture_failed`` / ``unspecified``."""
    face_errors: dict[tuple[int, int], NavError] = field(default_factory=dict)
    """The last navigation failure per face, cleared when navigating there succeeds."""
    face_viewpoints: dict[tuple[int, int], Viewpoint] = field(default_factory=dict)
    """The pose of its viewpoint region each face was last reached at (absent: nominal)."""
    faces_done: set[tuple[int, int]] = field(default_factory=set)
    view_plans: dict[tuple[int, int], dict[str, Any]] = field(default_factory=dict)
    """Per face, what its view plan (PlanFaceViews) promises and cannot reach, and how many of
    its views were taken or missed (``behaviors.viewing.plan_record``)."""
    current_column: int | None = None
    current_target: Target | None = None
    """The face SelectTarget chose last (RecoverTracking counts its losses against it)."""
    tracking_losses: dict[tuple[int, int], int] = field(default_factory=dict)
    """Tracking losses per face (column id, face) while it was the current target."""
    face_offsets: dict[tuple[int, int], float] = field(default_factory=dict)
    """Shift of a face's goal (and face centre) along the face, metres along the tangent
    (-n_y, n_x), measured by AlignToFace from the image (against the box of that moment)."""
    face_anchors: dict[tuple[int, int], tuple[float, float, float]] = field(default_factory=dict)
    """(x, y, limit) per shifted face: where the face's centre was measured (map frame). While
    there is one, the shift is re-derived from it as the box moves, at most ``limit`` m: a box
    that catches up with the same view afterwards must not move the goal a second time."""
    lateral_corrections: dict[tuple[int, int], int] = field(default_factory=dict)
    captured_at: dict[tuple[int, int], tuple[float, float, float]] = field(default_factory=dict)
    """(x, y, face width) of each face marked done while the box's width along it was the
    square assumption, not a measurement: the map-frame pose the images were taken from and that
    width (``reopen_stale_faces``)."""
    reopens: dict[tuple[int, int], int] = field(default_factory=dict)
    visited_columns: list[int] = field(default_factory=list)
    timeline: list[TimelineEvent] = field(default_factory=list)
    nav_failures: int = 0
    nav_failures_by_kind: dict[str, int] = field(default_factory=dict)
    """Navigation failures per ``NavError`` value (they add up to ``nav_failures``)."""
    last_nav_error: tuple[int, NavError] | None = None
    """(tick, code) of the latest navigation failure (the runner logs it in ``ticks.jsonl``)."""
    point_seen_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Mission time each SLAM map point (by id) was last observed (tracked as an inlier)."""
    grid_clears: list[tuple[float, float, float, float]] = field(default_factory=list)
    """(t, x, y, radius) of each ClearCostmap: map points in the disc not observed since t stay
    out of the occupancy grid (Nav2's clear-costmap recovery, kept per point)."""
    stats: dict[str, float] = field(default_factory=dict)

    # --- clock and bookkeeping -------------------------------------------------------------
    def now(self) -> float:
        return float(self.robot.now())

    def event(self, kind: str, text: str) -> None:
        """Add a line to the mission timeline (report, progress)."""
        self.timeline.append(TimelineEvent(self.now(), kind, text))

    def note_nav_failure(self, target: Target | None, error: NavError) -> None:
        """Count one navigation failure with its code: ``nav_failures``, per kind, per face, and
        a timeline line ``C1 f2: deadlock`` (readers split the code off after ``": "``)."""
        self.nav_failures += 1
        self.nav_failures_by_kind[error.value] = self.nav_failures_by_kind.get(error.value, 0) + 1
        self.last_nav_error = (self.tick_index, error)
        where = "navigation"
        if target is not None:
            self.face_errors[target.key()] = error
            where = f"C{target.column_id} f{target.face}"
        self.event("navigation", f"{where}: {error.value}")

    def skip_face(self, target: Target, reason: str) -> bool:
        """Give the face up with ``reason`` (a ``NavError`` value or a short word); False when it
        was done or skipped already."""
        if self.face_finished(target.column_id, target.face):
            return False
        self.faces_skipped.add(target.key())
        self.faces_skipped_reasons[target.key()] = reason
        self.event("skip", f"column {target.column_id} face {target.face} skipped: {reason}")
        return True

    def viewpoint_goal(self, target: Target, standoff_m: float | None = None) -> Any | None:
        """``goal_for(target)`` moved to the pose of its viewpoint region the face was reached at
        (``face_viewpoints``; the nominal goal when there is none)."""
        goal = self.goal_for(target, standoff_m)
        vp = self.face_viewpoints.get(target.key())
        if goal is None or vp is None or vp.nominal:
            return goal
        x, y, yaw = ViewpointRegion.of_goal(goal).pose(vp)
        return dataclasses.replace(goal, x=x, y=y, yaw=yaw)

    def rebuild_grid(self, t: float | None = None) -> None:
        """Build the occupancy grid from the current map now, stamped ``t`` (default: now);
        nothing without a ``grid_builder``."""
        if self.grid_builder is not None:
            self.grid = self.grid_builder(self)
            self.grid_t = self.now() if t is None else t

    # --- map queries -------------------------------------------------------------------------
    def columns(self) -> list[Any]:
        """Known column entries with enough points to be targets."""
        cols = list(self.mapper.columns())
        n_min = self.params.min_column_points
        return [c for c in cols if int(getattr(c, "n_points", 0)) >= n_min]

    def column(self, column_id: int) -> Any | None:
        for c in self.mapper.columns():
            if int(c.id) == int(column_id):
                return c
        return None

    def face_goals(self, column_id: int, standoff_m: float | None = None) -> list[Any]:
        """The column's four face goals; a goal on a cell the robot cannot stand on (the same
        test the navigator makes: cost >= inscribed) is pushed out along the face normal."""
        s = self.params.standoff_m if standoff_m is None else standoff_m
        grid = self.grid
        try:
            if grid is not None and hasattr(grid, "cost_at"):
                from mapping.grid import INSCRIBED_COST

                def occupied(xy: np.ndarray) -> bool:
                    return bool(grid.cost_at(xy, outside=0) >= INSCRIBED_COST)

                return list(self.mapper.face_goals(int(column_id), float(s), occupied=occupied))
            return list(self.mapper.face_goals(int(column_id), float(s)))
        except KeyError:
            return []  # the column left the map (merged into another, or dropped)

    def goal_for(
        self, target: Target, standoff_m: float | None = None, shifted: bool = True
    ) -> Any | None:
        """The current face goal of ``target`` (follows the box as the map updates it), moved
        along the face where AlignToFace measured the face elsewhere (``shifted``)."""
        for g in self.face_goals(target.column_id, standoff_m):
            if int(g.face) == int(target.face):
                if shifted:
                    shift = self.face_shift(target, g)
                    if shift:
                        g = _shifted_along_face(g, shift)
                return g
        return None

    def face_shift(self, target: Target, goal: Any) -> float:
        """Shift along the face of ``goal`` (unshifted) for ``target``: towards its measured
        centre (``face_anchors``), else ``face_offsets``, else 0."""
        key = target.key()
        anchor = self.face_anchors.get(key)
        if anchor is None:
            return float(self.face_offsets.get(key, 0.0))
        d = np.array(anchor[:2]) - np.asarray(goal.face_center_xy, dtype=float)
        return float(np.clip(d @ face_tangent(goal.normal_xy), -anchor[2], anchor[2]))

    def clear_shift(self, key: tuple[int, int]) -> bool:
        """Forget the face's measured shift; True if there was one."""
        had = key in self.face_offsets or key in self.face_anchors
        self.face_offsets.pop(key, None)
        self.face_anchors.pop(key, None)
        return had

    def face_finished(self, column_id: int, face: int) -> bool:
        key = (int(column_id), int(face))
        if key in self.faces_done or key in self.faces_skipped:
            return True
        col = self.column(column_id)
        return col is not None and int(face) in set(getattr(col, "faces_done", ()))

    def open_faces(self, column_id: int, standoff_m: float | None = None) -> list[Any]:
        """Face goals of a column not yet done or skipped (invalid goals count as skipped)."""
        out = []
        for g in self.face_goals(column_id, standoff_m):
            if self.face_finished(column_id, g.face):
                continue
            if not bool(getattr(g, "valid", True)):
                continue
            out.append(g)
        return out

    def mark_done(self, target: Target) -> None:
        """Record the face as captured; the map keeps it too while the column is still there
        (a column merged away or dropped while its face was being photographed has no entry)."""
        self.faces_done.add(target.key())
        col = self.column(target.column_id)
        if col is not None:
            self.mapper.mark_face_done(int(target.column_id), int(target.face))
            if face_width_measured(col.box, int(target.face)):
                self.captured_at.pop(target.key(), None)  # the width was measured: trusted
            else:
                width = face_width(col.box, int(target.face))
                self.captured_at[target.key()] = (float(self.pose.x), float(self.pose.y), width)

    def reopen_stale_faces(self) -> list[Target]:
        """Open again the faces photographed while the box's width along them was not measured
        (the square assumption) when that width has since changed by more than
        ``params.reopen_width_change_m`` and the goal now lies more than
        ``params.reopen_shift_m`` from where the images were taken (at most
        ``params.max_reopens_per_face`` times each). Measured widths are trusted: boxes also widen
        when drift copies merge into them, and reopening those sends the robot round the map
        again while the drift grows. A width change is a
        change of the box's shape, so a loop closure that moves the whole map reopens nothing.
        Returns the reopened faces."""
        p = self.params
        if p.reopen_width_change_m <= 0:
            return []
        out = []
        for key, (x, y, width_then) in list(self.captured_at.items()):
            if self.reopens.get(key, 0) >= p.max_reopens_per_face:
                continue
            col = self.column(key[0])
            if col is None:
                continue
            width_now = face_width(col.box, key[1])
            if abs(width_now - width_then) <= p.reopen_width_change_m:
                continue
            target = Target(*key)
            self.clear_shift(key)  # measured against the old box
            self.lateral_corrections.pop(key, None)
            goal = self.goal_for(target)
            if goal is None or math.hypot(goal.x - x, goal.y - y) <= p.reopen_shift_m:
                continue
            self.reopens[key] = self.reopens.get(key, 0) + 1
            self.faces_done.discard(key)
            del self.captured_at[key]
            self.mapper.unmark_face_done(key[0], key[1])
            self.event(
                "reopen",
                f"C{key[0]} f{key[1]}: face width {width_then:.2f} -> {width_now:.2f} m, goal "
                f"{math.hypot(goal.x - x, goal.y - y):.2f} m from the images: face opened again",
            )
            out.append(target)
        return out

    def note_observed(self, point_ids: np.ndarray, t: float) -> None:
        """Record that the map points ``point_ids`` were observed at mission time ``t``."""
        ids = np.asarray(point_ids, dtype=np.int64)
        ids = ids[ids >= 0]
        if not ids.size:
            return
        need = int(ids.max()) + 1
        if need > self.point_seen_t.size:
            grown = np.full(max(need, 2 * self.point_seen_t.size), -np.inf)
            grown[: self.point_seen_t.size] = self.point_seen_t
            self.point_seen_t = grown
        self.point_seen_t[ids] = float(t)

    def seen_times(self, point_ids: np.ndarray) -> np.ndarray:
        """(N,) mission time each map point was last observed (-inf: never)."""
        ids = np.asarray(point_ids, dtype=np.int64)
        seen = np.full(ids.shape[0], -np.inf)
        known = (ids >= 0) & (ids < self.point_seen_t.size)
        seen[known] = self.point_seen_t[ids[known]]
        return seen

    def recently_seen(self, point_ids: np.ndarray, since_t: float) -> np.ndarray:
        """(N,) True for the map points observed at or after mission time ``since_t``."""
        seen = self.seen_times(point_ids)
        return np.isfinite(seen) & (seen >= since_t)

    def cleared(self, point_ids: np.ndarray, xyz: np.ndarray) -> np.ndarray:
        """(N,) True for the map points a ClearCostmap removed from the grid: inside a cleared
        disc and not observed since that clear."""
        ids = np.asarray(point_ids, dtype=np.int64)
        out = np.zeros(ids.shape[0], dtype=bool)
        if not self.grid_clears or not ids.size:
            return out
        seen = self.seen_times(ids)
        xy = np.asarray(xyz, dtype=float)[:, :2]
        for t_c, x, y, r in self.grid_clears:
            inside = (xy[:, 0] - x) ** 2 + (xy[:, 1] - y) ** 2 <= r * r
            out |= inside & (seen < t_c)
        return out

    def velocity(self) -> tuple[float, float]:
        if self.odom is None:
            return (0.0, 0.0)
        return (float(self.odom.v_mps), float(self.odom.w_radps))


def install(world_model: WorldModel) -> None:
    """Put ``world_model`` on the blackboard for every behaviour."""
    py_trees.blackboard.Blackboard.set(WORLD_MODEL_KEY, world_model)


def current() -> WorldModel:
    """The installed world model (raises a clear error when there is none)."""
    try:
        wm = py_trees.blackboard.Blackboard.get(WORLD_MODEL_KEY)
    except KeyError:
        raise RuntimeError(
            "no WorldModel on the blackboard: call behaviors.world_model.install(wm) first"
        ) from None
    return wm  # type: ignore[no-any-return]


def mission_now() -> float:
    """Mission clock: the robot's clock when a world model is installed, else the monotonic clock."""
    wm = py_trees.blackboard.Blackboard.storage.get(WORLD_MODEL_KEY)
    if wm is None:
        import time

        return time.monotonic()
    return float(wm.now())


# --- small pose helpers (pure functions) --------------------------------------------------------
def _shifted_along_face(goal: Any, shift_m: float) -> Any:
    """``goal`` (a FaceGoal-like dataclass) and its face centre moved ``shift_m`` along the face
    (tangent (-n_y, n_x))."""
    d = shift_m * face_tangent(goal.normal_xy)
    c = np.asarray(goal.face_center_xy, dtype=float) + d
    return dataclasses.replace(
        goal, x=float(goal.x + d[0]), y=float(goal.y + d[1]), face_center_xy=c
    )


def face_width(box: Any, face: int) -> float:
    """Extent of ``box`` along its face ``face`` (faces 0, 2 span the extent across the yaw
    direction, faces 1, 3 the one along it)."""
    size = np.asarray(box.size, dtype=float)
    return float(size[1] if int(face) % 2 == 0 else size[0])


def face_width_measured(box: Any, face: int) -> bool:
    """Whether the box's extent along face ``face`` was measured (``Box.observed``)."""
    observed = getattr(box, "observed", (True, True))
    return bool(observed[1] if int(face) % 2 == 0 else observed[0])


def pose_from_T(T_map_base: np.ndarray) -> Pose2D:
    """Planar pose of a 4x4 transform (x, y and the yaw of its x axis)."""
    return Pose2D(
        float(T_map_base[0, 3]),
        float(T_map_base[1, 3]),
        math.atan2(float(T_map_base[1, 0]), float(T_map_base[0, 0])),
    )


def compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """a ∘ b: pose b expressed in a's frame, moved into a's parent frame."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2D(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, wrap_angle(a.yaw + b.yaw))


def inverse(a: Pose2D) -> Pose2D:
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2D(-(c * a.x + s * a.y), -(-s * a.x + c * a.y), wrap_angle(-a.yaw))


def relative(a: Pose2D, b: Pose2D) -> Pose2D:
    """Pose of b in a's frame (a⁻¹ ∘ b)."""
    return compose(inverse(a), b)
