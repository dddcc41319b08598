"""Data association: map points projected into a frame, and descriptor-only matching for PnP."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from perception.slam.features import Features, hamming
from perception.slam.geometry import Camera
from perception.slam.mapstore import MapPoints
from perception.slam.types import SlamParams

_K_CANDIDATES = 8
"""Keypoints looked at per projected point (nearest first)."""


@dataclass(frozen=True, eq=False)
class Frustum:
    """Map points predicted visible from a pose."""

    ids: np.ndarray
    """(M,) point ids."""
    uv: np.ndarray
    """(M, 2) predicted pixels."""
    z: np.ndarray
    """(M,) predicted depth (m)."""
    octave: np.ndarray
    """(M,) predicted pyramid level."""


def in_frustum(
    points: MapPoints,
    T_cam_map: np.ndarray,
    cam: Camera,
    size: tuple[int, int],
    params: SlamParams,
    margin_px: float = 0.0,
    ids: np.ndarray | None = None,
) -> Frustum:
    """Alive points that project inside the image, in front, in range and seen from a similar angle.

    Every alive point is tested (or only ``ids``, alive ones), so the cheap tests run first on all
    of them and the rest only on the survivors (a long mission's map has 10^5 points, of which ~1 %
    are in view).
    """
    ids = points.alive_ids() if ids is None else ids[points.alive[ids]]
    xyz = points.xyz[ids]
    # the cheap tests first, on every point: in front, in range, inside the image
    R, t = T_cam_map[:3, :3], T_cam_map[:3, 3]
    z = xyz @ R[2] + t[2]
    ok = (z > params.depth_min_m) & (z < 1.5 * params.depth_max_m)
    sel = np.flatnonzero(ok)
    ids, xyz, z = ids[sel], xyz[sel], z[sel]
    u = cam.fx * (xyz @ R[0] + t[0]) / z + cam.cx
    v = cam.fy * (xyz @ R[1] + t[1]) / z + cam.cy
    w, h = size
    ok = (u >= -margin_px) & (u <= w - 1 + margin_px) & (v >= -margin_px) & (v <= h - 1 + margin_px)
    sel = np.flatnonzero(ok)
    ids, xyz, z, u, v = ids[sel], xyz[sel], z[sel], u[sel], v[sel]
    # then, on the few left: viewing angle within 60 degrees of the one the point was created from
    center = -R.T @ t
    d = center[None, :] - xyz
    dist = np.linalg.norm(d, axis=1)
    cos = np.einsum("ij,ij->i", d, points.view_dir[ids]) / np.maximum(dist, 1e-9)
    ok = cos > 0.5
    ratio = points.ref_dist[ids] / np.maximum(dist, 1e-9)
    octave = points.ref_octave[ids] + np.rint(np.log(ratio) / np.log(params.scale_factor))
    octave = np.clip(octave, 0, params.n_levels - 1).astype(np.int64)
    return Frustum(ids[ok], np.stack([u[ok], v[ok]], axis=1), z[ok], octave[ok])


def match_projection(
    fr: Frustum,
    feats: Features,
    points: MapPoints,
    params: SlamParams,
    radius_px: float,
    tree: cKDTree | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Match projected points to keypoints within ``radius_px * scale^octave``.

    Gates: pyramid level within one of the prediction, measured depth (when valid) within
    ``depth_gate_ratio`` of the predicted one, Hamming distance and best/second ratio. Each keypoint
    takes at most one point (the closest in descriptor). Returns (keypoint indices, point ids).
    """
    none = np.zeros(0, np.int64)
    if len(fr.ids) == 0 or len(feats) == 0:
        return none, none
    tree = tree or cKDTree(feats.uv)
    r_pt = radius_px * params.scale_factor ** fr.octave.astype(np.float64)
    k = min(_K_CANDIDATES, len(feats))
    n_kp = len(feats)
    dist, idx = tree.query(fr.uv, k=k, distance_upper_bound=float(r_pt.max()))
    if k == 1:
        dist, idx = dist[:, None], idx[:, None]
    valid = (idx < n_kp) & (dist <= r_pt[:, None])
    idx_c = np.where(valid, idx, 0)
    valid &= np.abs(feats.octave[idx_c] - fr.octave[:, None]) <= 1
    kd = feats.depth_m[idx_c]
    valid &= (kd <= 0) | (np.abs(kd - fr.z[:, None]) <= params.depth_gate_ratio * fr.z[:, None])
    # descriptor distances of the candidates that passed the geometric gates only
    vr, vc = np.nonzero(valid)
    ham = np.full(valid.shape, 1 << 20, np.int64)
    ham[vr, vc] = hamming(points.desc[fr.ids[vr]], feats.desc[idx_c[vr, vc]])
    rows = np.arange(len(fr.ids))
    col = np.argmin(ham, axis=1)
    best = ham[rows, col]
    second = np.partition(ham, 1, axis=1)[:, 1] if k > 1 else np.full(len(rows), 1 << 20)
    ok = (best <= params.max_desc_dist) & (best < params.ratio * second)
    kp = idx_c[rows, col][ok]
    pid = fr.ids[ok]
    d = best[ok]
    # one point per keypoint: keep the lowest descriptor distance
    o = np.lexsort((d, kp))
    kp, pid = kp[o], pid[o]
    if len(kp) == 0:  # nothing passed the gates (np.r_ below would give a length-1 mask)
        return kp, pid
    first = np.r_[True, kp[1:] != kp[:-1]]
    return kp[first], pid[first]


def match_descriptors(
    feats: Features, desc: np.ndarray, params: SlamParams
) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force Hamming matching with the ratio test. Returns (keypoint idx, row in ``desc``)."""
    none = np.zeros(0, np.int64)
    if len(feats) < 2 or len(desc) < 2:
        return none, none
    bf = cv2.BFMatcher(cv2.NORM_HAMMING)
    pairs = bf.knnMatch(feats.desc, desc, k=2)
    q, t = [], []
    for p in pairs:
        if (
            len(p) == 2
            and p[0].distance <= params.max_desc_dist
            and p[0].distance < 0.8 * p[1].distance
        ):
            q.append(p[0].queryIdx)
            t.append(p[0].trainIdx)
    q_arr, t_arr = np.asarray(q, np.int64), np.asarray(t, np.int64)
    if len(t_arr):
        # one keypoint per target row
        _, first = np.unique(t_arr, return_index=True)
        q_arr, t_arr = q_arr[first], t_arr[first]
    return q_arr, t_arr


def pnp_ransac(
    xyz_map: np.ndarray, uv: np.ndarray, K: np.ndarray, min_inliers: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """Camera pose ``T_cam_map`` from 3-D/2-D pairs by EPnP + RANSAC; None if too few inliers."""
    if len(xyz_map) < max(min_inliers, 6):
        return None
    ok, rvec, tvec, inl = cv2.solvePnPRansac(
        xyz_map.astype(np.float64),
        uv.astype(np.float64),
        K,
        None,
        iterationsCount=100,
        reprojectionError=4.0,
        confidence=0.99,
        flags=cv2.SOLVEPNP_EPNP,
    )
    if not ok or inl is None or len(inl) < min_inliers:
        return None
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    mask = np.zeros(len(xyz_map), bool)
    mask[np.asarray(inl, dtype=np.intp).ravel()] = True
    return T, mask
