"""View planning per face: where to stand and how far to tilt the camera so that a face is
imaged from the floor to the cap at a target ground sampling distance.

Candidates are robot poses facing the face squarely, at a grid of stand-offs and lateral offsets,
each with a grid of camera tilts (one tilt when there is no tilt head). Each candidate's
footprint on the face comes from the coverage model (``mapping.coverage``); a greedy set cover
picks, each round, the candidate that images the most face cells not yet imaged, counting a cell
as new only where neighbouring images will overlap it by ``overlap`` (the mosaic needs common
ground between images). A tilt step at a pose where the robot already stands is cheaper than a
new pose (no driving), so gains at a new pose are discounted by ``move_cost``. The plan is
ordered to keep the drive short: poses along the face in one sweep, tilts bottom to top at each.

A plan can be asked to look past the face's top (``look_past_m``): a strip above the believed
top, counted as imaged where it is in frame. A top that was estimated (the structure above, the
column's points) is then checked by the images themselves: an image whose upper border shows
the face going on past its top says the estimate is low, and one planned to end at the top
shows nothing above it (the 20 px planning margin: 2-3 cm at the face).

Cells that no candidate can image (too high for the optics at any allowed stand-off and tilt,
too low for a camera raised on a mast that cannot tilt down far enough, or every pose that sees
them is blocked) are reported as unreachable with the reason, never hidden; the camera's height
comes from ``T_base_cam`` alone.

Pure numpy; poses in the frame of the face (map or world).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from core.camera import CameraIntrinsics
from mapping.coverage import (
    CaptureView,
    CoverageParams,
    FaceSurface,
    camera_pose_on_floor,
    view_gsd,
)


@dataclass(frozen=True)
class ViewPlanParams:
    """The envelope the planner may use and how it trades images against driving."""

    standoff_min_m: float = 0.4
    """Closest camera-to-face distance (robot footprint, safety margin)."""
    standoff_max_m: float = 1.2
    """Farthest camera-to-face distance tried."""
    standoff_step_m: float = 0.1
    lateral_step_m: float = 0.25
    """Spacing of the lateral offsets tried along the face."""
    tilt_min_rad: float = 0.0
    """Lowest camera tilt (0 = level). Equal min and max: a fixed camera."""
    tilt_max_rad: float = 0.0
    """Highest camera tilt; a tilt head (Dynamixel servo) reaches about 60 deg up."""
    tilt_step_rad: float = math.radians(5.0)
    lifts_m: tuple[float, ...] = (0.0,)
    """Camera heights above the mount the views may use (a camera lift,
    ``robots.spec.CameraLift``); ``(0.0,)``: the camera stays at its mount's height."""
    overlap: float = 0.2
    """Share of an image's footprint that should overlap its neighbours (for the mosaic)."""
    min_gain: float = 0.005
    """Stop when the best candidate adds less than this share of the face."""
    fine_band: bool = True
    """Also plan the bottom ``CoverageParams.fine_height_m`` of the face at ``fine_gsd_m``;
    False plans the whole face at the target GSD only."""
    max_views: int = 40
    look_past_m: float = 0.0
    """Height of a strip above the face's top that some view must have in frame (not at any
    GSD: to see whether the face goes on above its believed top); 0: none."""
    move_cost: float = 0.3
    """Gain discount for a candidate at a pose the plan does not stand at yet (drive time)."""

    @property
    def has_tilt(self) -> bool:
        return self.tilt_max_rad > self.tilt_min_rad


@dataclass(frozen=True)
class Viewpoint:
    """One image to take: robot base pose ``(x, y, yaw)`` and camera tilt; ``standoff_m`` is the
    camera's distance from the face plane, ``lateral_m`` the offset along the face."""

    x: float
    y: float
    yaw: float
    tilt_rad: float
    standoff_m: float
    lateral_m: float
    gain: float
    """Share of the face this view added when it was picked."""
    lift_m: float = 0.0
    """Camera height above its mount (a camera lift; 0 without one)."""


@dataclass(frozen=True)
class ViewPlan:
    """The views of one face and what they are predicted to cover."""

    column: int | str
    face: int
    views: tuple[Viewpoint, ...]
    predicted_coverage: float
    """Share of the face at the target GSD if every view is taken as planned."""
    predicted_fine: float
    """Share of the bottom band at the fine GSD (0 when the plan leaves the band out)."""
    unreachable: float
    """Share that no allowed candidate images at the target GSD."""
    blocked: float
    """Share that only blocked candidates (``is_free`` false) would image."""
    reason: str
    """Why the rest is not covered: '' (full), 'above the optics' reach', 'below the optics'
    reach' (a raised camera that cannot look down far enough), 'above and below the optics'
    reach', 'blocked', 'fine band out of the optics' reach'."""
    unreachable_above_m: float
    """Lowest height from which the face cannot be imaged at the target GSD (the face top when
    all of it can)."""
    reached_m: tuple[float, float] = (0.0, 0.0)
    """Lowest and highest height that some allowed candidate images at the target GSD (the
    face's bottom and top when all of it can; (bottom, bottom) when none)."""

    def poses(self) -> list[tuple[float, float, float]]:
        """Distinct base poses in plan order."""
        out: list[tuple[float, float, float]] = []
        for v in self.views:
            p = (v.x, v.y, v.yaw)
            if not out or out[-1] != p:
                out.append(p)
        return out


def _candidates(
    face: FaceSurface, mount_x_m: float, p: ViewPlanParams
) -> list[tuple[float, float, float, float]]:
    """(camera stand-off, lateral offset, tilt, lift) candidates."""
    ds = np.arange(p.standoff_min_m, p.standoff_max_m + 1e-9, p.standoff_step_m)
    half = max(0.0, face.width_m / 2 - 1e-9)
    n_lat = int(math.floor(half / p.lateral_step_m))
    lats = np.arange(-n_lat, n_lat + 1) * p.lateral_step_m
    if p.has_tilt:
        tilts = np.arange(p.tilt_min_rad, p.tilt_max_rad + 1e-9, p.tilt_step_rad)
    else:
        tilts = np.array([p.tilt_min_rad])
    lifts = sorted({float(h) for h in p.lifts_m}) or [0.0]
    return [
        (float(d), float(s), float(t), h) for h in lifts for d in ds for s in lats for t in tilts
    ]


def lifted(T_base_cam: np.ndarray, lift_m: float) -> np.ndarray:
    """``T_base_cam`` with the camera raised ``lift_m`` metres (a camera lift moves it straight
    up; 0 returns it as it is)."""
    if lift_m == 0.0:
        return np.asarray(T_base_cam)
    T = np.array(T_base_cam, dtype=float)
    T[2, 3] += float(lift_m)
    return T


def base_pose(
    face: FaceSurface, standoff_m: float, lateral_m: float, mount_x_m: float
) -> tuple[float, float, float]:
    """Robot base pose facing the face squarely with its camera ``standoff_m`` from the plane."""
    n = np.asarray(face.normal_xy, dtype=float)
    a = face.along_xy()
    c = np.asarray(face.center_xy, dtype=float) + n * (standoff_m + mount_x_m) + a * lateral_m
    return float(c[0]), float(c[1]), math.atan2(-n[1], -n[0])


def plan_face(
    face: FaceSurface,
    intrinsics: CameraIntrinsics,
    T_base_cam: np.ndarray,
    params: ViewPlanParams | None = None,
    coverage: CoverageParams | None = None,
    is_free: Callable[[float, float], bool] | None = None,
    taken: Sequence[Viewpoint] = (),
) -> ViewPlan:
    """Views that tile ``face`` at ``coverage.target_gsd_m`` (and its bottom band at
    ``fine_gsd_m``); ``is_free(x, y)`` says whether the robot fits at a base position (e.g.
    from the occupancy grid).

    ``taken`` are views already taken of this face (a re-plan after the face's height changed):
    what they image counts as covered from the start, so the plan adds only the views the rest
    of the face needs; they are not in the returned views, but in its predicted coverage."""
    p = params or ViewPlanParams()
    cp = coverage or CoverageParams()
    xyz, sz = face.cells(cp.cell_m)
    n_cells = len(xyz)
    fine_band = sz[:, 1] <= face.z0_m + cp.fine_height_m
    fine_idx = np.flatnonzero(fine_band) if p.fine_band else np.zeros(0, dtype=int)
    n_fine = len(fine_idx)
    past_xyz, past_sz = np.zeros((0, 3)), np.zeros((0, 2))
    if p.look_past_m > 0:
        past = replace(face, z0_m=face.z1_m, z1_m=face.z1_m + p.look_past_m)
        past_xyz, past_sz = past.cells(cp.cell_m)
    mount_x = float(np.asarray(T_base_cam)[0, 3])
    # items to cover: every cell at the target GSD, each fine-band cell at the fine GSD, then
    # each cell of the strip above the top in frame
    masks: list[np.ndarray] = []
    metas: list[tuple[float, float, float, tuple[float, float, float], bool, float]] = []
    for d, s, t, h in _candidates(face, mount_x, p):
        pose = base_pose(face, d, s, mount_x)
        T = camera_pose_on_floor(*pose, lifted(T_base_cam, h), tilt_rad=t)
        visible, gsd, angle = view_gsd(xyz, face.normal_xy, T, intrinsics, cp.margin_px)
        ok = visible & (angle <= cp.max_view_angle_rad)
        items = np.concatenate(
            [
                ok & (gsd <= cp.target_gsd_m),
                (ok & (gsd <= cp.fine_gsd_m))[fine_idx],
                view_gsd(past_xyz, face.normal_xy, T, intrinsics, cp.margin_px)[0],
            ]
        )
        if not items[: n_cells + n_fine].any():
            continue
        free = True if is_free is None else bool(is_free(pose[0], pose[1]))
        masks.append(items)
        metas.append((d, s, t, pose, free, h))
    n_items = n_cells + n_fine + len(past_xyz)
    done = np.zeros(n_items, dtype=bool)
    for v in taken:
        T = camera_pose_on_floor(v.x, v.y, v.yaw, lifted(T_base_cam, v.lift_m), tilt_rad=v.tilt_rad)
        visible, gsd, angle = view_gsd(xyz, face.normal_xy, T, intrinsics, cp.margin_px)
        ok = visible & (angle <= cp.max_view_angle_rad)
        done |= np.concatenate(
            [
                ok & (gsd <= cp.target_gsd_m),
                (ok & (gsd <= cp.fine_gsd_m))[fine_idx],
                view_gsd(past_xyz, face.normal_xy, T, intrinsics, cp.margin_px)[0],
            ]
        )
    if not masks:
        return ViewPlan(
            face.column,
            face.face,
            (),
            0.0,
            0.0,
            1.0,
            0.0,
            "above the optics' reach",
            face.z0_m,
            (face.z0_m, face.z0_m),
        )
    M = np.stack(masks)  # (candidates, items)
    free_mask = np.array([m[4] for m in metas])
    any_cand: np.ndarray = np.asarray(M.any(axis=0), dtype=bool)
    reachable = np.asarray(M[free_mask].any(axis=0) if free_mask.any() else np.zeros(n_items, bool))
    # the overlap border is judged on the face cells; fine items follow their cells
    item_sz = np.concatenate([sz, sz[fine_idx], past_sz])
    shrunk = _shrink(M, item_sz, cp.cell_m, p.overlap)
    covered = done.copy()  # union of the picks' (and the taken views') footprints
    claimed = done.copy()  # union of their shrunken footprints
    # each pick claims its footprint less an overlap border; the next pick is scored on the
    # items it claims that nobody claimed yet, so neighbours tile by their cores and their full
    # footprints overlap. A candidate must still add imaged items to be taken at all.
    chosen: list[int] = []
    stands: set[tuple[float, float, float]] = {(v.x, v.y, v.yaw) for v in taken}
    while len(chosen) < p.max_views:
        adds = (M & ~covered[None, :]).sum(axis=1) / n_items
        claims = (shrunk & ~claimed[None, :]).sum(axis=1) / n_items
        at_new_pose = np.array([m[3] not in stands for m in metas])
        score = (claims + adds) * np.where(at_new_pose, 1.0 - p.move_cost, 1.0)
        score[~free_mask | (adds < p.min_gain)] = -1.0
        score[chosen] = -1.0
        k = int(np.argmax(score))
        if score[k] <= 0.0:
            break
        chosen.append(k)
        stands.add(metas[k][3])
        covered |= M[k]
        claimed |= shrunk[k]
    views = []
    seen = done.copy()
    for k in chosen:
        gain = float((M[k] & ~seen)[:n_cells].sum() / n_cells)
        seen |= M[k]
        d, s_lat, t, pose, _, h = metas[k]
        views.append(Viewpoint(pose[0], pose[1], pose[2], t, d, s_lat, round(gain, 4), h))
    # one sweep along the face per camera height (the lift moves once between sweeps, each
    # sweep back the way the last one came), tilts bottom to top at each pose
    heights = sorted({v.lift_m for v in views})
    sweep = {h: (1.0 if i % 2 == 0 else -1.0) for i, h in enumerate(heights)}
    views.sort(key=lambda v: (v.lift_m, sweep[v.lift_m] * v.lateral_m, -v.standoff_m, v.tilt_rad))
    cells_unreachable = ~any_cand[:n_cells]
    cells_blocked = any_cand[:n_cells] & ~reachable[:n_cells]
    fine_unreachable = ~any_cand[n_cells : n_cells + n_fine]
    cells_reached = any_cand[:n_cells]
    if cells_reached.any():
        reached = (
            float(sz[cells_reached, 1].min() - cp.cell_m / 2),
            float(sz[cells_reached, 1].max() + cp.cell_m / 2),
        )
    else:
        reached = (face.z0_m, face.z0_m)
    reason = ""
    if cells_unreachable.any():
        z_lost = sz[cells_unreachable, 1]
        lost_above = bool((z_lost > reached[0]).any()) or not cells_reached.any()
        lost_below = bool((z_lost < reached[0]).any())
        reason = (
            "above and below the optics' reach"
            if lost_above and lost_below
            else "below the optics' reach"
            if lost_below
            else "above the optics' reach"
        )
    elif cells_blocked.any():
        reason = "blocked"
    elif fine_unreachable.any():
        reason = "fine band out of the optics' reach"
    above = (
        float(sz[cells_unreachable, 1].min() - cp.cell_m / 2)
        if cells_unreachable.any()
        else face.z1_m
    )
    return ViewPlan(
        column=face.column,
        face=face.face,
        views=tuple(views),
        predicted_coverage=float(covered[:n_cells].mean()),
        predicted_fine=float(covered[n_cells : n_cells + n_fine].mean()) if n_fine else 0.0,
        unreachable=float(cells_unreachable.mean()),
        blocked=float(cells_blocked.mean()),
        reason=reason,
        unreachable_above_m=above,
        reached_m=(max(face.z0_m, reached[0]), min(face.z1_m, reached[1])),
    )


def unreachable_text(
    unreachable: float,
    reason: str,
    reached_m: Sequence[float] | None,
    unreachable_above_m: float | None = None,
) -> str:
    """The unreachable share of a plan in words, from the heights some candidate images
    (``ViewPlan.reached_m``): "31 % above 2.40 m", "12 % below 0.35 m", "14 % outside
    0.35-2.95 m", "100 % (none imaged)"; "" when nothing is unreachable. Without ``reached_m`` (an older
    record) the share is put above ``unreachable_above_m``."""
    if not unreachable > 0:
        return ""
    pct = f"{100 * unreachable:.0f} %"
    if reached_m is None or len(reached_m) != 2:
        above = "?" if unreachable_above_m is None else f"{float(unreachable_above_m):.2f}"
        return f"{pct} above {above} m"
    lo, hi = (float(v) for v in reached_m)
    if hi <= lo:
        return f"{pct} (none imaged)"
    if reason.startswith("above and below"):
        return f"{pct} outside {lo:.2f}-{hi:.2f} m"
    if reason.startswith("below"):
        return f"{pct} below {lo:.2f} m"
    return f"{pct} above {hi:.2f} m"


def _before(M: np.ndarray, chosen: Sequence[int], k: int) -> np.ndarray:
    """Cells covered by the picks made before ``k``."""
    i = list(chosen).index(k)
    if i == 0:
        return np.zeros(M.shape[1], dtype=bool)
    return np.asarray(M[list(chosen)[:i]].any(axis=0), dtype=bool)


def _shrink(M: np.ndarray, sz: np.ndarray, cell_m: float, overlap: float) -> np.ndarray:
    """Each footprint less a border of ``overlap / 2`` of its extent on every side, so that
    footprints tiled edge to edge by their shrunken parts overlap by ``overlap``."""
    if overlap <= 0:
        return M
    out = np.zeros_like(M)
    s, z = sz[:, 0], sz[:, 1]
    for i, m in enumerate(M):
        if not m.any():
            continue
        s_lo, s_hi = s[m].min(), s[m].max()
        z_lo, z_hi = z[m].min(), z[m].max()
        bs = overlap / 2 * (s_hi - s_lo)
        bz = overlap / 2 * (z_hi - z_lo)
        # the face's own edges need no overlap
        lo_s = s_lo + (bs if s_lo > s.min() + 1e-9 else 0.0)
        hi_s = s_hi - (bs if s_hi < s.max() - 1e-9 else 0.0)
        lo_z = z_lo + (bz if z_lo > z.min() + 1e-9 else 0.0)
        hi_z = z_hi - (bz if z_hi < z.max() - 1e-9 else 0.0)
        out[i] = (
            m & (s >= lo_s - 1e-9) & (s <= hi_s + 1e-9) & (z >= lo_z - 1e-9) & (z <= hi_z + 1e-9)
        )
    return out


def plan_views_as_captures(
    plan: ViewPlan, intrinsics: CameraIntrinsics, T_base_cam: np.ndarray
) -> list[CaptureView]:
    """The plan's images as the coverage model sees them (to score a plan as if taken)."""
    return [
        CaptureView(
            camera_pose_on_floor(v.x, v.y, v.yaw, lifted(T_base_cam, v.lift_m), v.tilt_rad),
            intrinsics,
        )
        for v in plan.views
    ]
