"""Column evidence from geometry alone: vertical structure that rises from the floor.

The semantic labels say *what* a pixel shows; where the segmenter is wrong (a real camera it never
saw, a colour it was not trained on) or switched off, no column point would ever be voted in. The
map points themselves still show a column's shape: a narrow vertical surface that stands on the
floor and rises towards the deck. This cue finds such structure in the map points (the dense depth
voxels and the SLAM points, map frame, floor at z = 0) and hands their ids to the label votes,
where each frame a point it names gets ``weight`` column votes beside its semantic one.

The rule, on an XY grid of ``cell_m`` cells:

1. A cell is *tall* when its occupied heights (``cell_m`` bins in z) form one run that starts
   within ``floor_band_m`` of the floor and reaches ``min_height_m`` or higher, with no empty
   stretch longer than ``max_gap_m`` on the way (so floor clutter below and the deck above, with
   nothing seen between them, are not a column).
2. Cells with points between ``floor_band_m`` and ``min_height_m`` (*structure*) are joined
   8-connected into blobs. A tall cell counts only when its blob is at most ``max_extent_m`` long
   on either axis and at least ``min_cells`` of its cells are tall: walls, embankments and
   abutments are longer than a column, and stay one long blob even where parts of them were seen
   to their full height only here and there. A column that touches a wall is not found by this
   cue (the semantic votes still can).

Points below ``min_z_m`` are the floor and take no part. Every map point in a counted tall cell,
from ``min_z_m`` up to the top of the cell's run plus ``max_gap_m``, is geometric column evidence;
so is every point of the other structure cells of a counted blob, up to the highest run top of
its tall cells plus ``max_gap_m``. A level camera low on the robot sees a face to ``min_height_m``
only from afar (at 0.2 m with a 47-degree vertical view, from about 3 m): the faces it was only
ever near show their lower part alone, and without their cells the column's points are the few
stretches once seen from afar, a box fitted to them a fraction of the column, off centre. The
blob has already shown itself a column by its tall cells, so all of its structure is the
column's. The cue is evaluated on the whole map at a bounded rate (``every_frames``); per frame
only a sorted-id lookup is done.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class GeometryCueParams:
    """The geometric column rule and its vote."""

    enabled: bool = True
    """Whether the cue votes at all (the semantic labels alone when off)."""
    weight: int = 2
    """Column votes (and labelled observations) a point the cue names gets per frame it is seen:
    2 outvotes one wrong semantic label (2 of 3 >= the 0.6 column ratio)."""
    cell_m: float = 0.1
    """Side of the XY grid cells and of the height bins, metres."""
    min_z_m: float = 0.1
    """Points lower than this are the floor itself: they shape no run and are no evidence
    (the dense voxels start at the same height), metres."""
    floor_band_m: float = 0.3
    """A tall cell's lowest point lies below this height (the floor is z = 0), metres."""
    min_height_m: float = 1.5
    """A tall cell's run of points reaches at least this height, metres."""
    max_gap_m: float = 0.5
    """Longest empty stretch inside a run (sparse depth samples, a face seen at a slant), metres."""
    max_extent_m: float = 3.0
    """Longest side of a blob of structure that can still be a column; longer is a wall, metres."""
    min_cells: int = 3
    """Tall cells a blob needs (one tall cell is a post or noise, not a column face)."""
    every_frames: int = 10
    """The cue is recomputed on the whole map every this many frames."""

    def __post_init__(self) -> None:
        if self.weight < 1:
            raise ValueError(f"geometry.weight {self.weight}: must be >= 1")
        for name in ("cell_m", "min_height_m", "max_extent_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"geometry.{name} {getattr(self, name)}: must be > 0")
        if not self.min_z_m < self.floor_band_m < self.min_height_m:
            raise ValueError(
                f"geometry.floor_band_m {self.floor_band_m}: must lie in (min_z_m, min_height_m)"
            )
        if self.max_gap_m < 0:
            raise ValueError(f"geometry.max_gap_m {self.max_gap_m}: must be >= 0")
        if self.min_cells < 1 or self.every_frames < 1:
            raise ValueError("geometry.min_cells and geometry.every_frames: must be >= 1")


MAX_GRID_CELLS = 4_000_000
"""Largest XY grid the cue builds over the points (400 x 400 m at 10 cm); beyond it the points
outside the bulk are left out (a far stray point would otherwise size the grid)."""


def column_evidence(xyz: np.ndarray, params: GeometryCueParams | None = None) -> np.ndarray:
    """(N,) bool: which of the points ``xyz`` (N, 3), map frame, metres, are geometric column
    evidence by the rule in the module docstring. Non-finite points are never evidence."""
    p = params or GeometryCueParams()
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    out = np.zeros(len(xyz), dtype=bool)
    ok = np.all(np.isfinite(xyz), axis=1) & (xyz[:, 2] >= p.min_z_m)
    rows = np.flatnonzero(ok)
    if len(rows) == 0:
        return out
    pts = xyz[rows]
    c = p.cell_m
    extent = (pts[:, :2].max(axis=0) - pts[:, :2].min(axis=0)) / c + 1
    if float(np.prod(extent)) > MAX_GRID_CELLS:
        # the grid spans the points' extent: a few stray points far out (a depth outlier, a
        # bad pose) would make it huge and every frame slow. Cells beyond the bulk (0.5-99.5th
        # percentiles, widened by a blob's largest extent) cannot make a column's tall blob
        # with the bulk, and so few points alone are too few for one: leave them out.
        lo_q, hi_q = np.percentile(pts[:, :2], [0.5, 99.5], axis=0)
        pad = p.max_extent_m + 2 * c
        near = np.all((pts[:, :2] >= lo_q - pad) & (pts[:, :2] <= hi_q + pad), axis=1)
        if not near.all():
            rows, pts = rows[near], pts[near]
    ij = np.floor(pts[:, :2] / c).astype(np.int64)
    lo = ij.min(axis=0)
    ij -= lo
    shape = tuple(int(v) + 1 for v in ij.max(axis=0))
    cell = ij[:, 0] * shape[1] + ij[:, 1]
    kz = np.floor(pts[:, 2] / c).astype(np.int64)

    # 1. the run of occupied height bins from the floor up, per cell
    keys = np.unique(cell * (kz.max() + 1) + kz)
    k_cell, k_z = np.divmod(keys, kz.max() + 1)
    new_cell = np.r_[True, k_cell[1:] != k_cell[:-1]]
    max_step = int(np.floor(p.max_gap_m / c + 1e-9)) + 1
    broken = ~new_cell & (np.r_[0, np.diff(k_z)] > max_step)
    # a bin belongs to its cell's first run while no break came before it in that cell
    seg_start = np.maximum.accumulate(np.where(new_cell, np.arange(len(keys)), 0))
    n_breaks = np.cumsum(broken)
    in_first = n_breaks == n_breaks[seg_start]
    first_z = k_z[seg_start]
    top = np.full(shape[0] * shape[1], -1, dtype=np.int64)
    starts_low = first_z * c < p.floor_band_m
    sel = in_first & starts_low
    np.maximum.at(top, k_cell[sel], k_z[sel])
    top_m = (top + 1) * c  # the top of the highest bin in the run
    tall = (top >= 0) & (top_m >= p.min_height_m)

    # 2. blobs of structure; short blobs with enough tall cells keep theirs
    mid = (pts[:, 2] >= p.floor_band_m) & (pts[:, 2] < p.min_height_m)
    structure = np.zeros(shape[0] * shape[1], dtype=bool)
    structure[cell[mid]] = True
    structure |= tall
    blobs, n_blobs = ndimage.label(structure.reshape(shape), structure=np.ones((3, 3)))
    if n_blobs == 0:
        return out
    blob = blobs.ravel()
    nz = np.flatnonzero(blob)  # the spans over structure cells only, not the whole grid
    bi, bj = np.divmod(nz, shape[1])
    lab = blob[nz] - 1
    span_i = np.zeros(n_blobs, dtype=np.int64)
    span_j = np.zeros(n_blobs, dtype=np.int64)
    for span, coord in ((span_i, bi), (span_j, bj)):
        hi = np.full(n_blobs, np.iinfo(np.int64).min)
        low = np.full(n_blobs, np.iinfo(np.int64).max)
        np.maximum.at(hi, lab, coord)
        np.minimum.at(low, lab, coord)
        span[:] = hi - low + 1
    n_tall = np.bincount(blob[tall], minlength=n_blobs + 1)[1:]
    good = (np.maximum(span_i, span_j) * c <= p.max_extent_m + 1e-9) & (n_tall >= p.min_cells)
    keep_cell = (blob > 0) & np.r_[False, good][blob]

    # every point of a kept cell up to the top of its run, a tall cell's own, else the highest
    # of its blob's tall cells (a little above, for the gap)
    blob_top = np.zeros(n_blobs + 1)
    np.maximum.at(blob_top, blob[tall], top_m[tall])
    ceiling = np.where(tall, top_m, blob_top[blob])
    hit = keep_cell[cell] & (pts[:, 2] <= ceiling[cell] + p.max_gap_m)
    out[rows[hit]] = True
    return out


class GeometryCue:
    """The cue's latest answer on the map, as sorted point ids, and the per-frame lookup."""

    def __init__(self, params: GeometryCueParams | None = None) -> None:
        self.params = params or GeometryCueParams()
        self._ids = np.zeros(0, dtype=np.int64)
        self._frames = 0

    def __len__(self) -> int:
        """Map points the cue named at its last evaluation."""
        return len(self._ids)

    def update(self, map_ids: np.ndarray, map_xyz: np.ndarray, force: bool = False) -> bool:
        """Count a frame; every ``every_frames``-th (or when ``force``) re-evaluate the cue on the
        whole map (``map_ids`` (M,), ``map_xyz`` (M, 3)). True when it was re-evaluated."""
        self._frames += 1
        if not force and (self._frames - 1) % self.params.every_frames:
            return False
        ids = np.asarray(map_ids, dtype=np.int64).reshape(-1)
        hit = column_evidence(map_xyz, self.params)
        self._ids = np.unique(ids[hit])
        return True

    def ids(self) -> np.ndarray:
        """(C,) sorted ids the cue names."""
        return self._ids

    def select(self, observed_ids: np.ndarray) -> np.ndarray:
        """The observed ids (in their order, repeats kept) that the cue names."""
        obs = np.asarray(observed_ids, dtype=np.int64).reshape(-1)
        if len(self._ids) == 0 or len(obs) == 0:
            return obs[:0]
        slot = np.minimum(np.searchsorted(self._ids, obs), len(self._ids) - 1)
        return obs[self._ids[slot] == obs]
