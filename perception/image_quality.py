"""Image quality of a face photograph, on arrays: sharpness (variance of the Laplacian), the
camera-to-face distance (median depth of the central window), the view angle to the face normal
(plane fit on depth), the share of column pixels and of pixels on the face plane, and the checks
a capture applies to them. The capture leaves (``behaviors.capture``) and the alignment leaves
(``behaviors.align``) call these; metres and radians throughout.

Pure: numpy and OpenCV, no clock, no files.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

from core.camera import backproject
from core.labels import Label


@dataclass(frozen=True)
class ImageQuality:
    """Quality figures of one image."""

    sharpness: float
    """Variance of the Laplacian of the grey image (higher is sharper)."""
    distance_m: float
    """Median depth of the central patch (column pixels where there are enough); nan if none."""
    view_angle_rad: float
    """Angle between the optical axis and the normal of the plane fitted to the central patch."""
    column_share: float
    """Share of pixels labelled column."""
    face_share: float = 0.0
    """Share of pixels on the plane fitted to the central patch (within ``FACE_PLANE_TOL_M``):
    the face seen by depth alone, whatever the segmentation says."""

    def as_dict(self) -> dict[str, float | None]:
        d = asdict(self)
        d["view_angle_deg"] = math.degrees(self.view_angle_rad)
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()
        }


@dataclass(frozen=True)
class QualityLimits:
    """What a capture accepts (``check_quality``)."""

    min_sharpness: float = 30.0
    """Smallest variance of the Laplacian."""
    expected_distance_m: float = 1.0
    """Camera-to-face distance the pose was chosen for (depth on the optical axis)."""
    distance_tol_m: float = 0.3
    """Largest error of the measured distance."""
    max_view_angle_rad: float = math.radians(20.0)
    """Largest difference between the measured and the expected view angle."""
    min_column_share: float = 0.3
    """Smallest share of column pixels (or of pixels on the face plane, see ``check_quality``)."""
    expected_view_angle_rad: float = 0.0
    """View angle the pose was chosen for (0: square on; a planned view's camera tilt)."""


FACE_PLANE_TOL_M = 0.05
"""A pixel is on the face when its 3-D point is this close to the central plane."""


def sharpness(rgb: np.ndarray) -> float:
    """Variance of the Laplacian of the grey image (Pech-Pacheco et al.)."""
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    return float(cv2.Laplacian(grey, cv2.CV_64F).var())


def central_points(frame: Any, labels: np.ndarray | None, patch: float = 0.4) -> np.ndarray | None:
    """Camera-frame points (N, 3) of every other pixel of the central window (``patch`` is its
    side as a share of the image size): the column pixels where there are at least 30, else every
    pixel with depth; None when fewer than 30 have depth."""
    depth = np.asarray(frame.depth_m, dtype=np.float64)
    h, w = depth.shape
    r0, r1 = int(h * (0.5 - patch / 2)), int(h * (0.5 + patch / 2))
    c0, c1 = int(w * (0.5 - patch / 2)), int(w * (0.5 + patch / 2))
    vv, uu = np.mgrid[r0:r1:2, c0:c1:2]
    d = depth[vv, uu]
    ok = d > 0
    if labels is not None:
        col = ok & (labels[vv, uu] == int(Label.COLUMN))
        if col.sum() >= 30:
            ok = col
    if ok.sum() < 30:
        return None
    return backproject(uu[ok], vv[ok], d[ok], frame.intrinsics)


def face_distance(frame: Any, labels: np.ndarray | None) -> float:
    """Median depth of the central window (column pixels where there are enough); nan if none."""
    pts = central_points(frame, labels)
    return math.nan if pts is None else float(np.median(pts[:, 2]))


def image_quality(frame: Any, labels: np.ndarray | None, patch: float = 0.4) -> ImageQuality:
    """Quality figures of ``frame`` (an RgbdFrame) with its label image; ``patch`` is the side of
    the central window as a share of the image size."""
    share = float(np.mean(labels == int(Label.COLUMN))) if labels is not None else 0.0
    pts = central_points(frame, labels, patch)
    if pts is None:
        return ImageQuality(sharpness(frame.rgb), math.nan, math.nan, share)
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    normal = vt[2]
    angle = math.acos(min(1.0, abs(float(normal[2]))))
    # the same plane over the whole image (every other pixel): how much of the view is the face
    depth = np.asarray(frame.depth_m, dtype=np.float64)
    va, ua = np.mgrid[0 : depth.shape[0] : 2, 0 : depth.shape[1] : 2]
    za = depth[va, ua]
    off = np.abs((backproject(ua, va, za, frame.intrinsics) - centre) @ normal)
    face = float(np.mean((za > 0) & (off <= FACE_PLANE_TOL_M)))
    return ImageQuality(sharpness(frame.rgb), float(np.median(pts[:, 2])), angle, share, face)


def check_quality(q: ImageQuality, limits: QualityLimits) -> list[str]:
    """Names of the failed checks (empty: the image is good)."""
    failed = []
    if not q.sharpness >= limits.min_sharpness:
        failed.append("sharpness")
    if not abs(q.distance_m - limits.expected_distance_m) <= limits.distance_tol_m:
        failed.append("distance")
    if not abs(q.view_angle_rad - limits.expected_view_angle_rad) <= limits.max_view_angle_rad:
        failed.append("view_angle")
    # the column must fill the view: by its labels, or, when the segmentation misses a face
    # (shadow, glare), by depth — a plane at the expected distance covering as much of the image
    on_face = q.face_share >= limits.min_column_share and "distance" not in failed
    if not (q.column_share >= limits.min_column_share or on_face):
        failed.append("column_share")
    return failed


def frame_digest(rgb: np.ndarray) -> bytes:
    """SHA-256 of an image's pixels (and shape): equal digests are byte-identical images."""
    a = np.ascontiguousarray(rgb)
    return hashlib.sha256(repr((a.shape, a.dtype.str)).encode() + a.tobytes()).digest()
