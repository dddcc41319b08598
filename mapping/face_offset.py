"""Where a face seen in an image is centred along it, against the face the map believes in: the
measurement the alignment's lateral correction (``behaviors.align.CorrectLateral``) shifts a
face's goal by; and where a depth image puts the face's plane, its ends and its top
(``measure_face_plane``), which a coverage mission plans a face's views from when the box the map
fitted is off (``behaviors.viewing``). Metres in the map frame.

Pure: numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.camera import backproject
from core.labels import Label
from mapping.goals import face_tangent


def face_lateral_offset(
    frame: Any,
    labels: np.ndarray | None,
    T_map_cam: np.ndarray,
    face_center_xy: np.ndarray,
    normal_xy: np.ndarray,
    face_width_m: float,
    plane_tol_m: float = 0.15,
    min_points: int = 60,
    gap_m: float = 0.1,
    min_z_m: float = 0.1,
) -> float | None:
    """Where the face seen now is centred, along the face (m, map frame), relative to the face
    centre the map believes in: positive along the tangent (-n_y, n_x). Column pixels of the
    frame (every other one) whose depth puts them within ``plane_tol_m`` of the believed face
    plane give the face's extent along it: the contiguous run of them (gaps up to ``gap_m``)
    around the believed centre, so that stray column labels elsewhere on the plane's line (the
    floor at the face's foot) do not stretch it. A frame without labels (None, or every pixel
    ``Label.UNLABELED``: segmentation off) is judged by depth alone: every pixel whose point
    lies at least ``min_z_m`` above the floor (map z = 0) counts, the floor at the face's foot
    being on the plane's line too. An end of the face cut by the image's left or
    right border is placed ``face_width_m`` from the other end, or further when the visible
    part is already wider (the map's width is then an underestimate). None without enough
    column pixels on the plane, with both ends cut, or when the run seen is under half the
    width with both ends in view (not this face)."""
    depth = np.asarray(frame.depth_m, dtype=np.float64)
    h, w = depth.shape
    vv, uu = np.mgrid[0:h:2, 0:w:2]
    d = depth[vv, uu]
    labelled = labels is not None and bool(np.any(labels != int(Label.UNLABELED)))
    ok = d > 0
    if labels is not None and labelled:
        ok &= labels[vv, uu] == int(Label.COLUMN)
    if ok.sum() < min_points:
        return None
    cam = backproject(uu[ok], vv[ok], d[ok], frame.intrinsics)
    pts = cam @ T_map_cam[:3, :3].T + T_map_cam[:3, 3]
    xy = pts[:, :2]
    n = np.asarray(normal_xy, dtype=float)
    tangent = face_tangent(n)
    rel = xy - np.asarray(face_center_xy, dtype=float)
    on_plane = np.abs(rel @ n) <= plane_tol_m
    if not labelled:
        on_plane &= pts[:, 2] >= min_z_m
    if on_plane.sum() < min_points:
        return None
    t = rel[on_plane] @ tangent
    run = _run_around(t, 0.0, gap_m)
    t, u = t[run], uu[ok][on_plane][run]
    if t.size < min_points:
        return None
    border = (u <= 2) | (u >= w - 3)
    lo, hi = np.percentile(t, [1.0, 99.0])
    cut_lo = bool(np.any(border & (t <= lo + 0.05)))
    cut_hi = bool(np.any(border & (t >= hi - 0.05)))
    width = max(float(face_width_m), float(hi - lo))
    if cut_lo and cut_hi:
        return None
    if cut_lo:
        return float(hi - width / 2.0)
    if cut_hi:
        return float(lo + width / 2.0)
    if hi - lo < 0.5 * face_width_m:
        return None
    return float((lo + hi) / 2.0)


def _run_around(t: np.ndarray, t0: float, gap_m: float) -> np.ndarray:
    """(N,) bool: the values of ``t`` in its contiguous run (no empty stretch longer than
    ``gap_m``) that contains ``t0`` — or, when no run does, the most populated run."""
    order = np.sort(t)
    breaks = np.nonzero(np.diff(order) > gap_m)[0]
    starts = np.concatenate([[order[0]], order[breaks + 1]])
    ends = np.concatenate([order[breaks], [order[-1]]])
    inside = np.nonzero((starts <= t0) & (ends >= t0))[0]
    if inside.size:
        k = int(inside[0])
    else:
        counts = [int(np.sum((t >= a) & (t <= b))) for a, b in zip(starts, ends)]
        k = int(np.argmax(counts))
    return (t >= starts[k]) & (t <= ends[k])


CAP_MARGIN_M = 0.1
"""``measure_face_plane`` measures a face's ends on its points at least this far below the top
seen."""


@dataclass(frozen=True)
class FacePlane:
    """A face as one depth image shows it, against the face the map believes in
    (``measure_face_plane``)."""

    offset_m: float
    """Where the face's plane lies along the believed outward normal, from the believed plane
    (positive: farther out, towards a camera in front of it)."""
    seen_m: tuple[float, float] | None
    """The face's extent along it (``face_tangent`` of the normal), from the believed centre:
    its two ends where ``cut`` says they are in view, else the image's border; None when the
    face is seen only above its top's margin (its ends are not measured)."""
    cut: tuple[bool, bool]
    """Whether the lower and the upper end of ``seen_m`` are the image's left or right border
    (the face goes on beyond it) rather than the face's own end."""
    top_m: float
    """Highest point of the plane seen (a lower bound of the face's top where the image's upper
    border cuts the face)."""
    top_cut: bool
    """Whether the face runs to the image's upper border at its top: it goes on above what the
    image shows."""
    n_points: int
    """Sampled pixels on the measured plane."""

    def ends(self, width_m: float) -> tuple[float, float] | None:
        """The face's ends along it, from the believed centre, for a face believed ``width_m``
        wide: each end where it is seen; a cut end where the image shows the face to or the
        believed end, whichever is farther out (the face goes on to at least the border, and
        nothing says the believed end is wrong). None when the ends were not measured."""
        if self.seen_m is None:
            return None
        lo, hi = self.seen_m
        half = 0.5 * float(width_m)
        return (min(lo, -half) if self.cut[0] else lo, max(hi, half) if self.cut[1] else hi)


def measure_face_plane(
    depth_m: np.ndarray,
    K: Any,
    T_map_cam: np.ndarray,
    center_xy: tuple[float, float],
    normal_xy: tuple[float, float],
    width_m: float,
    z1_m: float,
    search_m: float = 0.5,
    plane_tol_m: float = 0.05,
    min_points: int = 150,
    min_z_m: float = 0.1,
    gap_m: float = 0.1,
    stride: int = 4,
) -> FacePlane | None:
    """Measure the vertical face believed at ``center_xy`` (on the floor), outward ``normal_xy``,
    ``width_m`` wide and ``z1_m`` tall in a depth image (intrinsics ``K``, camera pose
    ``T_map_cam``, map frame). The points of the sampled pixels (every ``stride``-th) within
    ``search_m`` of the believed plane, beside the believed face by at most ``search_m`` and
    between ``min_z_m`` (not the floor) and ``z1_m`` (not the cap above; at any height when
    too few are below it: a view above a face believed too low) vote for the plane's
    offset along the normal in 2 cm bins; the fullest pair of bins is the plane (a side face,
    seen at a slant, spreads its points over many bins), refined to the median within
    ``plane_tol_m``. The points on that plane at any height above ``min_z_m`` (the contiguous
    run along the face, gaps up to ``gap_m``, around the believed centre) give its top (cut
    when they reach the image's upper border there); those
    ``CAP_MARGIN_M`` below the top give its extent along it (an end on the image's left or right
    border is cut, not measured: ``FacePlane.ends``). None with fewer than ``min_points`` points on the plane."""
    depth = np.asarray(depth_m, dtype=np.float64)
    h, w = depth.shape
    vv, uu = np.mgrid[stride // 2 : h : stride, stride // 2 : w : stride]
    d = depth[vv, uu]
    ok = d > 0
    if ok.sum() < min_points:
        return None
    T = np.asarray(T_map_cam, dtype=np.float64)
    pts = backproject(uu[ok], vv[ok], d[ok], K) @ T[:3, :3].T + T[:3, 3]
    u_px, v_px = uu[ok], vv[ok]
    n = np.asarray(normal_xy, dtype=float)
    tangent = face_tangent(n)
    rel = pts[:, :2] - np.asarray(center_xy, dtype=float)
    dn, t, z = rel @ n, rel @ tangent, pts[:, 2]
    near = (np.abs(dn) <= search_m) & (np.abs(t) <= 0.5 * width_m + search_m) & (z >= min_z_m)
    votes = near & (z <= z1_m)
    if votes.sum() < min_points:
        votes = near  # a view above the believed top (believed too low): every height votes
    if votes.sum() < min_points:
        return None
    bin_m = 0.02
    n_bins = int(math.ceil(2 * search_m / bin_m))
    idx = np.clip(((dn[votes] + search_m) / bin_m).astype(int), 0, n_bins - 1)
    counts = np.bincount(idx, minlength=n_bins)
    pair = counts + np.concatenate([counts[1:], [0]])
    k = int(np.argmax(pair))
    offset = -search_m + (k + 1) * bin_m
    for _ in range(3):
        on = votes & (np.abs(dn - offset) <= plane_tol_m)
        if not on.any():
            return None
        offset = float(np.median(dn[on]))
    on = near & (np.abs(dn - offset) <= plane_tol_m)
    if on.sum() < min_points:
        return None
    run = _run_around(t[on], 0.0, gap_m)
    z_on = z[on][run]
    if z_on.size < min_points:
        return None
    top = float(np.percentile(z_on, 99.0))
    top_cut = bool(np.any((v_px[on][run] <= stride) & (z_on >= top - 0.05)))
    # the ends from the face below its top: the underside of a cap that overhangs the face
    # crosses the plane's line there, beyond the face's ends
    wall = on & (z <= top - CAP_MARGIN_M)
    if wall.sum() < min_points:
        return FacePlane(float(offset), None, (True, True), top, top_cut, int(z_on.size))
    run = _run_around(t[wall], 0.0, gap_m)
    t_on, u_on = t[wall][run], u_px[wall][run]
    lo, hi = (float(v) for v in np.percentile(t_on, [1.0, 99.0]))
    border = (u_on <= stride) | (u_on >= w - 1 - stride)
    cut_lo = bool(np.any(border & (t_on <= lo + 0.05)))
    cut_hi = bool(np.any(border & (t_on >= hi - 0.05)))
    return FacePlane(
        offset_m=float(offset),
        seen_m=(lo, hi),
        cut=(cut_lo, cut_hi),
        top_m=top,
        top_cut=top_cut,
        n_points=int(z_on.size),
    )
