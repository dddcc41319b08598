"""Geometry of a face sheet: the picture of one column face on which its images are mosaicked.

A sheet is the face rectangle seen from outside, sampled at ``res_m`` metres per pixel: column
0 is the face's left edge as a viewer standing in front of it sees it, row 0 its top. For a
face with outward normal ``n`` and ``along = FaceSurface.along_xy()`` (the viewer's left), the
centre of sheet pixel ``(i, j)`` is the face point

    s = width / 2 - res * (i + 0.5),   z = z1 - res * (j + 0.5)

(s along ``along`` from the face centre, z above the floor). Since the face is a plane, a pinhole
camera maps sheet pixels to image pixels by one homography ``H = K [R^T a, R^T e_z, R^T (c - t)]
A``, where ``A`` is the affine map above: what ``cv2.warpPerspective`` needs to resample an image
onto the sheet. Pure numpy; frames are 4x4 camera optical frames (x right, y down, z forward) in
the frame the face is in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.camera import CameraIntrinsics
from mapping.coverage import FaceSurface


@dataclass(frozen=True)
class SheetGeometry:
    """A face and the raster it is drawn on."""

    face: FaceSurface
    res_m: float
    """Metres of face per sheet pixel (both directions)."""
    width_px: int
    height_px: int
    requested_res_m: float
    """The resolution asked for; ``res_m`` is coarser when the pixel cap forced it."""

    @property
    def downsampled(self) -> bool:
        return self.res_m > self.requested_res_m * (1 + 1e-9)

    def affine(self) -> np.ndarray:
        """3x3 map from homogeneous sheet pixels ``(i, j, 1)`` to face coordinates ``(s, z, 1)``."""
        f = self.face
        r = self.res_m
        return np.array(
            [
                [-r, 0.0, f.width_m / 2 - 0.5 * r],
                [0.0, -r, f.z1_m - 0.5 * r],
                [0.0, 0.0, 1.0],
            ]
        )

    def face_points(self, step_px: int = 1) -> tuple[np.ndarray, tuple[int, int]]:
        """3D points ``(N, 3)`` at the centres of every ``step_px``-th sheet pixel (rows then
        columns) and the grid shape ``(rows, cols)`` they come in."""
        ii = np.arange(0, self.width_px, step_px, dtype=float)
        jj = np.arange(0, self.height_px, step_px, dtype=float)
        gi, gj = np.meshgrid(ii, jj)
        A = self.affine()
        s = A[0, 0] * gi + A[0, 2]
        z = A[1, 1] * gj + A[1, 2]
        a = self.face.along_xy()
        cx, cy = self.face.center_xy
        xyz = np.stack([cx + s * a[0], cy + s * a[1], z], axis=-1).reshape(-1, 3)
        return xyz, gi.shape


def sheet_for_face(face: FaceSurface, res_m: float = 0.002, max_px: int = 1600) -> SheetGeometry:
    """The sheet of ``face`` at ``res_m`` per pixel, made coarser where needed so that neither
    side exceeds ``max_px`` pixels (a page of 24 sheets stays small)."""
    if res_m <= 0 or max_px < 1:
        raise ValueError(f"sheet resolution {res_m} m/px and cap {max_px} px must be positive")
    longest = max(face.width_m, face.height_m)
    res = max(res_m, longest / max_px)
    w = max(1, int(math.ceil(face.width_m / res - 1e-9)))
    h = max(1, int(math.ceil(face.height_m / res - 1e-9)))
    return SheetGeometry(face, res, w, h, res_m)


def face_to_image_homography(
    face: FaceSurface, T_cam: np.ndarray, K: CameraIntrinsics
) -> np.ndarray:
    """3x3 homography from face coordinates ``(s, z, 1)`` to image pixels (pinhole)."""
    T = np.asarray(T_cam, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    a = np.array([*face.along_xy(), 0.0])
    c = np.array([face.center_xy[0], face.center_xy[1], 0.0])
    M = np.stack([R.T @ a, R.T @ np.array([0.0, 0.0, 1.0]), R.T @ (c - t)], axis=1)
    return K.K() @ M


def sheet_to_image_homography(
    sheet: SheetGeometry, T_cam: np.ndarray, K: CameraIntrinsics
) -> np.ndarray:
    """3x3 homography from sheet pixels ``(i, j, 1)`` to image pixels: the inverse map
    ``cv2.warpPerspective(..., flags=WARP_INVERSE_MAP)`` takes."""
    return face_to_image_homography(sheet.face, T_cam, K) @ sheet.affine()


def sheet_depth(sheet: SheetGeometry, T_cam: np.ndarray) -> np.ndarray:
    """(height_px, width_px) depth along the optical axis of every sheet pixel centre (m);
    pixels at or behind the camera (<= 0) have no image, whatever the homography says."""
    T = np.asarray(T_cam, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    a = np.array([*sheet.face.along_xy(), 0.0])
    c = np.array([sheet.face.center_xy[0], sheet.face.center_xy[1], 0.0])
    row = np.array([R[:, 2] @ a, R[:, 2] @ np.array([0.0, 0.0, 1.0]), R[:, 2] @ (c - t)])
    lin = row @ sheet.affine()  # depth = lin . (i, j, 1)
    i = np.arange(sheet.width_px, dtype=float)[None, :]
    j = np.arange(sheet.height_px, dtype=float)[:, None]
    return np.asarray(lin[0] * i + lin[1] * j + lin[2])


def camera_in_front(face: FaceSurface, T_cam: np.ndarray) -> bool:
    """Whether the camera centre is on the outward side of the face plane (a camera behind the
    plane sees the column's inside of that face, i.e. not the face)."""
    t = np.asarray(T_cam, dtype=float)[:3, 3]
    n = np.array(face.normal_xy)
    return float((t[:2] - np.asarray(face.center_xy)) @ n) > 1e-6


def mask_to_sheet(mask: np.ndarray, sheet: SheetGeometry) -> np.ndarray:
    """A coverage-model cell mask ``(nz, nu)`` (row 0 at the floor, column 0 at ``s = -w/2``,
    the viewer's right) resampled to sheet pixels ``(height_px, width_px)`` (row 0 at the top,
    column 0 at the viewer's left), nearest cell."""
    m = np.asarray(mask, dtype=bool)
    nz, nu = m.shape
    f = sheet.face
    A = sheet.affine()
    s = A[0, 0] * np.arange(sheet.width_px) + A[0, 2]
    z = A[1, 1] * np.arange(sheet.height_px) + A[1, 2]
    cols = np.clip(np.floor((s + f.width_m / 2) / f.width_m * nu), 0, nu - 1).astype(int)
    rows = np.clip(np.floor((z - f.z0_m) / f.height_m * nz), 0, nz - 1).astype(int)
    return m[rows[:, None], cols[None, :]]


def sight_blocked(
    cam_xy: np.ndarray,
    points_xy: np.ndarray,
    boxes: list[tuple[tuple[float, float], tuple[float, float], float]],
    shrink_m: float = 0.02,
) -> np.ndarray:
    """(N,) bool: the line of sight from ``cam_xy`` to each of ``points_xy (N, 2)`` crosses one
    of ``boxes`` (``(center_xy, size, yaw_rad)`` footprints, shrunk by ``shrink_m`` so that a
    ray grazing a corner passes). Columns stand from the floor to the deck, so the footprint
    decides: a column between the camera and a point hides it at every height."""
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    cam = np.asarray(cam_xy, dtype=float)[:2]
    blocked = np.zeros(len(pts), dtype=bool)
    for center, size, yaw in boxes:
        c, s = math.cos(yaw), math.sin(yaw)
        Rt = np.array([[c, s], [-s, c]])  # map -> box axes
        p0 = Rt @ (cam - np.asarray(center, dtype=float))
        p1 = (pts - np.asarray(center, dtype=float)) @ Rt.T
        d = p1 - p0
        half = np.maximum(np.asarray(size, dtype=float) / 2 - shrink_m, 0.0)
        t_in = np.zeros(len(pts))
        t_out = np.ones(len(pts))
        for k in range(2):
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (-half[k] - p0[k]) / d[:, k]
                tb = (half[k] - p0[k]) / d[:, k]
            flat = np.abs(d[:, k]) < 1e-12
            lo = np.where(
                flat, np.where(abs(p0[k]) <= half[k], -np.inf, np.inf), np.minimum(ta, tb)
            )
            hi = np.where(
                flat, np.where(abs(p0[k]) <= half[k], np.inf, -np.inf), np.maximum(ta, tb)
            )
            t_in = np.maximum(t_in, lo)
            t_out = np.minimum(t_out, hi)
        blocked |= t_in <= t_out
    return blocked
