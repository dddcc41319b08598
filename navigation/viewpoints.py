"""Viewpoint regions: the set of poses a face can be imaged from, and the choice of the best
reachable one on the current costmap.

A face is imaged well from more than its one nominal goal (the face centre pushed out along the
normal by the stand-off): from a stand-off within a band, shifted along the face, as long as the
view line to the face centre stays within an angle of the normal and the camera looks at the
centre. ``ViewpointRegion.candidates`` lists those poses, nominal first; ``choose_viewpoint``
keeps the ones whose cell the robot may stand on (cost below inscribed after inflation) and that
one planner search from the robot reaches, and returns the nominal pose when it is among them
(it is the reference captures are scored against), else the one with the least
``path length + deviation_weight x deviation from the nominal``.

``RegionMemory`` is what a navigation leaf keeps per face between its tries: the poses that
failed (and why), so a retry goes to the next-best pose not yet tried, never back to one that
failed (no oscillation between two goals), and waits a little longer after each failure.
Poses within ``RegionParams.exclude_radius_m`` of a failed one are left out with it: on the
lattice they share its way there and whatever walled it in.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from mapping.grid import INSCRIBED_COST, OccupancyGrid
from navigation.errors import NavError
from navigation.footprint import Footprint, footprint_collides
from navigation.planner import PlannerParams, cost_from


@dataclass(frozen=True)
class RegionParams:
    """The extent of a viewpoint region around a face's nominal goal."""

    standoff_band_m: float = 0.15
    """The stand-off may be this much shorter or longer than the nominal one (metres; keep it
    inside the capture check's distance tolerance)."""
    max_lateral_m: float = 0.3
    """Largest shift along the face from its centre (metres)."""
    max_view_angle_rad: float = math.radians(15.0)
    """Largest angle between the view line to the face centre and the face normal (keep it
    inside the capture check's view-angle limit)."""
    step_m: float = 0.05
    """Spacing of the candidate poses, along the normal and along the face."""
    deviation_weight: float = 5.0
    """Metres of path one metre of deviation from the nominal pose is worth when ranking the
    other candidates."""
    exclude_radius_m: float = 0.1
    """A pose whose way there failed (``WAY_ERRORS``: no path, a detour, blocked) also rules
    out the candidates closer than this to it (metres in the stand-off / lateral plane): a pose
    5 cm from one the planner found walled in or a detour away is walled in as well."""

    def __post_init__(self) -> None:
        for name in (
            "standoff_band_m",
            "max_lateral_m",
            "max_view_angle_rad",
            "deviation_weight",
            "exclude_radius_m",
        ):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"RegionParams.{name} must be a finite number >= 0, got {v}")
        if not (math.isfinite(self.step_m) and self.step_m > 0):
            raise ValueError(f"RegionParams.step_m must be > 0, got {self.step_m}")

    @property
    def exact(self) -> bool:
        """True when the region is the nominal pose alone."""
        return self.standoff_band_m < self.step_m and self.max_lateral_m < self.step_m


@dataclass(frozen=True)
class Viewpoint:
    """A pose of a region, relative to the face: ``standoff_m`` along the outward normal from
    the face centre, ``lateral_m`` along the tangent (-n_y, n_x); the camera faces the centre."""

    standoff_m: float
    lateral_m: float = 0.0
    deviation_m: float = 0.0
    """Distance from the nominal pose (metres)."""

    @property
    def nominal(self) -> bool:
        return self.deviation_m < 1e-9


@dataclass(frozen=True)
class ViewpointRegion:
    """Where a face may be imaged from: face centre and outward unit normal (map frame), the
    nominal stand-off (the face goal's distance from the face along the normal) and the
    region's extent."""

    face_center_xy: tuple[float, float]
    normal_xy: tuple[float, float]
    standoff_m: float
    params: RegionParams = RegionParams()

    @classmethod
    def of_goal(cls, goal: object, params: RegionParams | None = None) -> ViewpointRegion:
        """The region of a ``mapping.goals.FaceGoal`` (its nominal pose is the goal's)."""
        c = np.asarray(getattr(goal, "face_center_xy"), dtype=float)  # noqa: B009
        n = np.asarray(getattr(goal, "normal_xy"), dtype=float)  # noqa: B009
        n = n / max(float(np.hypot(*n)), 1e-12)
        g = np.array([float(getattr(goal, "x")), float(getattr(goal, "y"))])  # noqa: B009
        s = float((g - c) @ n)
        return cls(
            (float(c[0]), float(c[1])), (float(n[0]), float(n[1])), s, params or RegionParams()
        )

    def pose(self, vp: Viewpoint) -> tuple[float, float, float]:
        """Map-frame (x, y, yaw) of ``vp``, facing the face centre."""
        c = np.asarray(self.face_center_xy, dtype=float)
        n = np.asarray(self.normal_xy, dtype=float)
        t = np.array([-n[1], n[0]])
        xy = c + vp.standoff_m * n + vp.lateral_m * t
        d = c - xy
        return (float(xy[0]), float(xy[1]), math.atan2(float(d[1]), float(d[0])))

    def candidates(self) -> list[Viewpoint]:
        """Every pose of the region on the ``step_m`` lattice, nominal first, then by deviation
        from it (ties: the shorter stand-off deviation first, then left before right)."""
        p = self.params
        k_s = int(math.floor(p.standoff_band_m / p.step_m + 1e-9))
        k_l = int(math.floor(p.max_lateral_m / p.step_m + 1e-9))
        out = []
        for i in range(-k_s, k_s + 1):
            s = self.standoff_m + i * p.step_m
            if s <= p.step_m:
                continue
            for j in range(-k_l, k_l + 1):
                lat = j * p.step_m
                if math.atan2(abs(lat), s) > p.max_view_angle_rad + 1e-9:
                    continue
                out.append(Viewpoint(s, lat, math.hypot(i * p.step_m, lat)))
        out.sort(
            key=lambda v: (
                round(v.deviation_m, 9),
                abs(v.standoff_m - self.standoff_m),
                -v.lateral_m,
            )
        )
        return out


WAY_ERRORS: frozenset[NavError] = frozenset(
    {NavError.NO_PATH, NavError.DETOUR, NavError.BLOCKED_BY_UNMAPPED}
)
"""Failures of the way to a pose rather than of the pose itself: they rule out its
neighbours within ``RegionParams.exclude_radius_m`` too (the others rule out the pose alone)."""


def untried(
    candidates: Iterable[Viewpoint],
    exclude: Iterable[Viewpoint],
    params: RegionParams,
    exclude_near: Iterable[Viewpoint] = (),
) -> list[Viewpoint]:
    """The ``candidates``, in their order, that are not on a pose of ``exclude`` (within half a
    ``step_m``) nor closer than ``params.exclude_radius_m`` to one of ``exclude_near``."""
    half = 0.5 * params.step_m
    near = max(params.exclude_radius_m, half) - 1e-9
    out = [(e.standoff_m, e.lateral_m, half) for e in exclude]
    out += [(e.standoff_m, e.lateral_m, near) for e in exclude_near]
    return [
        v
        for v in candidates
        if all(math.hypot(v.standoff_m - s, v.lateral_m - lat) >= r for s, lat, r in out)
    ]


@dataclass(frozen=True)
class FailedPose:
    """One pose of a region that navigation gave up on."""

    viewpoint: Viewpoint
    error: NavError
    t: float
    """Mission time of the failure (s)."""


@dataclass
class RegionMemory:
    """The tries at one face's viewpoint region: the poses that failed, oldest first. Kept by
    the navigation leaf across its restarts (a recovery in between), dropped when the face is
    reached."""

    failed: list[FailedPose] = field(default_factory=list)

    def note(self, viewpoint: Viewpoint, error: NavError, t: float) -> None:
        """``viewpoint`` failed with ``error`` at mission time ``t`` (s)."""
        self.failed.append(FailedPose(viewpoint, error, float(t)))

    @property
    def tried(self) -> list[Viewpoint]:
        """The poses that failed themselves (``choose_viewpoint``'s ``exclude``)."""
        return [f.viewpoint for f in self.failed if f.error not in WAY_ERRORS]

    @property
    def tried_way(self) -> list[Viewpoint]:
        """The poses whose way there failed (``WAY_ERRORS``; ``choose_viewpoint``'s
        ``exclude_near``)."""
        return [f.viewpoint for f in self.failed if f.error in WAY_ERRORS]

    @property
    def last_error(self) -> NavError:
        """Why the latest try failed (``NONE`` before any)."""
        return self.failed[-1].error if self.failed else NavError.NONE

    def untried(self, region: ViewpointRegion) -> list[Viewpoint]:
        """The region's candidates (nominal first) that no failure rules out."""
        cands = [Viewpoint(region.standoff_m)] if region.params.exact else region.candidates()
        return untried(cands, self.tried, region.params, self.tried_way)

    def wait_s(self, failures: int, base_s: float, max_factor: float = 8.0) -> float:
        """Seconds to hold still before the next pose after ``failures`` failures in a row:
        ``base_s`` after the first, doubled after each further one, at most ``max_factor`` x
        ``base_s`` (the map gets frames to settle; a wrong map is not re-planned every tick)."""
        if failures <= 0 or base_s <= 0:
            return 0.0
        return float(base_s * min(2.0 ** (failures - 1), max_factor))


@dataclass(frozen=True)
class ViewpointChoice:
    """The outcome of ``choose_viewpoint``."""

    viewpoint: Viewpoint | None
    """The chosen pose (None: none reachable)."""
    pose: tuple[float, float, float] | None
    error: NavError
    """``NONE`` when a pose was chosen; else ``GOAL_IN_COLLISION`` (no candidate cell free),
    ``GOAL_OUTSIDE_MAP`` (every candidate off the grid) or ``NO_PATH`` (free but unreachable)."""
    path_m: float = math.inf
    """Planner cost of the way there (weighted metres, as the planner counts them)."""
    n_candidates: int = 0
    n_free: int = 0
    n_reachable: int = 0


def _reach_cost(dist: np.ndarray, res_c: float, grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    """(K,) cost to reach each point: its planning cell's, or (a free fine cell in a pooled,
    blocked planning cell: the planner judges a goal cell at full resolution) the cheapest
    neighbour's plus one diagonal step."""
    hc, wc = dist.shape
    ij = np.floor((xy[:, ::-1] - grid.origin_xy[::-1]) / res_c).astype(int)
    out = np.full(len(xy), np.inf)
    for k, (i, j) in enumerate(ij):
        if not (0 <= i < hc and 0 <= j < wc):
            continue
        if np.isfinite(dist[i, j]):
            out[k] = dist[i, j]
            continue
        block = dist[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2]
        out[k] = float(block.min()) + math.sqrt(2.0) * res_c
    return out


def planner_levels(planner: PlannerParams | Sequence[PlannerParams] | None) -> list[PlannerParams]:
    """The searches a navigator with ``planner`` (its planners, first asked first) runs before
    it fails with ``NO_PATH``, in order: each planner on its pooled grid, then, with
    ``fine_fallback``, at full resolution."""
    given = (
        [PlannerParams()]
        if planner is None
        else ([planner] if isinstance(planner, PlannerParams) else list(planner))
    )
    out = []
    for p in given:
        out.append(p)
        if p.downsample > 1 and p.fine_fallback:
            out.append(replace(p, downsample=1))
    return out


def choose_viewpoint(
    region: ViewpointRegion,
    grid: OccupancyGrid,
    start_xy: Sequence[float],
    planner: PlannerParams | Sequence[PlannerParams] | None = None,
    exclude: Iterable[Viewpoint] = (),
    footprint: Footprint | None = None,
    exclude_near: Iterable[Viewpoint] = (),
) -> ViewpointChoice:
    """The best reachable pose of ``region`` from ``start_xy`` on ``grid`` (see the module
    docstring), leaving out the poses of ``exclude`` (tried and failed already), those within
    ``RegionParams.exclude_radius_m`` of ``exclude_near`` (their way there failed) and,
    with a ``footprint`` (the robot's polygon), those where it touches an obstacle at the pose's
    heading (a Waffle Pi reaches 0.205 m behind its axis, past its 0.15 m circle).

    ``planner``: the navigator's planner settings, or all of them, widest clearance first
    (``Navigator.planner_levels``): a pose counts as reachable when one of the searches the
    navigator would run reaches it (``planner_levels``), the first one that reaches any pose
    ranks them (then the same through the escape zone of a start too close to something:
    ``GlobalPlanner.plan``'s ``escape``). Judged by the first alone, a pose the navigator would reach with its bare
    clearance, or at full resolution, read as walled in, and a face between clutter failed
    with ``NO_PATH`` before the navigator was asked. The reachable poses that keep the
    smallest of the planners' clearances (the robot radius plus the local planner's margin)
    are preferred to those that merely keep the robot radius: the local planner reaches
    those only by relaxing its margin, and the next map update, a few centimetres of drift or
    a box grown by a cell, puts them inside the inscribed radius (``GOAL_IN_COLLISION`` after
    the robot set off, pose after pose, on gen:113)."""
    p = region.params
    cands = untried(
        region.candidates() if not p.exact else [Viewpoint(region.standoff_m)],
        exclude,
        p,
        exclude_near,
    )
    if not cands:
        return ViewpointChoice(None, None, NavError.NO_PATH)
    poses = np.array([region.pose(v) for v in cands])
    xy = poses[:, :2]
    inside = grid.in_bounds(grid.world_to_cell(xy))
    free = inside & (grid.cost_at(xy) < INSCRIBED_COST)
    if footprint is not None and free.any():
        free[free] &= ~footprint_collides(grid, poses[free], footprint)
    n = len(cands)
    if not free.any():
        why = NavError.GOAL_OUTSIDE_MAP if not inside.any() else NavError.GOAL_IN_COLLISION
        return ViewpointChoice(None, None, why, n_candidates=n)
    levels = planner_levels(planner)
    for escape, level in [(e, lv) for e in (False, True) for lv in levels]:
        dist, res_c = cost_from(grid, start_xy, level, escape=escape)
        reach = np.where(free, _reach_cost(dist, res_c, grid, xy), np.inf)
        ok = np.isfinite(reach)
        if ok.any():
            break
    n_free, n_ok = int(free.sum()), int(ok.sum())
    if not ok.any():
        return ViewpointChoice(None, None, NavError.NO_PATH, n_candidates=n, n_free=n_free)
    # among the reachable poses, those with the clearance the local planner keeps (the least
    # clearance the navigator's planners ask for) come first
    margin = min(lv.min_clearance_m for lv in levels)
    if margin > 0 and grid.clearance_m is not None:
        roomy = ok & (grid.clearance_at(xy) >= margin)
        if roomy.any():
            ok = roomy
    if ok[0] and cands[0].nominal:
        k = 0
    else:
        score = reach + p.deviation_weight * np.array([v.deviation_m for v in cands])
        k = int(np.argmin(np.where(ok, score, np.inf)))
    pose = tuple(float(c) for c in poses[k])
    return ViewpointChoice(
        cands[k], (pose[0], pose[1], pose[2]), NavError.NONE, float(reach[k]), n, n_free, n_ok
    )
