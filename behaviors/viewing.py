"""View-planning leaves for full face coverage: PlanFaceViews (plan a face's views with
``mapping.viewplan``), NextView (pop the next one), TiltCamera (move the tilt head and wait),
NavigateToPose (drive to an explicit pose with the mission's navigator), MeasureFace (move the
face to where the inspection camera's depth sees it and re-plan), SkipView (note a view that
could not be taken) and FinishFaceViews (the face is done with what its views got). A face's
views are taken in the order that costs the robot the least time (``tour_order``).

A face's plan lives on the blackboard as a ``FaceViews`` (the tree passes it between the nodes by
a port, ``views="{views}"``); what the optics or the grid cannot reach is written to
``faces.view_plans`` (the face belief) and the timeline, so that the summary and the report list it.

The face's height is the underside of what the column carries (``mapping.face_height``), seen
in the depth voxels of frames taken with the camera tilted up: the perception camera's where the
head turns it, the inspection camera's depth (``Robot.capture_depth``) on a mast, where the
perception camera stays on the base, level, and never sees a cap 3 m up. The views of a face planned to
the column points' top never tilt far enough to see it (the column itself hides what is above
its face), so PlanFaceViews first looks up (``HeightProbe``) where the height is not known yet.

Views are planned with the inspection camera's mount (``Robot.T_base_inspection``: on a mast
where there is one) and its intrinsics. A camera on a mast is planned down to the head's lowest
angle (a raised camera must look down at the bottom of the face); at the base's own mount the
plans start level, as they always have (looking down from 0.2 m adds nothing a level view at a
larger stand-off does not).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from behaviors.base import READ, WRITE, MissionBehaviour, Status, port
from behaviors.nav_step import drive_along, step_navigator
from behaviors.targets import tour_rates
from behaviors.world_model import MissionQueries, Target
from mapping.coverage import CoverageParams, FaceSurface, box_faces
from mapping.face_height import face_top
from mapping.face_offset import FacePlane, measure_face_plane
from mapping.goals import face_tangent
from mapping.viewplan import ViewPlan, ViewPlanParams, Viewpoint, plan_face, unreachable_text
from navigation.errors import NavError, NavState, as_error
from navigation.tour import leg_costs, solve_tour


@dataclass
class FaceViews:
    """The views planned for one face and how far the mission has got through them."""

    target: Target
    face: FaceSurface
    """The face as estimated at planning time (map frame)."""
    plan: ViewPlan
    height_source: str
    """Where the face height came from: ``"column points"`` (the box's top) or ``"port"``."""
    pending: list[Viewpoint] = field(default_factory=list)
    """Views not taken yet, in plan order."""
    current: Viewpoint | None = None
    """The view NextView handed out last (what TiltCamera and CaptureImages work on)."""
    taken: int = 0
    missed: int = 0
    done: list[Viewpoint] = field(default_factory=list)
    """The views taken so far (``note_taken``), kept for a re-plan."""
    params: ViewPlanParams | None = None
    coverage: CoverageParams | None = None
    """The envelope and the coverage criteria the plan was made with (a re-plan reuses them)."""
    replans: int = 0
    looked_up: bool = False
    """Whether the robot has looked up at this face's column for its height (``HeightProbe``)."""
    moves: int = 0
    """Times the face was moved to where the inspection camera's depth saw it (``MeasureFace``)."""

    def note_taken(self) -> None:
        """The current view's images were taken."""
        if self.current is not None:
            self.done.append(self.current)
        self.taken += 1
        self.current = None

    @property
    def index(self) -> int:
        """0-based number of the current view in the plan."""
        return self.taken + self.missed


def estimate_face(
    column: Any, face: int, face_height_m: float = 0.0, points_xyz: np.ndarray | None = None
) -> tuple[FaceSurface, str] | None:
    """The face ``face`` of a mapped column as a ``FaceSurface`` (map frame) and where its height
    came from: ``face_height_m`` when > 0 ("port"); else the underside of the structure on the
    column seen among the map's points ``points_xyz`` (``mapping.face_height``: "structure
    above"); else the top of the column's points (``box.z_max``, "column points"), a lower bound.
    None when the box gives no height."""
    box = column.box
    if face_height_m > 0:
        height, source = float(face_height_m), "port"
    else:
        height, source = float(getattr(box, "z_max", 0.0)), "column points"
        if points_xyz is not None and height > 0:
            height, source = face_top(
                [float(v) for v in np.asarray(box.center_xy, dtype=float)],
                [float(v) for v in np.asarray(box.size, dtype=float)],
                float(box.yaw_rad),
                height,
                points_xyz,
            )
    if not height > 0:
        return None
    faces = box_faces(
        int(column.id),
        [float(v) for v in np.asarray(box.center_xy, dtype=float)],
        [float(v) for v in np.asarray(box.size, dtype=float)],
        float(box.yaw_rad),
        height,
    )
    return faces[int(face) % 4], source


@dataclass(frozen=True)
class HeightProbe:
    """How PlanFaceViews looks up at the structure above a column whose face height is not
    known beyond its points: the robot stands, the head tilts to ``tilt_rad``, Perceive feeds
    the tilted frames' depth to the voxels for ``look_s`` (on a mast PlanFaceViews feeds the
    inspection camera's, ``observe_inspection_depth``), then the face is planned (the next
    TiltCamera levels the head). A camera 0.2 m up, 0.8-2 m from a column, tilted 45-60 deg,
    sees a cap beam's underside 3 m up beside the column; from farther its depth range
    (``DenseParams.max_depth_m``) falls short. A look, once started, runs to its end: its first
    frames may show only the deck farther up, and the lowest surface seen wins."""

    tilt_rad: float = math.radians(60.0)
    """Head angle of the look (clamped to the head's limits): steep, so that from under a cap
    beam running towards the column the beam's underside beside the column is in view, not
    only the deck beyond it."""
    look_s: float = 0.6
    """How long the head stands at the angle (frames count from ``TILT_SETTLE_S`` after it
    arrives)."""
    timeout_s: float = 5.0
    """Give the look up when the head has not arrived by then (plan from the column points)."""
    max_range_m: float = 2.5
    """Look only from within this distance of the column's footprint ..."""
    max_bearing_rad: float = math.radians(45.0)
    """... with the column's centre at most this far off the heading."""
    max_looks: int = 2
    """Looks per column at most (one per face planned) while none shows the structure."""


def _needs_probe(wm: MissionQueries, column: Any, probe: HeightProbe, looks: int) -> bool:
    """Whether to look up before planning ``column``'s face: a tilt head whose look feeds depth
    to the voxels (the perception camera's frames where the head turns it; on a mast, where it
    turns only the inspection camera, that camera's depth, ``Robot.capture_depth``), depth
    voxels, not looked up there ``max_looks`` times yet, the robot near and facing the column."""
    s = wm.services
    spec = s.robot.spec
    # with a head the look has depth to read: the perception camera's (on the head) or, on a
    # mast, the inspection camera's (``perception_on_head`` is False only with a mount)
    if spec.tilt_head is None or s.dense is None or looks >= probe.max_looks:
        return False
    p = wm.perception.pose
    box = column.box
    dx, dy = (float(v) for v in np.asarray(box.center_xy, dtype=float) - (p.x, p.y))
    half = 0.5 * float(np.max(np.asarray(box.size, dtype=float)))
    if math.hypot(dx, dy) - half > probe.max_range_m:
        return False
    off = abs(math.remainder(math.atan2(dy, dx) - p.yaw, math.tau))
    return off <= probe.max_bearing_rad


def observe_inspection_depth(wm: MissionQueries) -> int | None:
    """Feed the inspection camera's depth (``Robot.capture_depth``) to the depth voxels at the
    pose the robot holds and the measured tilt (``Robot.T_base_inspection_at``), as Perceive
    feeds a tilted perception frame (``behaviors.perception``): positions only, for the faces'
    height, no label votes and nothing in the grid's live obstacle layer. Only on a mast (on the
    perception camera's own mount the perception frames carry that depth already). Returns the
    voxels seen, or None when the robot gives no inspection depth (or there are no voxels)."""
    s, per = wm.services, wm.perception
    robot = s.robot
    if s.dense is None or robot.spec.inspection_camera.mount is None:
        return None
    got = robot.capture_depth()
    if got is None:
        return None
    depth, K = got
    T_map_cam = per.pose.T() @ robot.T_base_inspection_at(float(robot.tilt_rad()))
    keyframe = -1 if per.track is None else int(per.track.keyframe)
    labels = np.zeros(np.shape(depth)[:2], np.uint8)
    ids, _ = s.dense.observe(depth, labels, T_map_cam, K, keyframe=keyframe, live=False)
    wm.log.count("inspection_depth_frames")
    return len(ids)


def _map_xyz(wm: MissionQueries) -> np.ndarray:
    """Every map point the mission has, any label: the SLAM map's and the depth voxels'."""
    parts = [np.asarray(wm.services.slam.map_points()[1], dtype=float).reshape(-1, 3)]
    if wm.services.dense is not None:
        parts.append(np.asarray(wm.services.dense.points()[1], dtype=float).reshape(-1, 3))
    return np.vstack(parts)


def _is_free(wm: MissionQueries) -> Any:
    """``is_free(x, y)`` on the occupancy grid, or None without a grid that answers it."""
    grid = wm.costmap.grid
    if grid is None or not hasattr(grid, "is_free"):
        return None

    def free(x: float, y: float) -> bool:
        try:
            return bool(np.all(grid.is_free(np.array([[x, y]]))))
        except (IndexError, ValueError):
            return False  # outside the grid: not known to be free

    return free


class LookUp:
    """One look up at the structure above a column (``HeightProbe``), stepped once per tick
    while the robot stands: tilt the head to the probe's angle, let it settle, feed the depth
    for ``look_s`` (Perceive feeds the perception camera's frames where the head turns it; on
    a mast ``step`` feeds the inspection camera's, ``observe_inspection_depth``), then command
    the head level (the next TiltCamera waits for it)."""

    def __init__(self) -> None:
        self.since: float | None = None
        """Mission time the look started (None: not looking)."""
        self.arrived_t: float | None = None
        self.no_depth = False
        """Set when a mast's inspection camera gave no depth during the look."""

    @property
    def active(self) -> bool:
        return self.since is not None

    def step(self, wm: MissionQueries, probe: HeightProbe) -> bool:
        """Advance the look by one tick; True while it goes on."""
        robot = wm.services.robot
        head = robot.spec.tilt_head
        assert head is not None
        tilt = head.clamp(probe.tilt_rad)
        now = wm.now()
        robot.stop()
        if self.since is None:
            robot.set_tilt(tilt)
            self.since = now
            return True
        if self.arrived_t is None and abs(robot.tilt_rad() - tilt) <= head.tolerance_rad:
            self.arrived_t = now
        from behaviors.perception import TILT_SETTLE_S

        settled = self.arrived_t is not None and now - self.arrived_t >= TILT_SETTLE_S
        if settled and not robot.spec.perception_on_head and observe_inspection_depth(wm) is None:
            self.no_depth = True
        looked = self.arrived_t is not None and now - self.arrived_t >= max(
            probe.look_s, TILT_SETTLE_S
        )
        if looked or now - self.since > probe.timeout_s:
            self.cancel(wm)
            return False
        return True

    def cancel(self, wm: MissionQueries) -> None:
        """End the look (if one is going on) with the head commanded level."""
        if self.since is not None:
            wm.services.robot.set_tilt(0.0)
        self.since = None
        self.arrived_t = None


class PlanFaceViews(MissionBehaviour):
    """Plan the views of ``target``'s face (``mapping.viewplan.plan_face``) with the robot's
    camera (its inspection stream's intrinsics) and tilt head (level only without one: the
    stand-off alone then sets what is reachable). The face is the column box's side, from the
    floor to ``face_height_m`` or, when that is 0, to the underside of what the column carries
    where the map's points show it, else to the top of the column's points; where they do not
    show it yet, the robot first looks up with the tilt head (``HeightProbe``; RUNNING
    meanwhile). Writes the plan to ``views`` and to ``faces.view_plans`` (the face belief);
    FAILURE when the column left the map or no view images any of the face."""

    PROBE = HeightProbe()

    FINE_GSD_MARGIN = 0.05
    """The bottom band's GSD is planned this much finer than the port asks: the robot stands
    within its goal tolerance of a view, at SLAM's pose, and a cell planned at the limit (the
    band's top corners, at 1 mm/px from 0.8 m) is imaged just past it (1.01 mm/px). Not the
    target GSD: the top of a 3.1 m face is imaged near 2 mm/px at the steepest view, planned
    1.9 it would be out of reach."""

    PLAN_MARGIN_PX = 20.0
    """The views are planned as if the image's outer this many pixels showed nothing
    (``CoverageParams.margin_px``; scored with 2): neighbouring views then overlap by at least
    twice that, and the head's tolerance (0.5 deg) and the robot's stand within its goal
    tolerance do not open a row between them (viaduct_2 C2 f1: a 5 cm row at 0.85-0.90 m
    between a low and a lifted view, planned edge to edge)."""

    LOOK_PAST_M = 0.08
    """A face whose top was estimated (not given by the port) is planned with a strip this tall
    above its top in frame of some view (``ViewPlanParams.look_past_m``): the views planned to
    the top alone saw 1-3 cm past it, short of the 5 cm (``FaceMeasure.cut_above_m``)
    MeasureFace needs to see the face go on above a top misread low (viaduct_6, faces planned
    to 1.72-1.76 m that ran to 3.1 m). 3 cm more than that for the robot's stand within its
    goal tolerance; a 3.1 m face's plan keeps its views and poses, a 1.75 m one's takes one
    more tilt."""

    INPUT_PORTS = {
        "target": port(Target, None, "face to plan"),
        "face_height_m": port(
            float, 0.0, "face height (m; 0: the top of the column's points)", ge=0.0
        ),
        "standoff_min_m": port(float, 0.4, "closest camera-to-face distance (m)", gt=0.0),
        "standoff_max_m": port(float, 2.0, "farthest camera-to-face distance (m)", gt=0.0),
        "standoff_step_m": port(float, 0.1, "stand-off spacing of the candidates (m)", gt=0.0),
        "lateral_step_m": port(float, 0.25, "lateral spacing of the candidates (m)", gt=0.0),
        "tilt_step_deg": port(float, 5.0, "tilt spacing of the candidates", gt=0.0),
        "target_gsd_mm": port(float, 2.0, "coarsest ground sampling distance that counts", gt=0.0),
        "fine_gsd_mm": port(float, 1.0, "GSD asked of the bottom band", gt=0.0),
        "max_view_angle_deg": port(float, 60.0, "steepest view that counts", gt=0.0, le=90.0),
        "overlap": port(float, 0.2, "share of neighbouring images that overlaps", ge=0.0, le=0.9),
        "max_views": port(int, 12, "views per face at most", ge=1),
    }
    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS = {"views": port(FaceViews, None, "the face's plan")}

    def initialise(self) -> None:
        self._look = LookUp()
        if not hasattr(self, "_looks"):
            self._looks: dict[int, int] = {}
            """Looks up per column id (none again once the structure is seen)."""
            self._no_depth = False
            """The robot gave no inspection depth on a look (a mast): no more looks."""

    def _look_up(self, column: Any) -> bool:
        """Step the look up at ``column``'s structure; True while it goes on."""
        if not self._look.active:
            self._looks[int(column.id)] = self._looks.get(int(column.id), 0) + 1
        going = self._look.step(self.world, self.PROBE)
        if self._look.no_depth:
            self._no_depth = True  # a mast camera without depth: nothing to look with
        if going:
            self.feedback_message = "looking up at the structure above the column"
        return going

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and hasattr(self, "_look"):
            self._look.cancel(self.world)  # interrupted while looking up: level

    def update(self) -> Status:
        wm = self.world
        target: Target = self.inp("target")
        col = wm.column(target.column_id)
        height_m = self.inp("face_height_m")
        est = None if col is None else estimate_face(col, target.face, height_m, _map_xyz(wm))
        if col is None or est is None:
            self.feedback_message = "column not in the map (or no height)"
            return Status.FAILURE
        looking = self._look.active or (
            est[1] == "column points"
            and not self._no_depth
            and _needs_probe(wm, col, self.PROBE, self._looks.get(int(col.id), 0))
        )
        if looking and self._look_up(col):
            return Status.RUNNING
        face, source = est
        robot = wm.services.robot
        head = robot.spec.tilt_head
        tilt_lo, tilt_hi = planned_tilts(robot.spec)
        params = ViewPlanParams(
            lifts_m=planned_lifts(robot.spec),
            standoff_min_m=self.inp("standoff_min_m"),
            standoff_max_m=max(self.inp("standoff_max_m"), self.inp("standoff_min_m")),
            standoff_step_m=self.inp("standoff_step_m"),
            lateral_step_m=self.inp("lateral_step_m"),
            tilt_min_rad=tilt_lo,
            tilt_max_rad=tilt_hi,
            tilt_step_rad=math.radians(self.inp("tilt_step_deg")),
            overlap=self.inp("overlap"),
            max_views=self.inp("max_views"),
            look_past_m=0.0 if source == "port" else self.LOOK_PAST_M,
        )
        cov = CoverageParams(
            target_gsd_m=self.inp("target_gsd_mm") * 1e-3,
            fine_gsd_m=self.inp("fine_gsd_mm") * 1e-3 * (1.0 - self.FINE_GSD_MARGIN),
            margin_px=self.PLAN_MARGIN_PX,
            max_view_angle_rad=math.radians(self.inp("max_view_angle_deg")),
        )
        plan = plan_face(
            face, robot.capture_intrinsics(), robot.T_base_inspection, params, cov, _is_free(wm)
        )
        views = FaceViews(
            target,
            face,
            plan,
            source,
            pending=_ordered(wm, plan.views),
            params=params,
            coverage=cov,
            looked_up=bool(self._looks.get(int(col.id))),
        )
        self.out("views", views)
        wm.faces.view_plans[target.key()] = plan_record(views, head is not None)
        where = f"C{target.column_id} f{target.face}"
        text = (
            f"{where}: {len(plan.views)} views, {len(plan.poses())} poses, predicted "
            f"{plan.predicted_coverage:.0%} at {cov.target_gsd_m * 1e3:g} mm/px of a "
            f"{face.height_m:.2f} m face (height from the {source}"
            + (", looked up" if self._looks.get(int(target.column_id)) else "")
            + ")"
        )
        if plan.reason:
            text += f"; not reachable: {plan.reason}"
            if plan.unreachable > 0:
                text += f" ({unreachable_text(plan.unreachable, plan.reason, plan.reached_m)})"
        wm.event("viewplan", text)
        if not plan.views:
            self.feedback_message = "no view images the face"
            return Status.FAILURE
        return Status.SUCCESS


def planned_lifts(spec: Any) -> tuple[float, ...]:
    """Camera heights (m above the inspection camera's mount) the views of ``spec``'s robot are
    planned with: the bottom and the top of its lift's travel (the fine band wants the camera
    low, the top of the face wants it high; ``docs/inspection-coverage.md``), ``(0,)`` without
    a lift."""
    lift = spec.lift
    return (0.0,) if lift is None else (0.0, float(lift.travel_m))


def tour_order(
    views: Sequence[Viewpoint],
    start: Sequence[float],
    lift_m: float,
    rates: tuple[float, float],
    lift_mps: float | None,
) -> list[Viewpoint]:
    """A face's views in the order that takes the least robot time from the base pose ``start``
    (x, y, yaw) with the camera lift at ``lift_m``: the legs between their base poses as the
    navigator drives them (``navigation.tour.leg_costs`` at ``rates``, the navigator's top speed
    and turn rate: a diff-drive robot turns round to step back to a larger stand-off, so the
    plan's order, one sweep along the face per height with stand-offs far to near, can cost a
    turn there and back), plus the lift's travel between them at ``lift_mps`` (None: no lift);
    views at one pose cost no leg. The head's travel is the same in any order (it is levelled
    to drive between any two views). ``navigation.tour.solve_tour``: exact up to 7 views."""
    out = list(views)
    if len(out) < 2:
        return out
    G = np.array([[v.x, v.y, v.yaw] for v in out], dtype=float)
    C = leg_costs([float(v) for v in start[:3]], G, *rates)
    if lift_mps is not None and lift_mps > 0:
        L = np.array([float(lift_m)] + [v.lift_m for v in out])
        C = C + np.abs(L[:, None] - L[None, :]) / lift_mps
    return [out[i] for i in solve_tour(C)]


def _ordered(wm: MissionQueries, views: Sequence[Viewpoint]) -> list[Viewpoint]:
    """``views`` in ``tour_order`` from where the robot and its lift are now."""
    robot = wm.services.robot
    p = wm.perception.pose
    lift = robot.spec.lift
    return tour_order(
        views,
        (p.x, p.y, p.yaw),
        robot.lift_m(),
        tour_rates(wm.services.navigator),
        None if lift is None else float(lift.max_speed_mps),
    )


def planned_tilts(spec: Any) -> tuple[float, float]:
    """Lowest and highest tilt (rad) the views of ``spec``'s robot are planned with: (0, 0)
    without a head; from the head's lowest angle for an inspection camera on a mast (its own
    mount), else from level (the base's mount, today's plans)."""
    head = spec.tilt_head
    if head is None:
        return 0.0, 0.0
    if spec.inspection_camera.mount is not None:
        return float(head.min_rad), float(head.max_rad)
    return max(0.0, float(head.min_rad)), float(head.max_rad)


def plan_record(views: FaceViews, tilt_head: bool) -> dict[str, Any]:
    """What a face's plan promises and what it cannot reach (``summary.json`` ``view_plans``)."""
    p, f = views.plan, views.face
    return {
        "column": int(views.target.column_id),
        "face": int(views.target.face),
        "face_height_m": round(f.height_m, 3),
        "height_source": views.height_source,
        "face_width_m": round(f.width_m, 3),
        "tilt_head": tilt_head,
        "lifts_m": [round(v, 3) for v in (views.params.lifts_m if views.params else (0.0,))],
        "views": len(p.views),
        "poses": len(p.poses()),
        "predicted_coverage": round(p.predicted_coverage, 4),
        "predicted_fine": round(p.predicted_fine, 4),
        "unreachable": round(p.unreachable, 4),
        "blocked": round(p.blocked, 4),
        "reason": p.reason,
        "unreachable_above_m": round(p.unreachable_above_m, 3),
        "reached_m": [round(float(v), 3) for v in p.reached_m],
        "taken": views.taken,
        "missed": views.missed,
    }


LOWER_BOUNDS = ("column points", "face depth")
"""Height sources that are lower bounds of the face's top: the column's points, the highest
point of the face an image's depth showed (``MeasureFace``)."""

REPLAN_MIN_M = 0.15
"""A face planned to its column points' top is re-planned when the structure above shows up
in a later view's tilted frames at least this much higher (a lower bound was planned)."""


def replan_taller(wm: MissionQueries, views: FaceViews) -> bool:
    """Re-plan ``views`` when it was planned to a lower bound of its top (``LOWER_BOUNDS``) and
    the map now shows the underside of the structure on the column higher up (the tilted frames
    of the views taken meanwhile saw it): the views already taken count as covered, the rest of
    the face gets new views; a face ``MeasureFace`` moved keeps its measured plane. Once the
    plan runs to the structure above it is not re-planned again; True when the plan changed."""
    if views.height_source not in LOWER_BOUNDS or views.params is None:
        return False
    col = wm.column(views.target.column_id)
    if col is None:
        return False
    est = estimate_face(col, views.target.face, 0.0, _map_xyz(wm))
    if est is None or est[1] == "column points":
        return False
    face, source = est
    if face.height_m < views.face.height_m + REPLAN_MIN_M:
        return False
    if views.moves > 0:
        face = replace(views.face, z1_m=face.z1_m)  # the plane where depth saw it, taller
    old_h = views.face.height_m
    _replan(
        wm,
        views,
        face,
        source,
        f"re-planned for a {face.height_m:.2f} m face (was {old_h:.2f} m; height from the "
        f"{source})",
    )
    return True


def _replan(wm: MissionQueries, views: FaceViews, face: FaceSurface, source: str, why: str) -> None:
    """Re-plan the rest of ``views`` for ``face`` (the views taken count as covered), record
    the plan and say ``why`` on the timeline."""
    assert views.params is not None
    robot = wm.services.robot
    plan = plan_face(
        face,
        robot.capture_intrinsics(),
        robot.T_base_inspection,
        views.params,
        views.coverage,
        _is_free(wm),
        taken=views.done,
    )
    views.face, views.plan, views.height_source = face, plan, source
    views.pending = _ordered(wm, plan.views)
    views.replans += 1
    t = views.target
    wm.faces.view_plans[t.key()] = plan_record(views, robot.spec.tilt_head is not None)
    text = (
        f"C{t.column_id} f{t.face}: {why}, {len(plan.views)} more views, predicted "
        f"{plan.predicted_coverage:.0%}"
    )
    if plan.reason:
        text += f"; not reachable: {plan.reason}"
        if plan.unreachable > 0:
            text += f" ({unreachable_text(plan.unreachable, plan.reason, plan.reached_m)})"
    wm.event("viewplan", text)


class NextView(MissionBehaviour):
    """Hand out the next planned view of ``views``: its base pose on ``goal`` (x, y, yaw, map
    frame) and its camera tilt on ``tilt``. FAILURE when none is left (ends the loop). A face
    planned to its column points' top is first re-planned when the views taken meanwhile showed
    the structure above higher up (``replan_taller``); where it was planned from too far to
    look up, the robot looks up once it stands at the face (RUNNING meanwhile)."""

    INPUT_PORTS = {"views": port(FaceViews, None, "the face's plan (PlanFaceViews)")}
    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS = {
        "goal": port(tuple, None, "base pose of the view (x, y, yaw)"),
        "tilt": port(float, None, "camera tilt of the view (rad)"),
        "lift": port(float, None, "camera lift of the view (m above the mount; 0 without one)"),
    }

    def initialise(self) -> None:
        self._look = LookUp()

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and hasattr(self, "_look"):
            self._look.cancel(self.world)

    def update(self) -> Status:
        views: FaceViews = self.inp("views")
        wm = self.world
        if not self._look.active:
            replan_taller(wm, views)  # the views taken meanwhile may have shown the cap
        if self._look.active or self._should_look(views):
            views.looked_up = True
            if self._look.step(wm, PlanFaceViews.PROBE):
                self.feedback_message = "looking up at the structure above the column"
                return Status.RUNNING
            replan_taller(wm, views)  # with what the look saw
        if not views.pending:
            views.current = None
            self.feedback_message = "no view left"
            return Status.FAILURE
        v = views.pending.pop(0)
        views.current = v
        self.out("goal", (float(v.x), float(v.y), float(v.yaw)))
        self.out("tilt", float(v.tilt_rad))
        self.out("lift", float(v.lift_m))
        self.feedback_message = f"view {views.index + 1} of {len(views.plan.views)}"
        return Status.SUCCESS

    def _should_look(self, views: FaceViews) -> bool:
        """Look up before the next view when the face was planned to its column points' top
        from too far to look (PlanFaceViews did not), the robot now stands near and facing it
        (it has driven to a view), and no look has been made for it: the views of a face
        planned low never tilt up far enough to see the cap, so ``replan_taller`` would wait
        for nothing."""
        if views.looked_up or views.height_source != "column points":
            return False
        if views.taken + views.missed == 0:
            return False  # not driven to the face yet
        col = self.world.column(views.target.column_id)
        return col is not None and _needs_probe(self.world, col, PlanFaceViews.PROBE, 0)


MIN_LOOK_UP_RAD = math.radians(10.0)
"""A mast's head tilted at least this far up feeds its depth to the voxels on arrival
(``observe_inspection_depth``): views up a face see the underside of what the column carries,
and a face planned to its column points' top is re-planned (``replan_taller``)."""


class TiltCamera(MissionBehaviour):
    """Command the camera tilt head to ``tilt`` (rad), and the camera lift to ``lift`` (m, when
    given), and wait until both measure within their tolerances; the robot stands meanwhile.
    SUCCESS at once for a level command (and no lift) on a robot without a head (a lift);
    FAILURE for any other angle (height) there, outside the limits, or when they have not
    arrived by ``timeout_s``. On a mast, an upward angle's arrival feeds the inspection
    camera's depth to the voxels (``observe_inspection_depth``)."""

    INPUT_PORTS = {
        "tilt": port(float, 0.0, "tilt head angle (rad, positive looks up; 0: level)"),
        "lift": port(float, -1.0, "camera lift position (m above its mount; < 0: leave it)"),
        "timeout_s": port(float, 10.0, "give up after this long", gt=0.0),
    }
    BELIEFS = {"perception": READ, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    def initialise(self) -> None:
        self._t0 = self.world.now()
        self._sent = False

    def update(self) -> Status:
        wm = self.world
        robot = wm.services.robot
        tilt = float(self.inp("tilt"))
        lift = float(self.inp("lift"))
        head, lifter = robot.spec.tilt_head, robot.spec.lift
        if head is None and abs(tilt) >= 1e-9:
            self.feedback_message = "no tilt head"
            return Status.FAILURE
        if lifter is None and lift > 1e-9:
            self.feedback_message = "no camera lift"
            return Status.FAILURE
        if lifter is None:
            lift = -1.0  # nothing to move (a 0 m lift on a robot without one is where it is)
        if head is None and lift < 0:
            return Status.SUCCESS
        robot.stop()
        if not self._sent:
            try:
                if head is not None:
                    robot.set_tilt(tilt)
                if lift >= 0:
                    robot.set_lift(lift)
            except ValueError as exc:
                self.feedback_message = str(exc)
                wm.event("tilt", str(exc))
                return Status.FAILURE
            self._sent = True
        tilted = head is None or abs(robot.tilt_rad() - tilt) <= head.tolerance_rad
        lifted = lift < 0 or (
            lifter is not None and abs(robot.lift_m() - lift) <= lifter.tolerance_m
        )
        if tilted and lifted:
            if tilt >= MIN_LOOK_UP_RAD and not robot.spec.perception_on_head:
                observe_inspection_depth(wm)  # a mast looking up: what the faces' top is
            return Status.SUCCESS
        if wm.now() - self._t0 > self.inp("timeout_s"):
            if not tilted:
                self.feedback_message = f"tilt {robot.tilt_rad():.3f} rad, not {tilt:.3f}"
                wm.event("tilt", f"head did not reach {math.degrees(tilt):.1f} deg")
            else:
                self.feedback_message = f"lift {robot.lift_m():.3f} m, not {lift:.3f}"
                wm.event("tilt", f"camera lift did not reach {lift:.2f} m")
            return Status.FAILURE
        return Status.RUNNING


class NavigateToPose(MissionBehaviour):
    """Drive to the explicit pose ``goal`` (x, y, yaw, map frame) with the mission's navigator
    (global planner + DWA); the camera must be level (a tilted camera is not tracked). FAILURE
    with the navigator's ``NavError`` on ``error_code``, or after ``timeout_s``."""

    INPUT_PORTS = {
        "goal": port(tuple, None, "base pose (x, y, yaw)"),
        "xy_tol_m": port(float, -1.0, "position tolerance; <= 0: the mission's"),
        "yaw_tol_rad": port(float, -1.0, "heading tolerance; <= 0: the mission's"),
        "timeout_s": port(float, 120.0, "give up after this long", gt=0.0),
    }
    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS = {
        "error_code": port(NavError, NavError.NONE, "why it failed (NONE on success)"),
    }

    def initialise(self) -> None:
        self._t0 = self.world.now()
        self._sent: tuple[float, float, float] | None = None

    def _fail(self, error: NavError, detail: str = "") -> Status:
        wm = self.world
        wm.services.robot.stop()
        wm.note_nav_failure(wm.faces.current_target, error)
        self.out("error_code", error)
        self.feedback_message = f"navigation failed: {error.value}" + (
            f" ({detail})" if detail else ""
        )
        return Status.FAILURE

    def update(self) -> Status:
        wm = self.world
        head = wm.services.robot.spec.tilt_head
        if head is not None and abs(wm.services.robot.tilt_rad()) > head.tolerance_rad:
            wm.services.robot.stop()
            self.feedback_message = "camera not level: level it before driving"
            return Status.FAILURE
        g = tuple(float(v) for v in self.inp("goal"))
        if len(g) != 3 or not all(math.isfinite(v) for v in g):
            return self._fail(NavError.NO_GOAL, f"bad goal {g}")
        if self._sent != g:
            xy_tol = self.inp("xy_tol_m")
            yaw_tol = self.inp("yaw_tol_rad")
            wm.services.navigator.set_goal(
                g,
                xy_tol if xy_tol > 0 else wm.services.params.goal_xy_tol_m,
                yaw_tol if yaw_tol > 0 else wm.services.params.goal_yaw_tol_rad,
            )
            self._sent = g  # type: ignore[assignment]
        if wm.now() - self._t0 > self.inp("timeout_s"):
            return self._fail(NavError.TIMEOUT, f"{wm.now() - self._t0:.0f} s")
        status = step_navigator(self)
        if status is None:
            return Status.RUNNING
        state = NavState(status.state)
        if state is NavState.SUCCEEDED:
            wm.services.robot.stop()
            self.out("error_code", NavError.NONE)
            return Status.SUCCESS
        if state is NavState.FAILED:
            return self._fail(as_error(status.error))
        drive_along(wm, status)
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        self.stop_robot()
        if new_status is Status.INVALID:
            try:
                self.world.services.navigator.cancel()
            except (RuntimeError, AttributeError):
                pass


@dataclass(frozen=True)
class FaceMeasure:
    """When ``MeasureFace`` moves a face to where the inspection camera's depth sees it."""

    min_shift_m: float = 0.05
    """The plane (along the normal) or the centre (along the face) this far off moves the face:
    the capture's depth check (``perception.image_quality.FACE_DEPTH_TOL``) allows 10 cm, and a
    face a few centimetres off is still imaged where the plan expects it."""
    min_width_change_m: float = 0.1
    """A width measured with both ends in view this much off the planned one replaces it (a
    box fitted too wide puts the face's check on the background beside it)."""
    max_moves: int = 3
    """Moves per face at most (each one re-plans the rest of its views)."""
    search_m: float = 0.5
    """The face is looked for this far from its believed plane first ..."""
    wide_search_m: float = 1.0
    """... and this far when nothing is there: a box fitted from a column's first few hundred
    points can put a face 0.6 m in front of itself (viaduct_6 seed 2, C3's -x face: all eight
    views failed the depth check, and the measurement found no face within 0.5 m)."""
    min_top_gain_m: float = REPLAN_MIN_M
    """The face seen at least this much above its planned top (a lower bound, or a structure
    above misread low) makes it that tall; the face seen ending this much below a top the
    measurements guessed (height source "face depth") makes it that short."""
    cut_above_m: float = 0.05
    """The face running to the image's upper border this much above its planned top ..."""
    continue_m: float = 0.5
    """... goes on above the image: it is planned this much taller than seen, and the views
    up there measure where it ends."""
    same_top_m: float = 0.1
    """A top from the structure above that the map's points still show within this of the
    planned top is the face's top, whatever the face does above it: a column that goes on
    beside a cap beam narrower than itself (viaduct_6's +-x faces, up to the deck) is scored
    to the cap's underside, and views above it are time spent on nothing."""


def measure_face(wm: MissionQueries, views: FaceViews, m: FaceMeasure) -> FacePlane | None:
    """The face of ``views`` in the inspection camera's depth now (``Robot.capture_depth``, the
    pose the robot holds, the measured tilt and lift): ``mapping.face_offset.measure_face_plane``
    within ``m.search_m`` of the believed plane, else within ``m.wide_search_m``. None without a
    mast (the capture's depth check is on the mast's camera), without depth, or
    when the face is not in view."""
    robot = wm.services.robot
    if robot.spec.inspection_camera.mount is None:
        return None
    got = robot.capture_depth()
    if got is None:
        return None
    depth, K = got
    T_map_cam = wm.perception.pose.T() @ robot.T_base_inspection_at(float(robot.tilt_rad()))
    f = views.face
    seen = None
    for search in (m.search_m, m.wide_search_m):
        seen = measure_face_plane(
            depth, K, T_map_cam, f.center_xy, f.normal_xy, f.width_m, f.z1_m, search_m=search
        )
        if seen is not None:
            break
    return seen


def moved_face(
    face: FaceSurface,
    seen: FacePlane,
    m: FaceMeasure,
    move: bool,
    height_source: str,
    keep_top: bool = False,
) -> tuple[FaceSurface, list[str]]:
    """``face`` where ``seen`` puts it, and what changed in words (empty: nothing): when
    ``move``, its plane when ``min_shift_m`` off, and its ends (``FacePlane.ends``: a cut end
    stays where it was believed unless the face is seen beyond it) when they put its centre
    ``min_shift_m`` or its width ``min_width_change_m`` off (a face seen under half as wide is
    not this one); its top (unless ``height_source`` is "port", a height given, or
    ``keep_top``, a structure above the map still shows there, ``FaceMeasure.same_top_m``)
    ``continue_m`` above the top seen when the face runs to the image's upper border above the
    planned top, the top seen when it ends ``min_top_gain_m`` above the planned one, or, for a
    guessed top ("face depth"), below it."""
    changes: list[str] = []
    c = np.asarray(face.center_xy, dtype=float)
    n = np.asarray(face.normal_xy, dtype=float)
    width, z1 = face.width_m, face.z1_m
    if move and abs(seen.offset_m) >= m.min_shift_m:
        c = c + n * seen.offset_m
        changes.append(f"plane {seen.offset_m:+.2f} m")
    ends = seen.ends(width) if move else None
    if ends is not None and ends[1] - ends[0] >= 0.5 * width:  # narrower: another thing's
        lateral, seen_w = 0.5 * (ends[0] + ends[1]), ends[1] - ends[0]
        if abs(lateral) >= m.min_shift_m or abs(seen_w - width) >= m.min_width_change_m:
            c = c + face_tangent(n) * lateral
            changes.append(f"centre {lateral:+.2f} m along, width {width:.2f} -> {seen_w:.2f} m")
            width = seen_w
    top = z1
    if height_source != "port" and not keep_top:
        if seen.top_cut and seen.top_m >= z1 + m.cut_above_m:
            top = seen.top_m + m.continue_m  # it goes on above the image
        elif not seen.top_cut and seen.top_m >= z1 + m.min_top_gain_m:
            top = seen.top_m
        elif not seen.top_cut and height_source == "face depth":
            if seen.top_m <= z1 - m.min_top_gain_m:
                top = seen.top_m  # a guessed top, the face seen ending below it
    if top != z1:
        changes.append(
            f"top {z1:.2f} -> {top:.2f} m" + (" (on above the image)" if seen.top_cut else "")
        )
        z1 = top
    if not changes:
        return face, changes
    return replace(face, center_xy=(float(c[0]), float(c[1])), width_m=width, z1_m=z1), changes


class MeasureFace(MissionBehaviour):
    """Measure the face of ``views`` in the inspection camera's depth where the robot stands
    (after a view, taken or missed, with the camera still at the view's tilt and height) and,
    where the depth puts it elsewhere than planned, move it there and re-plan its remaining
    views (``FaceMeasure``): a box the map fitted 10-35 cm off fails the capture's depth check
    at every view planned from it, and the views re-planned from the measured plane pass it;
    the face seen above its planned top makes it taller. A missed view's part of the face is
    in the re-plan (the views taken count as covered), so the view is retried, not dropped.
    SUCCESS always (nothing measured: the plan stays)."""

    MEASURE = FaceMeasure()

    INPUT_PORTS = {"views": port(FaceViews, None, "the face's plan")}
    BELIEFS = {"perception": READ, "costmap": READ, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        wm = self.world
        views: FaceViews = self.inp("views")
        if views.params is None:
            return Status.SUCCESS
        m = self.MEASURE
        seen = measure_face(wm, views, m)
        if seen is None:
            return Status.SUCCESS
        wm.log.count("face_measurements")
        face, changes = moved_face(
            views.face,
            seen,
            m,
            views.moves < m.max_moves,
            views.height_source,
            views.height_source == "structure above" and _structure_still_at(wm, views, m),
        )
        if not changes:
            return Status.SUCCESS
        moved = face.center_xy != views.face.center_xy or face.width_m != views.face.width_m
        views.moves += int(moved)
        source = views.height_source
        if face.z1_m != views.face.z1_m:
            source = "face depth"
        _replan(
            wm, views, face, source, "moved to where depth sees it (" + ", ".join(changes) + ")"
        )
        self.feedback_message = ", ".join(changes)
        return Status.SUCCESS


def _structure_still_at(wm: MissionQueries, views: FaceViews, m: FaceMeasure) -> bool:
    """Whether the map's points (with what the views taken meanwhile added) still show the
    underside of the structure on ``views``' column within ``m.same_top_m`` of the planned top:
    a cap misread low (the lower edge of a face seen in two parts) is gone from the estimate
    once the views see the face above it (``mapping.face_height``), a real one stays."""
    col = wm.column(views.target.column_id)
    est = None if col is None else estimate_face(col, views.target.face, 0.0, _map_xyz(wm))
    if est is None or est[1] != "structure above":
        return False
    return abs(est[0].z1_m - views.face.z1_m) <= m.same_top_m


class SkipView(MissionBehaviour):
    """Count the current view of ``views`` as missed (navigation or capture failed there); a
    timeline line says which. SUCCESS, so the face goes on with its next view."""

    INPUT_PORTS = {"views": port(FaceViews, None, "the face's plan")}
    BELIEFS = {"faces": WRITE, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        wm = self.world
        views: FaceViews = self.inp("views")
        v = views.current
        if v is not None:
            views.missed += 1
            views.current = None
            t = views.target
            wm.event(
                "viewplan",
                f"C{t.column_id} f{t.face}: view {views.index} missed (stand-off "
                f"{v.standoff_m:.2f} m, tilt {math.degrees(v.tilt_rad):.0f} deg)",
            )
            _update_record(wm, views)
        return Status.SUCCESS


class FinishFaceViews(MissionBehaviour):
    """The face of ``views`` is done: marked done when at least one of its views was taken,
    skipped (reason ``no_view_taken``) when none was. SUCCESS."""

    INPUT_PORTS = {"views": port(FaceViews, None, "the face's plan")}
    BELIEFS = {"perception": READ, "faces": WRITE, "log": WRITE}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        wm = self.world
        views: FaceViews = self.inp("views")
        t = views.target
        _update_record(wm, views)
        if views.taken > 0:
            wm.mark_done(t)
            wm.event(
                "capture",
                f"C{t.column_id} f{t.face}: {views.taken} of {len(views.plan.views)} views taken",
            )
        else:
            wm.skip_face(t, "no_view_taken")
        return Status.SUCCESS


def _update_record(wm: MissionQueries, views: FaceViews) -> None:
    rec = wm.faces.view_plans.get(views.target.key())
    if rec is not None:
        rec["taken"], rec["missed"] = views.taken, views.missed
