"""Where a face seen in an image is centred along it, against the face the map believes in: the
measurement the alignment's lateral correction (``behaviors.align.CorrectLateral``) shifts a
face's goal by. Metres in the map frame.

Pure: numpy only.
"""

from __future__ import annotations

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
