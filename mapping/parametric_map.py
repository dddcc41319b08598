"""The parametric column map: one oriented box per column, with the faces already inspected.

A fitted box becomes a column once it passes the plausibility checks (not too small, not too big,
vertical, standing on the floor, enough points); afterwards a refit replaces the stored box when
it differs by more than 10 % in size or 15 degrees in yaw (the paper's rule) or moved its centre,
and also, quietly, whenever it rests on clearly more points than the stored one (otherwise an
early, partial box would never be refined by the later views). A refit is always turned by a
multiple of 90 degrees to the stored yaw first, so face numbers keep naming the same physical
faces and ``faces_done`` survives every update.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

import numpy as np

from core.geometry import wrap_angle
from mapping.boxes import Box


class MapEvent(enum.StrEnum):
    """What happened to a column (``ParametricMap.events``). A ``StrEnum``: the member is its
    value, so timeline text and JSON read as the plain words."""

    ADDED = "added"
    """A plausible box became a column (detail: its point count)."""
    REMOVED = "removed"
    """The column left the map (detail: why, a ``reject_reason`` or the caller's reason)."""
    MERGED = "merged"
    """The column absorbed a duplicate or a satellite (detail: ``absorbed <id>``)."""


@dataclass(frozen=True)
class MapParams:
    """Plausibility and update rules of the parametric map."""

    min_points: int = 60
    """A box fitted to fewer points is not added yet."""
    min_extent_m: float = 0.2
    """Footprints thinner than this are rejected (poles, edges, noise)."""
    max_extent_m: float = 4.0
    """Footprints wider than this are rejected (walls, the slab seen edge-on)."""
    min_height_m: float = 0.5
    """Boxes lower than this are rejected (clutter on the floor)."""
    max_floor_gap_m: float = 0.5
    """A box whose lowest point is higher than this floats (a beam, the deck): rejected."""
    min_side_fraction: float = 0.5
    """Share of points with horizontal normals a vertical column has at least."""
    size_change_frac: float = 0.10
    """A refit whose extents change by more than this share replaces the box (paper: 10 %)."""
    yaw_change_rad: float = float(np.deg2rad(15.0))
    """A refit whose yaw changes by more than this replaces the box (paper: 15 deg)."""
    center_change_m: float = 0.10
    """A refit whose centre moved farther than this replaces the box."""
    refine_growth: float = 1.2
    """A refit resting on this many times the stored box's points replaces it too."""
    merge_gap_m: float = 0.25
    """Two columns whose footprints come closer than this are one column (duplicates)."""
    satellite_gap_m: float = 0.6
    """A thin, sparse column this close to a well-seen one is a copy of it (a satellite)."""
    satellite_share: float = 0.2
    """... sparse: it rests on at most this share of the other column's points ..."""
    satellite_extent_m: float = 0.5
    """... thin: its smaller extent is below this. SLAM drift leaves such slivers: one face of a
    column mapped before the pose drifted by a few decimetres, the column itself mapped after;
    the sliver's face goals would send the robot against the real column, too close to track."""
    remove_after: int = 3
    """Consecutive implausible refits before a column leaves the map: one bad refit (its
    instance briefly joined by stray points, say) must not erase a well-seen column that the
    robot is driving to; the stored box is kept meanwhile."""
    keep_points: int = 400
    """A column whose stored box rests on this many points never leaves for implausible refits:
    occlusion (a person standing in front of it, say) shrinks or splits its instance for a
    while, and a false positive rarely gathers that much support."""


@dataclass(frozen=True, eq=False)
class ColumnEntry:
    """One column of the map."""

    id: int
    box: Box
    n_points: int
    faces_done: frozenset[int] = field(default_factory=frozenset)
    strikes: int = 0
    """Implausible refits in a row (see ``MapParams.remove_after``)."""

    def face_centers(self) -> np.ndarray:
        """(4, 2) face centres on the floor, faces 0: +x 1: +y 2: -x 3: -y."""
        return np.array([self.box.face_center(f) for f in range(4)])

    def face_normals(self) -> np.ndarray:
        """(4, 2) outward unit normals of the faces."""
        return np.array([self.box.face_normal(f) for f in range(4)])


def reject_reason(box: Box, params: MapParams) -> str | None:
    """Why ``box`` cannot be a column, or None if it is plausible."""
    if box.n_points < params.min_points:
        return "too_few_points"
    if min(box.size) < params.min_extent_m:
        return "too_small"
    if max(box.size) > params.max_extent_m:
        return "too_big"
    if box.height < params.min_height_m:
        return "too_low"
    if box.z_min > params.max_floor_gap_m:
        return "floating"
    if box.side_fraction < params.min_side_fraction:
        return "not_vertical"
    return None


def footprint_gap(a: Box, b: Box) -> float:
    """Distance between two footprints (m); 0 when they overlap (separating-axis test)."""
    gap = 0.0
    for box, other in ((a, b), (b, a)):
        local = box.to_local(other.corners_xy())
        half = box.size / 2.0
        for axis in (0, 1):
            lo, hi = local[:, axis].min(), local[:, axis].max()
            gap = max(gap, lo - half[axis], -half[axis] - hi)
    return float(gap)


def significant_change(old: Box, new: Box, params: MapParams) -> bool:
    """The paper's update rule (size or yaw), plus a centre shift or a change of shape (box or
    round); ``new`` aligned to ``old``."""
    if new.shape != old.shape:
        return True
    size_frac = np.max(np.abs(new.size - old.size) / np.maximum(old.size, 1e-6))
    dyaw = abs(float(wrap_angle(new.yaw_rad - old.yaw_rad)))
    shift = float(np.linalg.norm(new.center_xy - old.center_xy))
    return bool(
        size_frac > params.size_change_frac
        or dyaw > params.yaw_change_rad
        or shift > params.center_change_m
    )


class ParametricMap:
    """Columns by id; ids are given by the caller (the instance ids) and never reused."""

    def __init__(self, params: MapParams | None = None) -> None:
        self.params = params or MapParams()
        self._entries: dict[int, ColumnEntry] = {}
        self.events: list[tuple[MapEvent, int, str]] = []
        """(event, column id, detail) of every change, oldest first (the last 1000)."""
        self.n_events = 0
        """Events logged since the start (``events`` keeps only the last 1000)."""

    def _log(self, event: MapEvent, column_id: int, detail: str = "") -> None:
        self.events.append((event, column_id, detail))
        self.n_events += 1
        del self.events[:-1000]

    def events_since(self, n_seen: int) -> list[tuple[MapEvent, int, str]]:
        """The events after the first ``n_seen`` (those still kept)."""
        new = self.n_events - int(n_seen)
        return self.events[-new:] if new > 0 else []

    def __contains__(self, column_id: int) -> bool:
        return column_id in self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, column_id: int) -> ColumnEntry:
        if column_id not in self._entries:
            raise KeyError(f"no column {column_id} in the map")
        return self._entries[column_id]

    def columns(self) -> list[ColumnEntry]:
        """All columns, by id."""
        return [self._entries[k] for k in sorted(self._entries)]

    def offer(self, column_id: int, box: Box | None) -> bool:
        """A fresh fit for instance ``column_id``; True when the map changed.

        A new plausible box is added; implausible refits remove the column when
        ``remove_after`` of them in a row find it implausible for a reason other than point count
        (a false positive exposed by more views), unless a face of it was inspected or its box
        rests on ``keep_points``; a plausible refit replaces the stored box by the update rule.
        """
        old = self._entries.get(column_id)
        reason = None if box is None else reject_reason(box, self.params)
        if box is None or reason is not None:
            removable = (
                old is not None
                and reason not in (None, "too_few_points")
                and not old.faces_done
                and old.n_points < self.params.keep_points
            )
            if old is not None and removable:
                if old.strikes + 1 < self.params.remove_after:
                    self._entries[column_id] = replace(old, strikes=old.strikes + 1)
                    return False
                del self._entries[column_id]
                self._log(MapEvent.REMOVED, column_id, str(reason))
                return True
            return False
        if old is not None and old.strikes:
            old = self._entries[column_id] = replace(old, strikes=0)
        if old is None:
            self._entries[column_id] = ColumnEntry(column_id, box, box.n_points)
            self._log(MapEvent.ADDED, column_id, f"{box.n_points} points")
            return True
        aligned = box.aligned_to(old.box.yaw_rad)
        if all(old.box.observed) and not all(aligned.observed):
            # a refit from a partial view (one extent filled by the square assumption) never
            # overwrites a box whose both extents were measured: drifted copies widen the
            # measured one, and the square fill can double a column's size
            return False
        if significant_change(old.box, aligned, self.params) or (
            aligned.n_points >= self.params.refine_growth * old.box.n_points
        ):
            self._entries[column_id] = replace(old, box=aligned, n_points=aligned.n_points)
            return True
        return False

    def remove(self, column_id: int, reason: str = "") -> bool:
        gone = self._entries.pop(column_id, None) is not None
        if gone:
            self._log(MapEvent.REMOVED, column_id, reason)
        return gone

    def duplicates(self) -> list[tuple[int, int]]:
        """(kept, absorbed) pairs of columns closer than ``merge_gap_m``; the older id is kept.

        Also catches a column inside another's footprint (gap 0), and satellites: a thin, sparse
        column within ``satellite_gap_m`` of one with five times its points goes into that one
        (kept even when it is the younger id; see ``MapParams.satellite_gap_m``).
        """
        cols = self.columns()
        pairs = []
        gone: set[int] = set()
        for i, a in enumerate(cols):
            for b in cols[i + 1 :]:
                if a.id in gone or b.id in gone:
                    continue
                gap = footprint_gap(a.box, b.box)
                if gap < self.params.merge_gap_m:
                    pairs.append((a.id, b.id))
                    gone.add(b.id)
                elif gap < self.params.satellite_gap_m:
                    if self._is_satellite(b, a):
                        pairs.append((a.id, b.id))
                        gone.add(b.id)
                    elif self._is_satellite(a, b):
                        pairs.append((b.id, a.id))
                        gone.add(a.id)
        return pairs

    def _is_satellite(self, small: ColumnEntry, big: ColumnEntry) -> bool:
        """``small`` is a thin, sparse copy of ``big`` (the caller checked the gap). A column
        with a face inspected is never one."""
        p = self.params
        return (
            not small.faces_done
            and small.n_points <= p.satellite_share * big.n_points
            and float(np.min(small.box.size)) < p.satellite_extent_m
        )

    def absorb(self, kept: int, absorbed: int) -> None:
        """Drop ``absorbed`` after its points went to ``kept``; faces done by either stay done
        when the two boxes' axes agree (faces mapped through the nearest 90-degree turn)."""
        a, b = self._entries[kept], self._entries.pop(absorbed)
        k = int(np.round(float(wrap_angle(b.box.yaw_rad - a.box.yaw_rad)) / (np.pi / 2))) % 4
        faces = a.faces_done | frozenset((f + k) % 4 for f in b.faces_done)
        self._entries[kept] = replace(a, faces_done=faces)
        self._log(MapEvent.MERGED, kept, f"absorbed {absorbed}")

    def mark_face_done(self, column_id: int, face: int) -> None:
        if face not in (0, 1, 2, 3):
            raise ValueError(f"face {face} is not one of 0, 1, 2, 3")
        e = self.get(column_id)
        self._entries[column_id] = replace(e, faces_done=e.faces_done | {face})

    def unmark_face_done(self, column_id: int, face: int) -> None:
        """Open a done face again (its images were taken from a goal the map has moved since)."""
        e = self.get(column_id)
        self._entries[column_id] = replace(e, faces_done=e.faces_done - {face})

    def to_json(self) -> dict:
        """The ``map.json`` contract: map frame, metres, radians."""
        return {
            "columns": [
                {
                    "id": e.id,
                    "center": [round(float(v), 4) for v in e.box.center_xy],
                    "size": [round(float(v), 4) for v in e.box.size],
                    "yaw": round(float(e.box.yaw_rad), 5),
                    "shape": e.box.shape,
                    "height": round(float(e.box.height), 4),
                    "n_points": int(e.n_points),
                    "faces_done": sorted(e.faces_done),
                }
                for e in self.columns()
            ]
        }
