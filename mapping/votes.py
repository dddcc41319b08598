"""Segmentation votes on SLAM map points: which points belong to a column.

Each frame, every map point SLAM observed gets one vote, the label the segmenter gave its pixel.
A point is a *column point* once it has at least ``min_observations`` labelled observations and at
least ``min_column_ratio`` of them say column (and at least ``min_column_votes``).

The paper prints t = 6 observations and t_cl = 10 column votes; a point cannot have more column
votes than observations, so the pair cannot be read as two counts on the same tally. Here the six
observations are kept as the minimum evidence and the column threshold becomes a ratio: 0.6 of
the votes (at least 4 of the first 6), which tolerates a segmenter that is right about 90 % of
the time on column pixels (paper, Table 3) while rejecting points on the slab or beam edges that
are labelled column only now and then. Unlabelled (id 0) pixels are not votes.

The geometric cue (``mapping.geometry_cue``) votes beside the labels: ``add_column_votes`` gives
the points it names ``weight`` column votes per frame, so a column is voted in where the segmenter
labels it wrongly or not at all.

The table is indexed directly by point id (SLAM ids are a counter), so a frame costs
O(observed points) whatever the size of the map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels import NUM_CLASSES, Label

MAX_POINT_ID = 1 << 28
"""Point ids must lie in [0, MAX_POINT_ID): the table is indexed by id."""


@dataclass(frozen=True)
class VoteParams:
    """Thresholds of the column vote."""

    min_observations: int = 6
    """Labelled observations a point needs before it can be a column point (paper: t = 6)."""
    min_column_ratio: float = 0.6
    """Share of its votes that must say column."""
    min_column_votes: int = 4
    """Column votes a point needs at least (a floor under the ratio)."""
    column_label: int = int(Label.COLUMN)
    """The label id counted as column."""


class LabelVotes:
    """Per map-point id: labelled observations, column votes, mean viewpoint."""

    def __init__(self, params: VoteParams | None = None) -> None:
        self.params = params or VoteParams()
        self._n_obs = np.zeros(0, dtype=np.int32)
        self._n_col = np.zeros(0, dtype=np.int32)
        self._view_sum = np.zeros((0, 2))
        self._n_view = np.zeros(0, dtype=np.int32)
        self._n_label = np.zeros((0, NUM_CLASSES), dtype=np.uint16)
        """Votes per label id (saturating at 65535): the point's label in the map exports."""

    def __len__(self) -> int:
        """Points with at least one vote."""
        return int(np.count_nonzero(self._n_obs))

    def update(
        self, ids: np.ndarray, labels: np.ndarray, viewpoint_xy: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Add one frame's votes; return (ids that became column points, ids that stopped being).

        ``ids`` (N,) int map-point ids observed in the frame, ``labels`` (N,) their pixels' labels.
        A point observed twice in one frame votes once (its first occurrence). ``viewpoint_xy``
        (2,), the camera position, is averaged per point: a surface point is only seen from the
        outside, which tells the side of a lone face.
        """
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        labels = np.asarray(labels).reshape(-1)
        if len(ids) != len(labels):
            raise ValueError(f"votes: {len(ids)} ids but {len(labels)} labels")
        keep = labels != Label.UNLABELED
        ids, labels = ids[keep], labels[keep]
        empty = np.zeros(0, dtype=np.int64)
        if len(ids) == 0:
            return empty, empty
        if ids.min() < 0 or ids.max() >= MAX_POINT_ID:
            raise ValueError(f"votes: point ids must lie in [0, {MAX_POINT_ID}), got {ids.min()}")
        ids, first = np.unique(ids, return_index=True)
        is_col = labels[first] == self.params.column_label
        self._grow(int(ids[-1]) + 1)
        before = self._is_column(ids)
        self._n_obs[ids] += 1
        self._n_col[ids] += is_col.astype(np.int32)
        lab = labels[first].astype(np.int64)
        ok = (lab >= 0) & (lab < NUM_CLASSES)
        rows, cols = ids[ok], lab[ok]
        self._n_label[rows, cols] = np.minimum(
            self._n_label[rows, cols].astype(np.int32) + 1, 65535
        )
        if viewpoint_xy is not None:
            self._view_sum[ids] += np.asarray(viewpoint_xy, dtype=float).reshape(1, 2)
            self._n_view[ids] += 1
        after = self._is_column(ids)
        return ids[after & ~before], ids[before & ~after]

    def add_column_votes(
        self, ids: np.ndarray, weight: int, viewpoint_xy: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Add ``weight`` column votes (each also a labelled observation) to each of ``ids``
        (a point listed twice counts once): the geometric cue's vote beside the semantic one
        (``mapping.geometry_cue``). The per-label counts (the exports' label) are not touched;
        the viewpoint is averaged in as in ``update`` (one more sample of the same camera
        position moves no mean outside the cameras' positions). Returns (ids that became column points, ids that stopped being)."""
        ids = np.unique(np.asarray(ids, dtype=np.int64).reshape(-1))
        empty = np.zeros(0, dtype=np.int64)
        if len(ids) == 0 or weight <= 0:
            return empty, empty
        if ids[0] < 0 or ids[-1] >= MAX_POINT_ID:
            raise ValueError(f"votes: point ids must lie in [0, {MAX_POINT_ID}), got {ids[0]}")
        self._grow(int(ids[-1]) + 1)
        before = self._is_column(ids)
        self._n_obs[ids] += int(weight)
        self._n_col[ids] += int(weight)
        if viewpoint_xy is not None:
            self._view_sum[ids] += np.asarray(viewpoint_xy, dtype=float).reshape(1, 2)
            self._n_view[ids] += 1
        after = self._is_column(ids)
        return ids[after & ~before], ids[before & ~after]

    def remove(self, ids: np.ndarray) -> np.ndarray:
        """Forget culled points; return those of them that were column points."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        ids = np.unique(ids[(ids >= 0) & (ids < len(self._n_obs))])
        was_col = ids[self._is_column(ids)]
        self._n_obs[ids] = 0
        self._n_col[ids] = 0
        self._view_sum[ids] = 0.0
        self._n_view[ids] = 0
        self._n_label[ids] = 0
        return was_col

    def column_ids(self) -> np.ndarray:
        """(C,) sorted ids of the current column points."""
        return np.flatnonzero(self._is_column(np.arange(len(self._n_obs))))

    def counts(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(observations, column votes) of the given ids (0 for unknown ids)."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        known = (ids >= 0) & (ids < len(self._n_obs))
        n_obs = np.zeros(len(ids), dtype=np.int32)
        n_col = np.zeros(len(ids), dtype=np.int32)
        n_obs[known], n_col[known] = self._n_obs[ids[known]], self._n_col[ids[known]]
        return n_obs, n_col

    def mean_viewpoint(self, ids: np.ndarray) -> np.ndarray:
        """(N, 2) mean camera position from which each point was seen (NaN where unknown)."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        out = np.full((len(ids), 2), np.nan)
        known = (ids >= 0) & (ids < len(self._n_obs))
        known[known] &= self._n_view[ids[known]] > 0
        k = ids[known]
        out[known] = self._view_sum[k] / self._n_view[k, None]
        return out

    def majority_labels(self, ids: np.ndarray) -> np.ndarray:
        """(N,) uint8 the label most of each point's votes gave (a tie: the lower id; 0 for a
        point without votes or an unknown id)."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        out = np.zeros(len(ids), dtype=np.uint8)
        known = (ids >= 0) & (ids < len(self._n_obs))
        rows = self._n_label[ids[known]]
        best = np.argmax(rows, axis=1).astype(np.uint8)
        out[known] = np.where(rows.max(axis=1) > 0, best, 0)
        return out

    def _is_column(self, ids: np.ndarray) -> np.ndarray:
        p = self.params
        n_obs, n_col = self._n_obs[ids], self._n_col[ids]
        return (
            (n_obs >= p.min_observations)
            & (n_col >= p.min_column_votes)
            & (n_col >= p.min_column_ratio * n_obs)
        )

    def _grow(self, size: int) -> None:
        if size <= len(self._n_obs):
            return
        cap = max(size, 2 * len(self._n_obs), 1024)
        extra = cap - len(self._n_obs)
        self._n_obs = np.concatenate([self._n_obs, np.zeros(extra, np.int32)])
        self._n_col = np.concatenate([self._n_col, np.zeros(extra, np.int32)])
        self._view_sum = np.concatenate([self._view_sum, np.zeros((extra, 2))])
        self._n_view = np.concatenate([self._n_view, np.zeros(extra, np.int32)])
        self._n_label = np.concatenate([self._n_label, np.zeros((extra, NUM_CLASSES), np.uint16)])
