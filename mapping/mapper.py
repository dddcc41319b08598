"""ColumnMapper: label votes -> instances -> boxes -> parametric map, incrementally per frame.

The work per frame is the vote update, O(observed points): the semantic labels' votes and those
of the geometric cue (``mapping.geometry_cue``, re-evaluated on the whole map every
``geometry.every_frames`` frames). The rest runs in a *refresh*, at a
bounded rate: once at least ``refresh_min_new_points`` column points appeared or disappeared and
``refresh_min_interval`` frames passed (or ``refresh_max_interval`` frames with any change). A
refresh does not re-cluster everything:

- column points already in an instance stay there;
- new column points within ``attach_margin_m`` (the OPTICS reachability) of a mapped column's
  footprint join that column;
- only the remaining points (and those of instances not yet accepted as columns) are clustered;
- a box is refitted only for instances whose point count changed by ``refit_growth``.

Every ``full_recluster_every``-th refresh clusters all column points again and carries the ids
over by point overlap, which repairs merges, splits and SLAM corrections.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mapping.boxes import BoxParams, fit_box
from mapping.geometry_cue import GeometryCue, GeometryCueParams
from mapping.goals import FaceGoal, face_goals
from mapping.instances import InstanceParams, InstanceTracker, cluster_points
from mapping.parametric_map import ColumnEntry, MapParams, ParametricMap
from mapping.votes import LabelVotes, VoteParams


@dataclass(frozen=True)
class MappingParams:
    """Everything the column mapper can be tuned with."""

    votes: VoteParams = field(default_factory=VoteParams)
    instances: InstanceParams = field(default_factory=InstanceParams)
    box: BoxParams = field(default_factory=BoxParams)
    map: MapParams = field(default_factory=MapParams)
    geometry: GeometryCueParams = field(default_factory=GeometryCueParams)
    """The depth-only column cue that votes beside the labels (``mapping.geometry_cue``)."""
    refresh_min_new_points: int = 20
    """Column points gained or lost since the last refresh that call for a new one."""
    refresh_min_interval: int = 10
    """Frames between two refreshes at least."""
    refresh_max_interval: int = 30
    """A refresh happens after this many frames whenever anything changed."""
    full_recluster_every: int = 10
    """Every n-th refresh clusters all column points again."""
    attach_margin_m: float = 0.25
    """New column points this close to a column's footprint (and height span) join it."""
    refit_growth: float = 1.25
    """An instance is refitted when its point count grew or shrank by this factor."""
    min_new_cluster_points: int = 30
    """Unassigned column points needed before they are clustered."""
    drop_after_refreshes: int = 3
    """A column left without points (all culled) for this many refreshes is dropped, unless a
    face of it was already inspected."""
    goal_clearance_m: float = 0.15
    """Goals inside another column's footprint grown by this (robot radius + margin) move out."""


class ColumnMapper:
    """The facade the mission uses (see docs/interfaces.md, mapping)."""

    def __init__(self, params: MappingParams | None = None) -> None:
        self.params = params or MappingParams()
        self.votes = LabelVotes(self.params.votes)
        self.geometry = GeometryCue(self.params.geometry)
        self.tracker = InstanceTracker(self.params.instances)
        self.map = ParametricMap(self.params.map)
        self._map_ids = np.zeros(0, dtype=np.int64)
        self._map_xyz = np.zeros((0, 3))
        self._pending = 0
        self._since_refresh = 0
        self._n_refresh = 0
        self._next_id = 1
        self._fit_n: dict[int, int] = {}
        self._missing: dict[int, int] = {}
        self._ids = np.zeros(0, dtype=np.int64)
        self._col_xyz = np.zeros((0, 3))
        self._col_inst = np.zeros(0, dtype=np.int64)
        self._queue: list[int] = []
        self._absorbed: dict[int, int] = {}
        """Point id -> the column its points went to when their own column was merged into it
        as a duplicate: a later clustering that splits them out again hands them straight back
        instead of finding the same duplicate and merging it again at every full re-clustering."""

    # -- per frame ---------------------------------------------------------------------------

    def update(
        self,
        observed_ids: np.ndarray,
        observed_labels: np.ndarray,
        map_ids: np.ndarray,
        map_xyz: np.ndarray,
        culled_ids: np.ndarray | None = None,
        viewpoint_xy: np.ndarray | None = None,
    ) -> bool:
        """One frame: votes of the observed points, and a refresh when due.

        ``observed_ids`` (N,) and ``observed_labels`` (N,): the map points seen in this frame and
        the label at their pixels; ``map_ids`` (M,), ``map_xyz`` (M, 3): the whole SLAM map (kept
        by reference, not copied); ``culled_ids``: points SLAM removed; ``viewpoint_xy`` (2,): the
        camera position in the map frame (it tells which side of a lone face a column lies on).
        True when the column set or a box changed.
        """
        if culled_ids is not None and len(culled_ids):
            self._pending += len(self.votes.remove(culled_ids))
            if self._absorbed:
                for pid in np.asarray(culled_ids).reshape(-1).tolist():
                    self._absorbed.pop(int(pid), None)
        gained, lost = self.votes.update(observed_ids, observed_labels, viewpoint_xy)
        self._pending += len(gained) + len(lost)
        self._map_ids = np.asarray(map_ids, dtype=np.int64).reshape(-1)
        self._map_xyz = np.asarray(map_xyz, dtype=float).reshape(-1, 3)
        g = self.params.geometry
        if g.enabled:  # the geometric cue votes beside the labels
            self.geometry.update(self._map_ids, self._map_xyz)
            gained, lost = self.votes.add_column_votes(
                self.geometry.select(observed_ids), g.weight, viewpoint_xy
            )
            self._pending += len(gained) + len(lost)
        self._since_refresh += 1
        p = self.params
        due = (
            self._pending >= p.refresh_min_new_points
            and self._since_refresh >= p.refresh_min_interval
        ) or (self._pending > 0 and self._since_refresh >= p.refresh_max_interval)
        if due:  # at most one heavy step per frame: a refresh, or one queued box fit
            return self.refresh(full=(self._n_refresh + 1) % p.full_recluster_every == 0)
        if self._queue:
            return self._fit_one(self._queue.pop(0))
        return False

    def flush(self) -> bool:
        """A full refresh and every queued fit now (end of a survey, tests)."""
        changed = self.refresh(full=True)
        while self._queue:
            changed = self._fit_one(self._queue.pop(0)) or changed
        return changed

    def refresh(self, full: bool = False) -> bool:
        """Assign the column points to instances and queue the boxes to refit.

        True when the map changed (columns left without points dropped).
        """
        p = self.params
        self._n_refresh += 1
        self._since_refresh = 0
        self._pending = 0
        ids = self.votes.column_ids()
        xyz, found = self._lookup(ids)
        ids, xyz = ids[found], xyz[found]
        inst = np.full(len(ids), -1, dtype=np.int64) if full else self.tracker.instance_of(ids)
        mapped = {e.id for e in self.map.columns()}
        if not full:
            # Provisional instances (not columns yet) are clustered again with the new points.
            inst[~np.isin(inst, list(mapped))] = -1
            self._attach(xyz, inst)
        free = inst < 0
        if free.sum() >= p.min_new_cluster_points or (full and free.any()):
            labels = cluster_points(xyz[free], p.instances)
            matches = self.tracker.match(ids[free], labels)
            sub = inst[free]
            for lab in range(int(labels.max()) + 1 if len(labels) else 0):
                sel = labels == lab
                cid = matches.get(lab)
                if cid is None:
                    cid = self._absorbed_into(ids[free][sel], mapped)
                if cid is None:
                    cid = self._near_column(xyz[free][sel], mapped)
                if cid is None:
                    cid = self._next_id
                    self._next_id += 1
                sub[sel] = cid
            inst[free] = sub
        self._ids, self._col_xyz, self._col_inst = ids, xyz, inst
        self.tracker.commit(ids, inst)
        self._queue_refits(force=full)
        return self._drop_empty()

    # -- queries -----------------------------------------------------------------------------

    # -- queries -----------------------------------------------------------------------------

    def columns(self) -> list[ColumnEntry]:
        return self.map.columns()

    def column_point_xyz(self) -> np.ndarray:
        """(N, 3) the column points at the last refresh (map frame)."""
        return self._col_xyz

    def column_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) column points and (N,) their instance ids (-1: none) at the last refresh."""
        return self._col_xyz, self._col_inst

    def mark_face_done(self, column_id: int, face: int) -> None:
        self.map.mark_face_done(column_id, face)

    def unmark_face_done(self, column_id: int, face: int) -> None:
        self.map.unmark_face_done(column_id, face)

    def face_goals(
        self,
        column_id: int,
        standoff_m: float,
        occupied: Callable[[np.ndarray], bool] | None = None,
    ) -> list[FaceGoal]:
        entry = self.map.get(column_id)
        others = [e.box for e in self.map.columns() if e.id != column_id]
        return face_goals(
            column_id,
            entry.box,
            standoff_m,
            occupied=occupied,
            other_boxes=others,
            clearance_m=self.params.goal_clearance_m,
        )

    def to_json(self) -> dict:
        return self.map.to_json()

    # -- internals ---------------------------------------------------------------------------

    def _lookup(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """xyz of ``ids`` in the last map given, and which of them the map holds."""
        m = self._map_ids
        if len(m) == 0 or len(ids) == 0:
            return np.zeros((len(ids), 3)), np.zeros(len(ids), dtype=bool)
        if np.all(m[1:] > m[:-1]):
            order = None
            srt = m
        else:
            order = np.argsort(m, kind="stable")
            srt = m[order]
        slot = np.minimum(np.searchsorted(srt, ids), len(srt) - 1)
        found = srt[slot] == ids
        rows = slot if order is None else order[slot]
        xyz = self._map_xyz[rows]
        found &= np.all(np.isfinite(xyz), axis=1)
        return xyz, found

    def _attach(self, xyz: np.ndarray, inst: np.ndarray) -> None:
        """Give unassigned points to the nearest mapped column within the attach margin."""
        free = np.flatnonzero(inst < 0)
        if len(free) == 0:
            return
        margin = self.params.attach_margin_m
        best = np.full(len(free), np.inf)
        for e in self.map.columns():
            pts = xyz[free]
            d = e.box.distance_xy(pts[:, :2])
            inside_z = (pts[:, 2] >= e.box.z_min - margin) & (pts[:, 2] <= e.box.z_max + margin)
            ok = (d <= margin) & inside_z & (d < best)
            inst[free[ok]] = e.id
            best[ok] = d[ok]

    def _near_column(self, pts: np.ndarray, mapped: set[int]) -> int | None:
        """A mapped column most of a new cluster's points lie next to, if any."""
        margin = self.params.attach_margin_m
        best, best_share = None, 0.5
        for e in self.map.columns():
            if e.id not in mapped:
                continue
            share = float(np.mean(e.box.distance_xy(pts[:, :2]) <= margin))
            if share > best_share:
                best, best_share = e.id, share
        return best

    def _absorbed_into(self, point_ids: np.ndarray, mapped: set[int]) -> int | None:
        """The mapped column most of a new cluster's points were merged into before, if any."""
        if not self._absorbed:
            return None
        into = [self._absorbed.get(int(i), -1) for i in point_ids]
        vals, counts = np.unique(np.asarray(into), return_counts=True)
        k = int(np.argmax(counts))
        best = int(vals[k])
        if best in mapped and counts[k] > 0.5 * len(point_ids):
            return best
        return None

    def _queue_refits(self, force: bool) -> None:
        """Queue instances whose point count changed by ``refit_growth`` (all when ``force``);
        instances that are not columns yet go first."""
        present, counts = np.unique(self._col_inst[self._col_inst >= 0], return_counts=True)
        g = self.params.refit_growth
        for cid, n in zip(present.tolist(), counts.tolist()):
            last = self._fit_n.get(cid)
            if not force and last is not None and last / g <= n <= last * g:
                continue
            if cid in self._queue:
                continue
            if cid in self.map:
                self._queue.append(cid)
            else:
                self._queue.insert(0, cid)

    def _fit_one(self, cid: int) -> bool:
        """Fit instance ``cid`` to its points of the last refresh and offer the box to the map."""
        rows = np.flatnonzero(self._col_inst == cid)
        self._fit_n[cid] = len(rows)
        views = self.votes.mean_viewpoint(self._ids[rows])
        views = views[np.all(np.isfinite(views), axis=1)]
        viewpoint = views.mean(axis=0) if len(views) else None
        box = fit_box(self._col_xyz[rows], self.params.box, viewpoint)
        changed = self.map.offer(cid, box)
        if changed:
            self._merge_duplicates()
        return changed

    def _merge_duplicates(self) -> None:
        merged = False
        for kept, absorbed in self.map.duplicates():
            moved = self._col_inst == absorbed
            for pid in self._ids[moved].tolist():
                self._absorbed[int(pid)] = kept
            for pid, into in self._absorbed.items():
                if into == absorbed:
                    self._absorbed[pid] = kept
            self._col_inst[moved] = kept
            self.map.absorb(kept, absorbed)
            self._fit_n.pop(absorbed, None)
            self._fit_n.pop(kept, None)
            if absorbed in self._queue:
                self._queue.remove(absorbed)
            if kept not in self._queue:
                self._queue.insert(0, kept)
            merged = True
        if merged:
            self.tracker.commit(self._ids, self._col_inst)

    def _drop_empty(self) -> bool:
        present = set(np.unique(self._col_inst[self._col_inst >= 0]).tolist())
        changed = False
        for e in self.map.columns():
            if e.id in present:
                self._missing.pop(e.id, None)
                continue
            self._missing[e.id] = self._missing.get(e.id, 0) + 1
            if self._missing[e.id] >= self.params.drop_after_refreshes and not e.faces_done:
                self.map.remove(e.id, "no points left")
                self._missing.pop(e.id)
                self._fit_n.pop(e.id, None)
                changed = True
        return changed
