"""How tall a column's faces are: up to the underside of what the column carries.

A face runs from the floor to the underside of the cap beam or deck on the column. The column's
own labelled points rarely reach that high: a camera 0.2 m above the floor sees the top of a face
only from far away or tilted up, and segmentation calls the top of a column "beam" or "slab"
where the two meet. So the top of the column's points (``Box.z_max``) is a lower bound, and a
plan made from it leaves the top of every face out without saying so.

What the depth camera does see, once it looks up, is the underside of the structure the column
carries where it overhangs the column: a horizontal surface just outside the column's footprint.
``structure_above`` looks for it among the map's points (SLAM points and depth voxels, any
label): in a ring around the footprint (not on the column's own surface, which lies on the
footprint's edge), above the column's points, the lowest height band that holds enough points is
the underside. An underside has open space below it and solid structure above it: a band whose
points mostly have points of the same cell just below them, or well above them, is a wall's
cross-section (a box fitted a little small leaves the column's own surface in the ring; a pier
wall beside it), not the underside, and the next band up is tried. The check above matters
where the wall was seen in two parts: the level perception camera sees a face up to about
1 m from nearby and 1.7 m from its depth range, the lifted inspection camera's tilted views from
about 1.7 m up, and the lower edge of the upper part has nothing below it (viaduct_6's columns
at x = 9 m, their faces planned to 1.72-1.76 m). No such band: the height is not known beyond
the column's points, and callers say so.

The points come from wherever the depth camera looked: in a mission, frames with the camera
tilted up at a face (``behaviors.perception``) are the ones that see the underside; a level
camera 0.2 m above the floor sees it only from farther than its depth range.

Pure numpy; map frame, metres, floor at z = 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FaceHeightParams:
    """Where to look for the underside of the structure on a column."""

    ring_m: float = 0.6
    """How far outside the column's footprint points count (a cap beam overhangs by 0.2-1 m)."""
    surface_band_m: float = 0.1
    """Points closer than this to the footprint's edge are the column's own surface (box fit
    error, depth noise) and never the underside."""
    below_top_m: float = 0.1
    """Points may lie this far below the top of the column's points (the labelled part can reach
    the underside itself)."""
    min_height_m: float = 0.5
    """Nothing lower is a structure the column carries (clutter, the floor)."""
    bin_m: float = 0.05
    """Height bands the points are counted in."""
    min_points: int = 8
    """Points a band needs to be a surface and not noise (depth voxels are 0.1 m): a cap beam's
    underside seen in a tilted view is 50-100 voxels; the few stray voxels of a face's upper
    edge seen from afar (depth bias at the range limit) are not."""
    cell_m: float = 0.1
    """XY cells in which a band's points are checked for points just below them."""
    wall_below_m: float = 0.3
    """How far below a band points in the same cell make it a wall's cross-section."""
    wall_above_gap_m: float = 0.1
    """Points of the band's cell from this far above the band's top ..."""
    wall_above_m: float = 0.4
    """... up to this far make it a wall going on upwards (the face above a gap in what depth
    saw of it). An underside has solid structure above it; the gap keeps a noisy underside's
    upper tail (a few cm) from counting; a beam's side rising from its underside's edge holds
    the cells of that edge only."""
    max_wall_share: float = 0.5
    """A band with more of its points above points of their cell, or more of them below, is a
    wall, not an underside (each side on its own: a cap's underside can have a beam's side
    above some of its cells and a column's face below others)."""
    refine_m: float = 0.1
    """Half-width of the window the height is re-centred in (the median of the points within it,
    ``refine_steps`` times): the lowest well-filled band holds a noisy surface's lower tail, and
    its median alone reads the surface low (depth noise grows with the square of the range)."""
    refine_steps: int = 3


def structure_above(
    center_xy: Sequence[float],
    size_xy: Sequence[float],
    yaw_rad: float,
    column_top_m: float,
    xyz: np.ndarray,
    params: FaceHeightParams | None = None,
) -> float | None:
    """Height (m) of the underside of what sits on the column with footprint ``center_xy``,
    ``size_xy`` (along the box's own axes) and ``yaw_rad``, given the map points ``xyz`` (N, 3):
    the median height of the lowest well-filled height band of the points in a ring around the
    footprint, at or above ``column_top_m - below_top_m``, with open space below it and nothing
    of its cells going on above it (not a wall's cross-section), re-centred on the surface
    (``refine_m``). None when no band holds ``min_points`` points (the camera has not looked up
    there yet)."""
    p = params or FaceHeightParams()
    pts = np.asarray(xyz, dtype=float).reshape(-1, 3)
    if len(pts) == 0:
        return None
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    d = pts[:, :2] - np.asarray(center_xy, dtype=float)[None, :]
    u = np.abs(d[:, 0] * c + d[:, 1] * s) - 0.5 * float(size_xy[0])
    v = np.abs(-d[:, 0] * s + d[:, 1] * c) - 0.5 * float(size_xy[1])
    outside = np.maximum(u, v)  # distance outside the footprint along the nearer axis
    z = pts[:, 2]
    low = max(p.min_height_m, column_top_m - p.below_top_m)
    ring = (outside > p.surface_band_m) & (outside <= p.ring_m)
    keep = ring & (z >= low)
    if np.count_nonzero(keep) < p.min_points:
        return None
    order = np.argsort(z[keep])
    zk = z[keep][order]
    cells_k = np.floor(pts[keep][order, :2] / p.cell_m).astype(np.int64)
    bins = np.floor((zk - low) / p.bin_m).astype(np.int64)
    counts = np.bincount(bins)
    # a surface whose points straddle a bin edge still counts: two neighbouring bins together
    pair = counts + np.concatenate([counts[1:], [0]])
    ring_z = z[ring]
    ring_cells = np.floor(pts[ring, :2] / p.cell_m).astype(np.int64)
    for b in np.flatnonzero(pair >= p.min_points):
        in_band = (bins >= b) & (bins <= b + 1)
        z0 = low + int(b) * p.bin_m
        z_top = z0 + 2 * p.bin_m
        under = (ring_z < z0) & (ring_z >= z0 - p.wall_below_m)
        over = (ring_z >= z_top + p.wall_above_gap_m) & (ring_z <= z_top + p.wall_above_m)
        band_cells = cells_k[in_band]
        wall = max(
            _share_in(band_cells, ring_cells[under]), _share_in(band_cells, ring_cells[over])
        )
        if wall <= p.max_wall_share:
            height = float(np.median(zk[in_band]))
            for _ in range(max(0, p.refine_steps)):
                near = zk[np.abs(zk - height) <= p.refine_m]
                height = float(np.median(near))
            return height
    return None


def _share_in(cells: np.ndarray, others: np.ndarray) -> float:
    """Share of the (N, 2) integer cells ``cells`` that occur among ``others`` (M, 2)."""
    if len(cells) == 0 or len(others) == 0:
        return 0.0
    a = cells[:, 0] * 1_000_003 + cells[:, 1]
    b = others[:, 0] * 1_000_003 + others[:, 1]
    return float(np.mean(np.isin(a, b)))


def face_top(
    center_xy: Sequence[float],
    size_xy: Sequence[float],
    yaw_rad: float,
    column_top_m: float,
    xyz: np.ndarray,
    params: FaceHeightParams | None = None,
) -> tuple[float, str]:
    """The faces' top (m) and where it came from: the underside of the structure above
    (``"structure above"``) when the points show one higher than the column's own points, else
    the top of the column's points (``"column points"``)."""
    above = structure_above(center_xy, size_xy, yaw_rad, column_top_m, xyz, params)
    if above is not None and above > column_top_m:
        return above, "structure above"
    return float(column_top_m), "column points"
