"""How behaviours, the runner and tests see one mission: ``MissionParams``, the ``World`` handle
(services + beliefs) and the queries that need both (face goals that follow the boxes, faces
done or open, the grid rebuild).

The mission's state is split in two (docs/interfaces.md): *services* that do not change during
a run (``behaviors.services.MissionServices``: robot, SLAM, segmenter, mapper, navigator,
costmap, ...), handed to each leaf at ``setup(services=...)``, and *beliefs* that do
(``behaviors.beliefs``: perception, costmap, faces, log), one blackboard key each. A leaf sees
both through ``MissionBehaviour.world``, a ``MissionQueries`` that reads the beliefs through the
leaf's own blackboard client (so its reads and writes are registered); the runner and the test
kit hold a ``World``. Nothing here reads ground truth.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from behaviors.beliefs import (
    Beliefs,
    CostmapBelief,
    FaceBelief,
    MissionLog,
    PerceptionBelief,
    Target,
    TimelineEvent,
    mission_now,
)
from core.geometry import Pose2D, compose, inverse, relative, wrap_angle
from mapping.goals import FaceGoal, face_tangent
from navigation.errors import NavError
from navigation.viewpoints import ViewpointRegion

if TYPE_CHECKING:
    from behaviors.services import MissionServices
    from mapping.api import MappedColumn

__all__ = [
    "MissionParams",
    "MissionQueries",
    "Target",
    "TimelineEvent",
    "World",
    "compose",
    "face_width",
    "face_width_measured",
    "inverse",
    "mission_now",
    "pose_from_T",
    "relative",
    "wrap_angle",
]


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
    """Live samples this close to a column box are left to the box, unless their pixels were
    labelled as something else than a column (a post beside a face is an obstacle)."""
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


class MissionQueries:
    """The mission's queries over services and beliefs; ``World`` (plain attributes) and a leaf's
    view (``behaviors.base.LeafWorld``: beliefs through the leaf's blackboard client) share them."""

    if TYPE_CHECKING:

        @property
        def services(self) -> MissionServices: ...
        @property
        def perception(self) -> PerceptionBelief: ...
        @property
        def costmap(self) -> CostmapBelief: ...
        @property
        def faces(self) -> FaceBelief: ...
        @property
        def log(self) -> MissionLog: ...

    # --- clock and bookkeeping -------------------------------------------------------------
    def now(self) -> float:
        return self.services.now()

    def event(self, kind: str, text: str) -> None:
        """Add a line to the mission timeline (report, progress)."""
        self.log.event(self.now(), kind, text)

    def note_nav_failure(self, target: Target | None, error: NavError) -> None:
        """Count one navigation failure with its code: ``nav_failures``, per kind, per face, and
        a timeline line ``C1 f2: deadlock`` (readers split the code off after ``": "``)."""
        log = self.log
        log.nav_failures += 1
        log.nav_failures_by_kind[error.value] = log.nav_failures_by_kind.get(error.value, 0) + 1
        log.last_nav_error = (log.tick_index, error)
        where = "navigation"
        if target is not None:
            self.faces.errors[target.key()] = error
            where = f"C{target.column_id} f{target.face}"
        self.event("navigation", f"{where}: {error.value}")

    def skip_face(self, target: Target, reason: str) -> bool:
        """Give the face up with ``reason`` (a ``NavError`` value or a short word); False when it
        was done or skipped already."""
        if self.face_finished(target.column_id, target.face):
            return False
        faces = self.faces
        faces.skipped.add(target.key())
        faces.skip_reasons[target.key()] = reason
        self.event("skip", f"column {target.column_id} face {target.face} skipped: {reason}")
        return True

    def rebuild_grid(self, t: float | None = None) -> None:
        """Build the occupancy grid from the current map now, stamped ``t`` (default: now), with
        the costmap service (``mapping.costmap.MissionCostmap``); nothing without one."""
        s = self.services
        if s.costmap is None:
            return
        perception, costmap = self.perception, self.costmap
        now = self.now() if t is None else float(t)
        ids, xyz = s.slam.map_points()
        path = perception.path
        path_xy = np.array([(p[1], p[2]) for p in path[-2000:]]) if path else None
        pose = perception.pose
        live = s.dense.last_xyz if s.dense is not None else None
        labels = s.dense.last_labels if s.dense is not None else None
        costmap.grid = s.costmap.build(
            now,
            ids,
            xyz,
            costmap.memory,
            [c.box for c in s.mapper.columns()],
            path_xy=path_xy,
            goal_xy=s.navigator.goal,
            robot_xy=(pose.x, pose.y),
            live_xyz=live,
            live_labels=labels,
        )
        costmap.grid_t = now

    # --- map queries -------------------------------------------------------------------------
    def columns(self) -> list[MappedColumn]:
        """Known column entries with enough points to be targets."""
        n_min = self.services.params.min_column_points
        return [c for c in self.services.mapper.columns() if int(c.n_points) >= n_min]

    def column(self, column_id: int) -> MappedColumn | None:
        for c in self.services.mapper.columns():
            if int(c.id) == int(column_id):
                return c
        return None

    def face_goals(self, column_id: int, standoff_m: float | None = None) -> list[FaceGoal]:
        """The column's four face goals; a goal on a cell the robot cannot stand on (the same
        test the navigator makes: cost >= inscribed) is pushed out along the face normal."""
        s = self.services
        standoff = s.params.standoff_m if standoff_m is None else standoff_m
        grid = self.costmap.grid
        try:
            if grid is not None and hasattr(grid, "cost_at"):
                from mapping.grid import INSCRIBED_COST

                def occupied(xy: np.ndarray) -> bool:
                    return bool(grid.cost_at(xy, outside=0) >= INSCRIBED_COST)

                return list(s.mapper.face_goals(int(column_id), float(standoff), occupied=occupied))
            return list(s.mapper.face_goals(int(column_id), float(standoff)))
        except KeyError:
            return []  # the column left the map (merged into another, or dropped)

    def goal_for(
        self, target: Target, standoff_m: float | None = None, shifted: bool = True
    ) -> FaceGoal | None:
        """The current face goal of ``target`` (follows the box as the map updates it), moved
        along the face and along its normal where AlignToFace measured the face elsewhere
        (``shifted``)."""
        for g in self.face_goals(target.column_id, standoff_m):
            if int(g.face) == int(target.face):
                if shifted:
                    shift = self.face_shift(target, g)
                    depth_shift = self.standoff_shift(target, g)
                    if shift:
                        g = _moved(g, shift * face_tangent(g.normal_xy))
                    if depth_shift:
                        g = _moved(g, depth_shift * np.asarray(g.normal_xy, dtype=float))
                return g
        return None

    def viewpoint_goal(self, target: Target, standoff_m: float | None = None) -> FaceGoal | None:
        """``goal_for(target)`` moved to the pose of its viewpoint region the face was reached at
        (``faces.viewpoints``; the nominal goal when there is none)."""
        goal = self.goal_for(target, standoff_m)
        vp = self.faces.viewpoints.get(target.key())
        if goal is None or vp is None or vp.nominal:
            return goal
        x, y, yaw = ViewpointRegion.of_goal(goal).pose(vp)
        return dataclasses.replace(goal, x=x, y=y, yaw=yaw)

    def face_shift(self, target: Target, goal: FaceGoal) -> float:
        """Shift along the face of ``goal`` (unshifted) for ``target``: towards its measured
        centre (``faces.anchors``), else ``faces.offsets``, else 0."""
        key = target.key()
        faces = self.faces
        anchor = faces.anchors.get(key)
        if anchor is None:
            return float(faces.offsets.get(key, 0.0))
        return _anchored_shift(anchor, goal, face_tangent(goal.normal_xy))

    def standoff_shift(self, target: Target, goal: FaceGoal) -> float:
        """Shift along the outward normal of ``goal`` (unshifted) that puts its face where
        depth measured it (``faces.standoff_anchors``, at most its limit), else 0."""
        anchor = self.faces.standoff_anchors.get(target.key())
        if anchor is None:
            return 0.0
        return _anchored_shift(anchor, goal, np.asarray(goal.normal_xy, dtype=float))

    def clear_shift(self, key: tuple[int, int]) -> bool:
        """Forget the face's measured shift along it; True if there was one. The stand-off
        anchor stays: images that fail on distance where it sent the robot say the robot is
        not yet as close as depth wants (the anchor moves the goal at most its limit), not that
        depth measured wrong."""
        faces = self.faces
        had = key in faces.offsets or key in faces.anchors
        faces.offsets.pop(key, None)
        faces.anchors.pop(key, None)
        return had

    def face_finished(self, column_id: int, face: int) -> bool:
        key = (int(column_id), int(face))
        faces = self.faces
        if key in faces.done or key in faces.skipped:
            return True
        col = self.column(column_id)
        return col is not None and int(face) in set(col.faces_done)

    def open_faces(self, column_id: int, standoff_m: float | None = None) -> list[FaceGoal]:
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
        faces = self.faces
        faces.done.add(target.key())
        col = self.column(target.column_id)
        if col is not None:
            self.services.mapper.mark_face_done(int(target.column_id), int(target.face))
            if face_width_measured(col.box, int(target.face)):
                faces.captured_at.pop(target.key(), None)  # the width was measured: trusted
            else:
                width = face_width(col.box, int(target.face))
                pose = self.perception.pose
                faces.captured_at[target.key()] = (float(pose.x), float(pose.y), width)

    def reopen_stale_faces(self) -> list[Target]:
        """Open again the faces photographed while the box's width along them was not measured
        (the square assumption) when that width has since changed by more than
        ``params.reopen_width_change_m`` and the goal now lies more than
        ``params.reopen_shift_m`` from where the images were taken (at most
        ``params.max_reopens_per_face`` times each). Measured widths are trusted: boxes also widen
        when drift copies merge into them, and reopening those sends the robot round the map
        again while the drift grows. A width change is a change of the box's shape, so a loop
        closure that moves the whole map reopens nothing. Returns the reopened faces."""
        p = self.services.params
        if p.reopen_width_change_m <= 0:
            return []
        faces = self.faces
        out = []
        for key, (x, y, width_then) in list(faces.captured_at.items()):
            if faces.reopens.get(key, 0) >= p.max_reopens_per_face:
                continue
            col = self.column(key[0])
            if col is None:
                continue
            width_now = face_width(col.box, key[1])
            if abs(width_now - width_then) <= p.reopen_width_change_m:
                continue
            target = Target(*key)
            self.clear_shift(key)  # measured against the old box
            faces.lateral_corrections.pop(key, None)
            goal = self.goal_for(target)
            if goal is None or math.hypot(goal.x - x, goal.y - y) <= p.reopen_shift_m:
                continue
            faces.reopens[key] = faces.reopens.get(key, 0) + 1
            faces.done.discard(key)
            del faces.captured_at[key]
            self.services.mapper.unmark_face_done(key[0], key[1])
            self.event(
                "reopen",
                f"C{key[0]} f{key[1]}: face width {width_then:.2f} -> {width_now:.2f} m, goal "
                f"{math.hypot(goal.x - x, goal.y - y):.2f} m from the images: face opened again",
            )
            out.append(target)
        return out

    def reopen_returned_faces(self) -> list[Target]:
        """Open again the faces given up because their column left the map (``no_goal``: the
        mapper dropped it, too small or merged away, while the robot drove to it) once a
        column of that id is a target again (at least ``params.min_column_points``): the
        box that comes back is a new fit, so the face's measured shifts are forgotten too. At
        most ``params.max_reopens_per_face`` times each, so a column that flickers in and out
        of the map is not chased for ever. Returns the reopened faces."""
        faces = self.faces
        max_reopens = self.services.params.max_reopens_per_face
        present = {int(c.id) for c in self.columns()}
        out = []
        for key in sorted(faces.skipped):
            if faces.skip_reasons.get(key) != NavError.NO_GOAL.value or key[0] not in present:
                continue
            if faces.reopens.get(key, 0) >= max_reopens:
                continue
            faces.reopens[key] = faces.reopens.get(key, 0) + 1
            faces.skipped.discard(key)
            faces.skip_reasons.pop(key, None)
            faces.errors.pop(key, None)
            faces.lateral_corrections.pop(key, None)
            self.clear_shift(key)
            self.event("reopen", f"C{key[0]} f{key[1]}: its column is back: face opened again")
            out.append(Target(*key))
        return out


@dataclass
class World(MissionQueries):
    """One mission as the runner and the test kit hold it: its services and its beliefs.

    Guarded: setting an attribute that is neither a field nor a member of the class raises
    AttributeError, so code written against the old world model (``wm.grid_builder = ...``,
    ``wm.on_frame = ...``, ``wm.robot = ...``) fails where it stands, saying where the thing
    lives now, instead of hanging a value no leaf reads. (Wrapping a method, as a benchmark
    timing ``rebuild_grid`` does, stays possible.)"""

    services: MissionServices
    perception: PerceptionBelief = field(default_factory=PerceptionBelief)
    costmap: CostmapBelief = field(default_factory=CostmapBelief)
    faces: FaceBelief = field(default_factory=FaceBelief)
    log: MissionLog = field(default_factory=MissionLog)

    def __setattr__(self, name: str, value: Any) -> None:
        if name not in _WORLD_FIELDS and not hasattr(type(self), name):
            where = _MOVED.get(name) or (
                f"services.{name} (World.use({name}=...))"
                if name in _SERVICE_FIELDS
                else f"one of {', '.join(sorted(_WORLD_FIELDS))}"
            )
            raise AttributeError(f"'World' object has no attribute {name!r}: see {where}")
        object.__setattr__(self, name, value)

    @property
    def beliefs(self) -> Beliefs:
        return Beliefs(self.perception, self.costmap, self.faces, self.log)

    def install(self) -> None:
        """Put the beliefs (and the robot's clock) on the blackboard for every behaviour."""
        self.beliefs.install(clock=self.services.robot.now)

    def use(self, **changes: Any) -> None:
        """Replace some services of this world (``MissionServices.replace``): the runner adds
        the capture sink and the live view once they exist; tests swap in a fake. Leaves set up
        before must be set up again (``behaviors.base.setup_tree``)."""
        self.services = self.services.replace(**changes)


_WORLD_FIELDS = frozenset(f.name for f in dataclasses.fields(World))
_SERVICE_FIELDS = frozenset(
    ("robot", "slam", "segmenter", "mapper", "navigator", "params", "costmap")
    + ("recovery_factory", "capture_sink", "viz", "dense", "on_frame")
)
"""``MissionServices``' fields (named here: ``behaviors.services`` imports this module)."""
_MOVED = {
    "grid_builder": "services.costmap (mapping.costmap.MissionCostmap)",
    "grid": "costmap.grid (the CostmapBelief)",
    "pose": "perception.pose (the PerceptionBelief)",
    "tracking": "perception.tracking (the PerceptionBelief)",
    "timeline": "log.timeline (the MissionLog)",
}
"""Where some attributes of the old single world model went."""


# --- small pose helpers (pure functions) --------------------------------------------------------
def _anchored_shift(anchor: tuple[float, float, float], goal: Any, direction: np.ndarray) -> float:
    """Shift along the unit ``direction`` that moves ``goal``'s face centre towards the anchor's
    point (x, y, limit), at most the limit either way."""
    d = np.array(anchor[:2]) - np.asarray(goal.face_center_xy, dtype=float)
    return float(np.clip(d @ direction, -anchor[2], anchor[2]))


def _moved(goal: Any, d_xy: np.ndarray) -> Any:
    """``goal`` (a FaceGoal-like dataclass) and its face centre moved by ``d_xy`` (map frame):
    along the face's tangent for a shift along it, along its normal for a measured stand-off."""
    c = np.asarray(goal.face_center_xy, dtype=float) + d_xy
    return dataclasses.replace(
        goal, x=float(goal.x + d_xy[0]), y=float(goal.y + d_xy[1]), face_center_xy=c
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
