"""2-D occupancy and cost grid for navigation, from SLAM map points and parametric column boxes.

Cells are indexed ``(i, j)`` = (row along +y, column along +x); cell ``(i, j)`` covers
``origin + [j, i] * resolution`` to ``origin + [j + 1, i + 1] * resolution``. Occupancy follows
ROS ``nav_msgs/OccupancyGrid`` (-1 unknown, 0 free, 100 occupied); costs follow Nav2's costmap
(0 free … 252 inflated, 253 inscribed, 254 lethal). Unknown space is traversable at
``GridParams.unknown_cost`` so a robot explores into it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

UNKNOWN = -1
FREE = 0
OCCUPIED = 100

FREE_COST = 0
MAX_INFLATED_COST = 252
INSCRIBED_COST = 253
LETHAL_COST = 254


@dataclass(frozen=True)
class GridParams:
    """How map points become cells."""

    resolution_m: float = 0.05
    """Cell side."""
    z_min_m: float = 0.05
    """Points below this height are floor (they mark their cell as observed free space)."""
    z_max_m: float = 2.0
    """Points above this height (deck, beams, soffit) are ignored."""
    inflation_m: float = 0.55
    """Distance beyond the robot radius over which obstacle cost decays to zero (Nav2
    ``inflation_radius`` minus the footprint radius)."""
    cost_scaling: float = 3.0
    """Exponential decay rate of the inflated cost, per metre (Nav2 ``cost_scaling_factor``)."""
    unknown_cost: int = 40
    """Cost of an unobserved cell: traversable, but dearer than known free space."""
    min_hits: int = 1
    """Points in the height band a cell needs to be occupied (raise it for noisy maps)."""
    floor_tol_m: float = 0.05
    """Points with ``-floor_tol_m <= z < z_min_m`` count as floor (heights above the local
    floor where ``floor_tile_m`` > 0)."""
    floor_tile_m: float = 1.0
    """Side (m) of the tiles the floor's height is estimated on, from the points themselves
    (``local_floor``): a SLAM whose height drifts by a few centimetres places the floor it maps
    later that much above z = 0, and a band fixed at z = 0 takes that floor for obstacles.
    0: the floor is z = 0 everywhere."""
    floor_max_m: float = 0.12
    """The local floor is taken at most this high (m) above z = 0 (and never below 0): higher,
    it is something standing on the floor, not the floor."""
    floor_min_points: int = 20
    """Points near the floor (``-floor_tol_m <= z <= floor_max_m``) a tile needs before its
    floor height is estimated; fewer: z = 0."""
    margin_m: float = 2.0
    """Padding around the data when no ``bounds`` are given."""
    clearance_cap_m: float = 0.7
    """Clearances are exact up to this distance (at least radius + inflation) and capped beyond."""
    max_cells: int = 4_000_000
    """Refuse grids larger than this (a stray far point would otherwise allocate gigabytes)."""
    max_ray_samples: int = 200_000
    """Budget of ray samples for free space per build (rays are subsampled evenly to fit)."""
    max_ray_m: float = 6.0
    """Free space is marked along at most this length of each ray (depth-camera range)."""
    trajectory_clears: bool = True
    """Cells within ``free_radius_m`` of ``free_xy`` (the robot's trajectory) drop their point
    hits: the robot has stood there, so those points are SLAM noise (boxes still win)."""
    live_min_hits: int = 3
    """Live depth samples (``live_xyz``) a cell needs to be occupied: a person fills a cell
    with a column of samples, a stray noisy floor sample does not."""
    live_z_min_m: float = 0.15
    """Live samples below this height are left out (the floor, with depth noise)."""
    assume_free: bool = False
    """Treat cells with no evidence as free (for grids built from known, complete geometry)."""
    see_through_passes: int = 12
    """``GridBuilder`` only: a cell that frames' rays have crossed this many times, and more
    than ``see_through_ratio`` times per map point in it, is free despite its points (a drifting
    SLAM leaves stray points in open space; the camera has looked through them). Column boxes
    always stay occupied. 0 turns it off."""
    see_through_ratio: float = 4.0
    """Crossings per map point a cell needs before its points are overruled (a real surface
    holds many points and rays end on it, not through it)."""

    def __post_init__(self) -> None:
        if not self.resolution_m > 0:
            raise ValueError(f"GridParams.resolution_m must be > 0, got {self.resolution_m}")
        if not self.z_max_m > self.z_min_m:
            raise ValueError("GridParams.z_max_m must be above z_min_m")
        if not 0 <= self.unknown_cost <= MAX_INFLATED_COST:
            raise ValueError(
                f"GridParams.unknown_cost must be in [0, 252], got {self.unknown_cost}"
            )


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """An occupancy grid with its Nav2-style cost layer and clearance field."""

    origin_xy: np.ndarray
    """(2,) world position of the corner of cell (0, 0)."""
    resolution_m: float
    occupancy: np.ndarray
    """(H, W) int8: -1 unknown, 0 free, 100 occupied."""
    cost: np.ndarray
    """(H, W) uint8: 0 free … 252 inflated, 253 inside the robot radius, 254 occupied."""
    clearance_m: np.ndarray | None = None
    """(H, W) float32 distance from the cell centre to the nearest occupied cell's edge, capped
    at ``GridParams.clearance_cap_m`` (or radius + inflation, if larger)."""
    robot_radius_m: float = 0.0
    """The radius the cost layer was inflated with."""

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.occupancy.shape[0]), int(self.occupancy.shape[1]))

    def world_to_cell(self, xy: Any) -> np.ndarray:
        """(N, 2) or (2,) world xy -> integer (i, j) = (row, col); may lie outside the grid."""
        p = np.asarray(xy, dtype=float)
        with np.errstate(over="ignore", invalid="ignore"):
            ij = np.floor((p[..., ::-1] - self.origin_xy[::-1]) / self.resolution_m)
        # NaN and huge coordinates map to cells off the grid (a float->int cast of them is
        # undefined behaviour)
        ij = np.clip(np.nan_to_num(ij, nan=-1.0), -1.0, 2.0**62)
        return ij.astype(np.int64)

    def cell_to_world(self, ij: Any) -> np.ndarray:
        """(N, 2) or (2,) cell (i, j) -> world xy of the cell centre."""
        c = np.asarray(ij, dtype=float)
        return self.origin_xy + (c[..., ::-1] + 0.5) * self.resolution_m

    def in_bounds(self, ij: np.ndarray) -> np.ndarray:
        h, w = self.shape
        ij = np.asarray(ij)
        return (ij[..., 0] >= 0) & (ij[..., 0] < h) & (ij[..., 1] >= 0) & (ij[..., 1] < w)

    def _lookup(self, layer: np.ndarray, xy: Any, outside: float) -> np.ndarray:
        p = np.asarray(xy, dtype=float)
        ij = self.world_to_cell(p.reshape(-1, 2))
        ok = self.in_bounds(ij)
        out = np.full(ij.shape[0], outside, dtype=np.float64)
        out[ok] = layer[ij[ok, 0], ij[ok, 1]]
        return out.reshape(p.shape[:-1])

    def cost_at(self, xy: Any, outside: int = LETHAL_COST) -> np.ndarray:
        """Cost of the cells under world points (..., 2); ``outside`` for points off the grid."""
        return self._lookup(self.cost, xy, outside).astype(np.int32)

    def clearance_at(self, xy: Any, outside: float = 0.0) -> np.ndarray:
        """Clearance (metres) of the cells under world points (..., 2); ``outside`` off the grid."""
        if self.clearance_m is None:
            raise ValueError("OccupancyGrid.clearance_m is None: build the grid with build_grid()")
        return self._lookup(self.clearance_m, xy, outside)

    def lethal_distance_at(self, xy: Any) -> np.ndarray:
        """Exact distance (metres) from world points (..., 2) to the nearest lethal cell (or the
        grid's edge) among the 3 x 3 cells around each point's cell, capped at one cell: a
        finer measure than ``clearance_at``, which is per cell centre."""
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        res = self.resolution_m
        ij = self.world_to_cell(p)
        best = np.full(len(p), res)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                n = ij + np.array([di, dj])
                ok = self.in_bounds(n)
                lethal = np.ones(len(p), dtype=bool)
                lethal[ok] = self.cost[n[ok, 0], n[ok, 1]] >= LETHAL_COST
                lo = self.origin_xy + n[:, ::-1] * res  # the neighbour's lower-left corner
                gap = np.maximum(np.maximum(lo - p, p - (lo + res)), 0.0)
                d = np.hypot(gap[:, 0], gap[:, 1])
                best = np.where(lethal, np.minimum(best, d), best)
        return best.reshape(np.asarray(xy).shape[:-1])

    def is_free(self, xy: Any) -> np.ndarray | bool:
        """True where the robot's centre may stand (cost below the inscribed cost, on the grid)."""
        c = self.cost_at(xy)
        res = c < INSCRIBED_COST
        return bool(res) if res.ndim == 0 else res


def _box_params(box: Any) -> tuple[np.ndarray, np.ndarray, float]:
    """(center_xy, size, yaw) from a ``mapping.boxes.Box``-like object or a tuple."""
    if hasattr(box, "center_xy"):
        return (
            np.asarray(box.center_xy, dtype=float)[:2],
            np.asarray(box.size, dtype=float)[:2],
            float(box.yaw_rad),
        )
    center, size, yaw = box
    return np.asarray(center, dtype=float)[:2], np.asarray(size, dtype=float)[:2], float(yaw)


def _box_corners(center: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    half = 0.5 * size
    local = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float) * half
    return center + local @ np.array([[c, s], [-s, c]])


def _rasterise_box(
    occ: np.ndarray,
    origin: np.ndarray,
    res: float,
    center: np.ndarray,
    size: np.ndarray,
    yaw: float,
) -> None:
    """Mark every cell that the (yawed) box overlaps, conservatively (box grown by half a cell)."""
    corners = _box_corners(center, size, yaw)
    lo = np.floor((corners.min(0) - origin) / res - 1).astype(int)
    hi = np.ceil((corners.max(0) - origin) / res + 1).astype(int)
    h, w = occ.shape
    j0, j1 = max(lo[0], 0), min(hi[0], w)
    i0, i1 = max(lo[1], 0), min(hi[1], h)
    if j0 >= j1 or i0 >= i1:
        return
    xs = origin[0] + (np.arange(j0, j1) + 0.5) * res - center[0]
    ys = origin[1] + (np.arange(i0, i1) + 0.5) * res - center[1]
    c, s = np.cos(yaw), np.sin(yaw)
    u = c * xs[None, :] + s * ys[:, None]
    v = -s * xs[None, :] + c * ys[:, None]
    grow = 0.5 * res * (abs(c) + abs(s))
    inside = (np.abs(u) <= 0.5 * size[0] + grow) & (np.abs(v) <= 0.5 * size[1] + grow)
    occ[i0:i1, j0:j1] |= inside


def _bounds_from_data(
    xy_sets: Iterable[np.ndarray], boxes: Sequence[Any], margin: float
) -> tuple[float, float, float, float]:
    mins, maxs = [], []
    for xy in xy_sets:
        if xy.size:
            mins.append(xy.min(0))
            maxs.append(xy.max(0))
    for b in boxes:
        corners = _box_corners(*_box_params(b))
        mins.append(corners.min(0))
        maxs.append(corners.max(0))
    if not mins:
        return (-margin, -margin, margin, margin)
    lo = np.min(mins, axis=0) - margin
    hi = np.max(maxs, axis=0) + margin
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _cast_free(
    free: np.ndarray,
    origin: np.ndarray,
    res: float,
    origins_xy: np.ndarray,
    ends_xy: np.ndarray,
    p: GridParams,
) -> None:
    """Mark the cells each ray crosses before its end point as observed free space; a ``free``
    of integers counts crossings instead (each cell at most once per call: once per frame).

    A ray runs from its origin towards its end point, stopping one cell short of it (that cell
    holds the obstacle itself) and after ``max_ray_m``: to the last of the points spaced half a
    cell along it that lie before that stop. Its cells are the 4-connected digital line between
    the cells of those two points (consecutive cells share an edge, so a ray never slips
    diagonally between two cells without marking one), drawn by OpenCV's rasteriser into a
    window round the rays, each clipped to the grid first: under a tenth of the CPU time of
    computing and rounding every half-cell sample in numpy (1.5 against 37 ms for 4800 rays of
    up to 7 m on a 300x300 grid; ``tests/mapping/test_grid.py`` bounds the difference to those
    samples' cells: at most one cell either way)."""
    if ends_xy.shape[0] == 0:
        return
    delta = ends_xy - origins_xy
    length = np.hypot(delta[:, 0], delta[:, 1])
    step = 0.5 * res
    # stop one cell short of the end point: that cell holds the obstacle itself
    steps = np.floor((np.minimum(length - res, p.max_ray_m)) / step).astype(np.int64)
    steps = np.maximum(steps, 0)
    total = int(steps.sum())
    if total > p.max_ray_samples:
        keep = max(int(steps.size * p.max_ray_samples / total), 1)
        pick = np.linspace(0, steps.size - 1, keep).astype(np.int64)
        origins_xy, delta, length, steps = origins_xy[pick], delta[pick], length[pick], steps[pick]
    on = steps > 0
    if not on.any():
        return
    o, d, n = origins_xy[on], delta[on], steps[on]
    reach = (n - 1) * step / np.maximum(length[on], 1e-9)
    h, w = free.shape
    # the ray's first and last points in (column, row) cell units, clipped to the grid
    # (Liang-Barsky) before they are rounded to cells: OpenCV's own clipping of a line that
    # leaves the image moves it by up to two cells
    A = (o - origin) / res
    D = (o + d * reach[:, None] - origin) / res - A
    t0, t1 = np.zeros(len(A)), np.ones(len(A))
    out = np.zeros(len(A), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, size in ((0, w), (1, h)):
            for pk, qk in ((-D[:, k], A[:, k]), (D[:, k], size - 1e-6 - A[:, k])):
                r = qk / pk
                t0 = np.where(pk < 0, np.maximum(t0, r), t0)
                t1 = np.where(pk > 0, np.minimum(t1, r), t1)
                out |= (pk == 0) & (qk < 0)
    meets = ~out & (t0 <= t1)
    if not meets.any():
        return
    A, D, t0, t1 = A[meets], D[meets], t0[meets], t1[meets]
    top_cell = np.array([w - 1, h - 1], dtype=float)  # rounding may leave a point on the edge
    a = np.clip(np.floor(A + t0[:, None] * D), 0.0, top_cell)
    b = np.clip(np.floor(A + t1[:, None] * D), 0.0, top_cell)
    lo = np.minimum(a, b).min(axis=0)
    hi = np.maximum(a, b).max(axis=0) + 1
    j0, i0 = int(lo[0]), int(lo[1])
    j1, i1 = int(hi[0]), int(hi[1])
    seg = (np.stack([a, b], axis=1) - np.array([j0, i0], dtype=float)).astype(np.int32)
    mark = np.zeros((i1 - i0, j1 - j0), dtype=np.uint8)
    cv2.polylines(mark, list(seg), False, 1, lineType=cv2.LINE_4)
    crossed = mark.view(bool)
    win = free[i0:i1, j0:j1]
    if free.dtype == bool:
        win |= crossed
        return
    top = np.iinfo(free.dtype).max
    win[crossed & (win < top)] += 1


def build_grid(
    points_xyz: np.ndarray | None,
    boxes: Sequence[Any] = (),
    params: GridParams | None = None,
    robot_radius_m: float = 0.10,
    bounds: tuple[float, float, float, float] | None = None,
    *,
    origins_xyz: np.ndarray | None = None,
    free_xy: np.ndarray | None = None,
    free_radius_m: float = 0.0,
    live_xyz: np.ndarray | None = None,
) -> OccupancyGrid:
    """The occupancy/cost grid of a map.

    ``points_xyz`` (N, 3) are map points (map frame, z up, floor at 0); points in the height band
    ``[z_min_m, z_max_m]`` mark their cell occupied, floor points mark it free. ``boxes`` are
    column boxes (``mapping.boxes.Box`` or ``(center_xy, size, yaw_rad)``), rasterised as occupied.
    ``origins_xyz`` — (3,) or (N, 3) camera positions the points were seen from — enables
    ray-cast free space; ``free_xy`` (K, 2) are positions known to be free (the robot's
    trajectory), cleared with ``free_radius_m``. ``live_xyz`` (L, 3) are what the depth camera
    sees now: cells with ``GridParams.live_min_hits`` of them in the live height band are
    occupied whatever the trajectory says (a person standing where the robot drove before).
    ``bounds`` = (x_min, y_min, x_max, y_max).
    """
    p = params or GridParams()
    origin, occupancy = _occupancy_layer(
        points_xyz, boxes, p, bounds, origins_xyz, free_xy, free_radius_m, live_xyz=live_xyz
    )
    return _with_costs(origin, p.resolution_m, occupancy, p, robot_radius_m)


def _occupancy_layer(
    points_xyz: np.ndarray | None,
    boxes: Sequence[Any],
    p: GridParams,
    bounds: tuple[float, float, float, float] | None,
    origins_xyz: np.ndarray | None,
    free_xy: np.ndarray | None,
    free_radius_m: float,
    see_through: tuple[np.ndarray, np.ndarray] | None = None,
    live_xyz: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(origin (2,), occupancy (H, W) int8) of the map; see ``build_grid``. ``see_through`` =
    (crossing counts, their origin) on the same resolution overrules stray points."""
    res = p.resolution_m
    pts = np.zeros((0, 3)) if points_xyz is None else np.asarray(points_xyz, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"build_grid: points_xyz must be (N, 3), got {pts.shape}")
    if not np.isfinite(pts.sum()):
        pts = pts[np.isfinite(pts).all(axis=1)]
    z = pts[:, 2] - local_floor(pts, p)
    band = (z >= p.z_min_m) & (z <= p.z_max_m)
    floor = (z >= -p.floor_tol_m) & (z < p.z_min_m)
    free_pts = np.zeros((0, 2)) if free_xy is None else np.asarray(free_xy, float).reshape(-1, 2)

    if bounds is None:
        bounds = _bounds_from_data([pts[band | floor, :2], free_pts], boxes, p.margin_m)
    x0, y0, x1, y1 = bounds
    w = max(int(np.ceil((x1 - x0) / res)), 1)
    h = max(int(np.ceil((y1 - y0) / res)), 1)
    if h * w > p.max_cells:
        raise ValueError(
            f"build_grid: bounds {bounds} need {h}x{w} cells > GridParams.max_cells={p.max_cells}"
        )
    origin = np.array([x0, y0], dtype=float)

    def cells(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i = np.floor((xy[:, 1] - y0) / res).astype(np.int64)
        j = np.floor((xy[:, 0] - x0) / res).astype(np.int64)
        ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        return i[ok], j[ok]

    ii, jj = cells(pts[band, :2])
    if p.min_hits <= 1 and see_through is None:
        occupied = np.zeros((h, w), dtype=bool)
        occupied[ii, jj] = True
    else:
        hits = np.bincount(ii * w + jj, minlength=h * w).reshape(h, w)
        occupied = hits >= max(p.min_hits, 1)
        if see_through is not None:
            _see_through(occupied, hits, origin, res, *see_through, p)

    free = np.zeros((h, w), dtype=bool)
    fi, fj = cells(pts[floor, :2])
    free[fi, fj] = True
    if origins_xyz is not None:
        o = np.asarray(origins_xyz, dtype=float)
        o_xy = np.broadcast_to(o[..., :2], (pts.shape[0], 2)) if o.ndim == 1 else o[:, :2]
        if o_xy.shape[0] != pts.shape[0] and o.ndim != 1:
            raise ValueError("build_grid: origins_xyz must be (3,) or one row per point")
        keep = band | floor
        _cast_free(free, origin, res, np.asarray(o_xy)[keep], pts[keep, :2], p)
    if free_pts.size:
        r_cells = int(np.ceil(free_radius_m / res)) if free_radius_m > 0 else 0
        yy, xx = np.mgrid[-r_cells : r_cells + 1, -r_cells : r_cells + 1]
        disk = (xx**2 + yy**2) * res * res <= max(free_radius_m, 0.0) ** 2
        ci, cj = cells(free_pts)
        si = (ci[:, None] + yy[disk][None, :]).ravel()
        sj = (cj[:, None] + xx[disk][None, :]).ravel()
        ok = (si >= 0) & (si < h) & (sj >= 0) & (sj < w)
        free[si[ok], sj[ok]] = True
        if p.trajectory_clears:  # the robot stood there: points in those cells are noise
            occupied[si[ok], sj[ok]] = False
    if live_xyz is not None and len(live_xyz):  # seen now: overrules the trajectory
        lv = np.asarray(live_xyz, dtype=float).reshape(-1, 3)
        lv = lv[np.isfinite(lv).all(axis=1)]
        lv = lv[(lv[:, 2] >= p.live_z_min_m) & (lv[:, 2] <= p.z_max_m)]
        li, lj = cells(lv[:, :2])
        live_hits = np.bincount(li * w + lj, minlength=h * w).reshape(h, w)
        occupied |= live_hits >= max(p.live_min_hits, 1)
    for b in boxes:  # the parametric boxes are authoritative
        _rasterise_box(occupied, origin, res, *_box_params(b))

    occupancy = np.full((h, w), FREE if p.assume_free else UNKNOWN, dtype=np.int8)
    occupancy[free] = FREE
    occupancy[occupied] = OCCUPIED
    return origin, occupancy


def local_floor(points_xyz: np.ndarray, params: GridParams | None = None) -> np.ndarray:
    """(N,) height (m) of the floor under each map point (N, 3), per ``floor_tile_m`` tile.

    The median height of a tile's points near the floor (``-floor_tol_m`` to ``floor_max_m``),
    clipped to ``[0, floor_max_m]``; tiles with fewer than ``floor_min_points`` such points, and
    every tile when ``floor_tile_m`` is 0, keep z = 0. Floor points far outnumber the lowest
    centimetres of what stands on the floor, so the median is the floor's; an object lower than
    ``floor_max_m`` that covers a whole tile reads as a raised floor (its top still counts when
    it is ``z_min_m`` above that)."""
    p = params or GridParams()
    pts = np.asarray(points_xyz, dtype=float).reshape(-1, 3)
    out = np.zeros(len(pts))
    if p.floor_tile_m <= 0 or not len(pts):
        return out
    z = pts[:, 2]
    near = np.flatnonzero((z >= -p.floor_tol_m) & (z <= p.floor_max_m))
    if len(near) < max(p.floor_min_points, 1):
        return out
    tiles = np.floor(pts[:, :2] / p.floor_tile_m).astype(np.int64)
    keys, tile_of = np.unique(tiles, axis=0, return_inverse=True)
    tile_of = tile_of.ravel()
    t_near = tile_of[near]
    order = np.lexsort((z[near], t_near))  # by tile, then height: medians by index
    t_sorted, z_sorted = t_near[order], z[near][order]
    counts = np.bincount(t_sorted, minlength=len(keys))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    level = np.zeros(len(keys))
    full = counts >= max(p.floor_min_points, 1)
    lo = starts[full] + (counts[full] - 1) // 2
    hi = starts[full] + counts[full] // 2
    level[full] = 0.5 * (z_sorted[lo] + z_sorted[hi])
    return np.clip(level, 0.0, p.floor_max_m)[tile_of]


def _overlap(
    origin: np.ndarray,
    shape: tuple[int, int],
    base_origin: np.ndarray,
    base_shape: tuple,
    res: float,
) -> tuple[tuple[slice, slice], tuple[slice, slice]] | None:
    """Where a grid at ``origin`` of ``shape`` overlaps a base layer on the same lattice:
    (slices into the grid, slices into the base), or None when they do not overlap."""
    off = np.round((origin - base_origin) / res).astype(int)
    h, w = shape
    H, W = base_shape[:2]
    i0, j0 = max(off[1], 0), max(off[0], 0)
    i1, j1 = min(off[1] + h, H), min(off[0] + w, W)
    if i0 >= i1 or j0 >= j1:
        return None
    mine = (slice(i0 - off[1], i1 - off[1]), slice(j0 - off[0], j1 - off[0]))
    return mine, (slice(i0, i1), slice(j0, j1))


def _see_through(
    occupied: np.ndarray,
    hits: np.ndarray,
    origin: np.ndarray,
    res: float,
    passes: np.ndarray,
    passes_origin: np.ndarray,
    p: GridParams,
) -> None:
    """Clear the point-occupied cells that rays crossed often enough (see ``GridParams``)."""
    if p.see_through_passes <= 0:
        return
    ov = _overlap(origin, occupied.shape, passes_origin, passes.shape, res)
    if ov is None:
        return
    win, base = ov
    n = passes[base].astype(np.float32)
    seen_through = (n >= p.see_through_passes) & (n > p.see_through_ratio * hits[win])
    occupied[win] &= ~seen_through


def capped_distance_cells(occupied: np.ndarray, cap: int) -> np.ndarray:
    """Exact Euclidean distance (in cells, float32) from each cell to the nearest occupied cell,
    capped at ``cap`` (cells farther away read ``cap``).

    Separable: the distance along each row (two running accumulations), then the minimum over
    the ``2 cap + 1`` nearby rows of ``g(row)^2 + dy^2`` (Felzenszwalb's second pass, bounded).
    Bounding it is what makes it cheap: a few vectorised passes instead of a full transform.
    """
    h, w = occupied.shape
    if cap > 127:
        raise ValueError(f"capped_distance_cells: cap must be <= 127 cells, got {cap}")
    far = cap + 1
    j = np.arange(w, dtype=np.int32)
    left = np.where(occupied, j, np.int32(-(10**6)))
    np.maximum.accumulate(left, axis=1, out=left)
    right = np.where(occupied, j, np.int32(10**6))[:, ::-1]
    right = np.minimum.accumulate(right, axis=1)[:, ::-1]
    g = np.minimum(np.minimum(j - left, right - j), far).astype(np.int16)
    g2 = g * g  # <= 128^2 fits int16 arithmetic below (half the memory traffic of int32)
    d2 = g2.copy()
    tmp = np.empty_like(g2)
    for dy in range(1, min(cap, h - 1) + 1):
        dd = np.int16(dy * dy)
        np.add(g2[:-dy], dd, out=tmp[:-dy])
        np.minimum(d2[dy:], tmp[:-dy], out=d2[dy:])
        np.add(g2[dy:], dd, out=tmp[dy:])
        np.minimum(d2[:-dy], tmp[dy:], out=d2[:-dy])
    return np.minimum(np.sqrt(d2, dtype=np.float32), np.float32(cap))


def _cost_layer(
    clearance: np.ndarray, occupancy: np.ndarray, p: GridParams, robot_radius_m: float
) -> np.ndarray:
    """Nav2-style costs from clearance (m) and occupancy."""
    beyond = clearance - robot_radius_m
    cost = np.zeros(occupancy.shape, dtype=np.uint8)
    ramp = (beyond >= 0) & (beyond <= p.inflation_m)
    cost[ramp] = (MAX_INFLATED_COST * np.exp(-p.cost_scaling * beyond[ramp])).astype(np.uint8)
    unknown = occupancy == UNKNOWN
    cost[unknown] = np.maximum(cost[unknown], p.unknown_cost)
    cost[beyond < 0] = INSCRIBED_COST
    cost[occupancy == OCCUPIED] = LETHAL_COST
    return cost


def _with_costs(
    origin: np.ndarray, res: float, occupancy: np.ndarray, p: GridParams, robot_radius_m: float
) -> OccupancyGrid:
    occupied = occupancy == OCCUPIED
    cap_cells = int(np.ceil(max(p.clearance_cap_m, robot_radius_m + p.inflation_m) / res)) + 1
    rows = np.nonzero(occupied.any(axis=1))[0]
    clearance = np.full(occupancy.shape, np.float32(cap_cells * res - 0.5 * res))
    if rows.size:
        # beyond ``cap`` cells of the occupied cells' bounding box every distance is capped
        cols = np.nonzero(occupied.any(axis=0))[0]
        h, w = occupied.shape
        i0, i1 = max(rows[0] - cap_cells, 0), min(rows[-1] + cap_cells + 1, h)
        j0, j1 = max(cols[0] - cap_cells, 0), min(cols[-1] + cap_cells + 1, w)
        dist = capped_distance_cells(occupied[i0:i1, j0:j1], cap_cells)
        clearance[i0:i1, j0:j1] = np.maximum(
            dist * np.float32(res) - np.float32(0.5 * res), np.float32(0.0)
        )
    cost = _cost_layer(clearance, occupancy, p, robot_radius_m)
    return OccupancyGrid(
        origin_xy=origin,
        resolution_m=res,
        occupancy=occupancy,
        cost=cost,
        clearance_m=clearance,
        robot_radius_m=float(robot_radius_m),
    )


def with_obstacles(
    grid: OccupancyGrid,
    boxes: Sequence[Any],
    params: GridParams | None = None,
) -> OccupancyGrid:
    """A copy of ``grid`` with extra boxes marked occupied (keep-out zones, sensed obstacles)."""
    occ = grid.occupancy.copy()
    mask = occ == OCCUPIED
    for b in boxes:
        _rasterise_box(mask, grid.origin_xy, grid.resolution_m, *_box_params(b))
    occ[mask] = OCCUPIED
    return _with_costs(
        grid.origin_xy, grid.resolution_m, occ, params or GridParams(), grid.robot_radius_m
    )


def workspace_bounds(
    boxes: Sequence[Any],
    anchors_xy: Iterable[Any] = (),
    margin_m: float = 3.0,
    robot_xy: Any = None,
) -> tuple[float, float, float, float] | None:
    """(x_min, y_min, x_max, y_max): the column boxes grown by ``margin_m``, widened to hold
    every anchor (a goal) with 1 m to spare and the robot with 0.3 m (only just: were it given
    room beyond itself, a robot heading out would push the limit ahead of it); None without
    boxes or with a margin of 0 (no limit)."""
    if not boxes or margin_m <= 0:
        return None
    corners = np.concatenate([_box_corners(*_box_params(b)) for b in boxes])
    lo, hi = corners.min(axis=0) - margin_m, corners.max(axis=0) + margin_m
    spares = [(a, 1.0) for a in anchors_xy]
    if robot_xy is not None:
        spares.append((robot_xy, 0.3))
    for a, spare in spares:
        xy = np.asarray(a, dtype=float)[:2]
        if np.isfinite(xy).all():
            lo, hi = np.minimum(lo, xy - spare), np.maximum(hi, xy + spare)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


class GridBuilder:
    """Incremental grid for a mission: accumulates ray-cast free space frame by frame, and on
    ``build`` rebuilds the occupancy of the current map, recomputing distances and costs only
    around the cells that changed since the last build.

    Occupied cells come from the current map points on every build (SLAM moves and culls points,
    so they are not accumulated); free space only ever grows. The grid covers the robot's
    trajectory, the camera positions and the column boxes plus ``reach_m``, snapped outwards to
    ``chunk_m`` so that its shape changes rarely (a shape change costs a full rebuild). When
    nothing changed, ``build`` returns the previous grid object itself (planners key on it).
    """

    def __init__(
        self,
        params: GridParams | None = None,
        robot_radius_m: float = 0.10,
        extent: tuple[float, float, float, float] = (-40.0, -40.0, 40.0, 40.0),
        reach_m: float = 8.0,
        chunk_m: float = 4.0,
    ) -> None:
        self.params = params or GridParams()
        self.robot_radius_m = robot_radius_m
        self.extent = extent
        self.reach_m, self.chunk_m = reach_m, chunk_m
        res = self.params.resolution_m
        self._origin = np.array(extent[:2], dtype=float)
        w = int(np.ceil((extent[2] - extent[0]) / res))
        h = int(np.ceil((extent[3] - extent[1]) / res))
        if h * w > 4 * self.params.max_cells:
            raise ValueError(f"GridBuilder: extent {extent} is too large for the resolution")
        self._free = np.zeros((h, w), dtype=np.uint16)
        """Ray crossings per cell (frames); > 0 is observed free space."""
        self._cam_lo = np.array([np.inf, np.inf])
        self._cam_hi = -self._cam_lo
        self._last: OccupancyGrid | None = None
        self.full_rebuilds = 0
        """How many builds recomputed the whole distance field (for tests and benchmarks)."""

    def observe(self, points_xyz: np.ndarray, camera_xyz: np.ndarray) -> None:
        """Add one frame: the map points it observed and the camera position (map frame)."""
        pts = np.asarray(points_xyz, dtype=float).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)]
        z = pts[:, 2]
        keep = (z >= -self.params.floor_tol_m) & (z <= self.params.z_max_m)
        ends = pts[keep, :2]
        cam_xy = np.asarray(camera_xyz, dtype=float)[:2]
        cam = np.broadcast_to(cam_xy, ends.shape)
        _cast_free(self._free, self._origin, self.params.resolution_m, cam, ends, self.params)
        self._cam_lo = np.minimum(self._cam_lo, cam_xy)
        self._cam_hi = np.maximum(self._cam_hi, cam_xy)

    def crossings(self, xy: Any) -> np.ndarray:
        """How many frames' rays crossed the cells under world points (..., 2) (0 off the extent)."""
        p = np.asarray(xy, dtype=float)
        ij = np.floor((p.reshape(-1, 2)[:, ::-1] - self._origin[::-1]) / self.params.resolution_m)
        ij = ij.astype(np.int64)
        h, w = self._free.shape
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < h) & (ij[:, 1] >= 0) & (ij[:, 1] < w)
        out = np.zeros(ij.shape[0], dtype=np.int64)
        out[ok] = self._free[ij[ok, 0], ij[ok, 1]]
        return out.reshape(p.shape[:-1])

    def build(
        self,
        map_xyz: np.ndarray | None,
        boxes: Sequence[Any] = (),
        bounds: tuple[float, float, float, float] | None = None,
        free_xy: np.ndarray | None = None,
        free_radius_m: float = 0.0,
        keep_in: tuple[float, float, float, float] | None = None,
        live_xyz: np.ndarray | None = None,
    ) -> OccupancyGrid:
        """The grid of the current map, with the accumulated free space; ``live_xyz`` as in
        ``build_grid``.

        ``keep_in`` = (x_min, y_min, x_max, y_max) caps the grid (snapped outwards to the chunk
        lattice): nothing beyond it can be planned through, so a robot whose map drifts cannot
        be led away round phantom obstacles. It must contain the robot.
        """
        p = self.params
        box = bounds if bounds is not None else self._bounds(map_xyz, boxes, free_xy, keep_in)
        origin, occ = _occupancy_layer(
            map_xyz,
            boxes,
            p,
            box,
            None,
            free_xy,
            free_radius_m,
            (self._free, self._origin),
            live_xyz=live_xyz,
        )
        res = p.resolution_m
        ov = _overlap(origin, occ.shape, self._origin, self._free.shape, res)
        if ov is not None:
            sub = occ[ov[0]]
            sub[(self._free[ov[1]] > 0) & (sub == UNKNOWN)] = FREE
        last = self._last
        if (
            last is None
            or last.shape != occ.shape
            or not np.allclose(last.origin_xy, origin)
            or last.robot_radius_m != self.robot_radius_m
        ):
            self._last = _with_costs(origin, res, occ, p, self.robot_radius_m)
            self.full_rebuilds += 1
            return self._last
        changed = occ != last.occupancy
        if not changed.any():
            return last
        self._last = _update_costs(last, occ, changed, p)
        return self._last

    def _bounds(
        self,
        map_xyz: np.ndarray | None,
        boxes: Sequence[Any],
        free_xy: np.ndarray | None,
        keep_in: tuple[float, float, float, float] | None = None,
    ) -> tuple[float, float, float, float]:
        sets = []
        if free_xy is not None:
            sets.append(np.asarray(free_xy, float).reshape(-1, 2))
        if np.isfinite(self._cam_lo).all():
            sets.append(np.stack([self._cam_lo, self._cam_hi]))
        sets = [s[np.isfinite(s).all(axis=1)] for s in sets]
        if not any(s.size for s in sets) and map_xyz is not None:
            # nothing known about where the robot has been: fall back to the points
            sets = [np.asarray(map_xyz, float).reshape(-1, 3)[:, :2]]
            sets = [s[np.isfinite(s).all(axis=1)] for s in sets]
        x0, y0, x1, y1 = _bounds_from_data(sets, boxes, self.reach_m)
        if keep_in is not None:
            x0, y0 = max(x0, keep_in[0]), max(y0, keep_in[1])
            x1, y1 = min(x1, keep_in[2]), min(y1, keep_in[3])
        # snap outwards to the chunk lattice of the builder's extent, then clip to the extent
        ex0, ey0, ex1, ey1 = self.extent
        c = self.chunk_m
        x0 = ex0 + np.floor((x0 - ex0) / c) * c
        y0 = ey0 + np.floor((y0 - ey0) / c) * c
        x1 = ex0 + np.ceil((x1 - ex0) / c) * c
        y1 = ey0 + np.ceil((y1 - ey0) / c) * c
        return (
            float(max(x0, ex0)),
            float(max(y0, ey0)),
            float(min(x1, ex1)),
            float(min(y1, ey1)),
        )


def _update_costs(
    last: OccupancyGrid, occ: np.ndarray, changed: np.ndarray, p: GridParams
) -> OccupancyGrid:
    """``last`` with a new occupancy, distances and costs recomputed only near changed cells.

    Distances are capped at ``cap`` cells, so a change cannot affect cells more than ``cap``
    away: the field is recomputed on the changed cells' bounding box grown by ``cap`` (from
    occupancy grown by ``2 cap``) and pasted in.
    """
    res, radius = last.resolution_m, last.robot_radius_m
    cap = int(np.ceil(max(p.clearance_cap_m, radius + p.inflation_m) / res)) + 1
    rows = np.nonzero(changed.any(axis=1))[0]
    cols = np.nonzero(changed.any(axis=0))[0]
    h, w = occ.shape
    # output window (cells whose distance may change) and input window (what they can see)
    oi0, oi1 = max(rows[0] - cap, 0), min(rows[-1] + cap + 1, h)
    oj0, oj1 = max(cols[0] - cap, 0), min(cols[-1] + cap + 1, w)
    ii0, ii1 = max(oi0 - cap, 0), min(oi1 + cap, h)
    ij0, ij1 = max(oj0 - cap, 0), min(oj1 + cap, w)
    occupied = occ[ii0:ii1, ij0:ij1] == OCCUPIED
    if occupied.any():
        dist = capped_distance_cells(occupied, cap)
    else:
        dist = np.full(occupied.shape, np.float32(cap))
    clear_win = np.maximum(dist * np.float32(res) - np.float32(0.5 * res), np.float32(0.0))
    clearance = last.clearance_m.copy() if last.clearance_m is not None else None
    assert clearance is not None
    clearance[oi0:oi1, oj0:oj1] = clear_win[oi0 - ii0 : oi1 - ii0, oj0 - ij0 : oj1 - ij0]
    cost = last.cost.copy()
    cost[oi0:oi1, oj0:oj1] = _cost_layer(
        clearance[oi0:oi1, oj0:oj1], occ[oi0:oi1, oj0:oj1], p, radius
    )
    return OccupancyGrid(last.origin_xy, res, occ, cost, clearance, radius)
