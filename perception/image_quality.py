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


@dataclass(frozen=True)
class FaceInDepth:
    """How a depth image agrees with a planned face (``face_in_depth``)."""

    in_view: float
    """Share of the sampled pixels whose ray meets the face rectangle in front of the camera."""
    agree: float
    """Of those with a measured depth, the share whose depth matches the face's there (nan
    when none has one)."""


FACE_DEPTH_TOL = (0.10, 0.08)
"""(metres, share of the range): a measured depth this close to the planned face's depth at a
pixel agrees with it (the face box and the pose are known to a few centimetres; the D435's depth
error grows with the square of the range)."""


def face_in_depth(
    depth_m: np.ndarray,
    K: Any,
    T_map_cam: np.ndarray,
    center_xy: tuple[float, float],
    normal_xy: tuple[float, float],
    width_m: float,
    z0_m: float,
    z1_m: float,
    stride: int = 4,
) -> FaceInDepth:
    """Whether a depth image (``K``, camera pose ``T_map_cam``) shows a vertical face rectangle
    where it is planned: centre ``center_xy``, outward normal ``normal_xy``, ``width_m`` wide,
    from ``z0_m`` to ``z1_m`` (map frame). Each sampled pixel's ray is cut with the face plane;
    where it meets the rectangle the face is predicted, and the measured depth there is compared
    with the predicted one (``FACE_DEPTH_TOL``). A view of the top of a face, with the cap or
    the deck beside it in the image, is judged on the face's own pixels, where a check of the
    central window would fit a plane across both."""
    depth = np.asarray(depth_m, dtype=np.float64)
    T = np.asarray(T_map_cam, dtype=np.float64)
    v, u = np.mgrid[stride // 2 : depth.shape[0] : stride, stride // 2 : depth.shape[1] : stride]
    u, v = u.ravel(), v.ravel()
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(len(u))], axis=1)
    d = rays @ T[:3, :3].T  # map-frame ray per unit of optical depth
    o = T[:3, 3]
    n = np.array([normal_xy[0], normal_xy[1], 0.0], dtype=np.float64)
    c = np.array([center_xy[0], center_xy[1], 0.0], dtype=np.float64)
    denom = d @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        s = ((c - o) @ n) / denom  # optical depth at which each ray meets the plane
    p = o[None, :] + s[:, None] * d
    along = np.array([-n[1], n[0], 0.0])
    lat = (p - c) @ along
    hit = (
        np.isfinite(s)
        & (s > 0)
        & (denom < 0)  # the ray meets the face from its outside
        & (np.abs(lat) <= 0.5 * width_m)
        & (p[:, 2] >= z0_m)
        & (p[:, 2] <= z1_m)
    )
    z = depth[v, u]
    measured = hit & (z > 0)
    if not measured.any():
        return FaceInDepth(float(hit.mean()), math.nan)
    tol = np.maximum(FACE_DEPTH_TOL[0], FACE_DEPTH_TOL[1] * s[measured])
    agree = float(np.mean(np.abs(z[measured] - s[measured]) <= tol))
    return FaceInDepth(float(hit.mean()), agree)


def frame_digest(rgb: np.ndarray) -> bytes:
    """SHA-256 of an image's pixels (and shape): equal digests are byte-identical images."""
    a = np.ascontiguousarray(rgb)
    return hashlib.sha256(repr((a.shape, a.dtype.str)).encode() + a.tobytes()).digest()
