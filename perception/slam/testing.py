"""A tiny ray-cast RGB-D renderer of a textured box room: scenes for SLAM tests (numpy only).

The room is axis-aligned: floor z=0, ceiling z=H, walls at x=+-A, y=+-B (world frame, z up), plus
one free-standing textured box (a "column") so that there are occlusions and depth edges.
"""

from __future__ import annotations

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame, undistort_pixels

ROOM = (4.0, 3.0, 2.5)
"""Half-length in x, half-width in y, height (m)."""
COLUMN = (1.5, 0.8, 0.3)
"""Centre x, y and half-size of the box column (full height)."""
_TEX_M = 0.02
"""Texture cell size (metres)."""


def _texture(seed: int = 0, n: int = 512) -> np.ndarray:
    """Blocky multi-scale noise: lots of corners at every pyramid level."""
    rng = np.random.default_rng(seed)
    tex = np.zeros((n, n))
    for cell, amp in ((1, 0.35), (4, 0.4), (16, 0.25)):
        m = n // cell
        tex += amp * np.kron(rng.random((m, m)), np.ones((cell, cell)))
    return (255 * (tex - tex.min()) / np.ptp(tex)).astype(np.uint8)


TEXTURE = _texture()


def T_world_cam_at(x: float, y: float, yaw: float, z: float = 0.5) -> np.ndarray:
    """Camera optical frame (x right, y down, z forward) of a robot at (x, y, yaw), camera at height z."""
    c, s = np.cos(yaw), np.sin(yaw)
    R_base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    R_opt = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T = np.eye(4)
    T[:3, :3] = R_base @ R_opt
    T[:3, 3] = [x, y, z]
    return T


_PLANES = np.array(
    [
        # axis, value, shade, bounded (a column face)
        (2, 0.0, 0.9, 0),
        (2, ROOM[2], 0.7, 0),
        (0, ROOM[0], 0.8, 0),
        (0, -ROOM[0], 0.85, 0),
        (1, ROOM[1], 0.75, 0),
        (1, -ROOM[1], 0.95, 0),
        (0, COLUMN[0] + COLUMN[2], 1.0, 1),
        (0, COLUMN[0] - COLUMN[2], 0.8, 1),
        (1, COLUMN[1] + COLUMN[2], 0.9, 1),
        (1, COLUMN[1] - COLUMN[2], 0.7, 1),
    ]
)


def render(T_world_cam: np.ndarray, K: CameraIntrinsics, t: float = 0.0) -> RgbdFrame:
    """Colour and depth (quantised like a 16-bit PNG at 5000/m) of the room from ``T_world_cam``;
    a camera with distortion gets a distorted image (and depth registered to it)."""
    cx, cy, hs = COLUMN
    H = ROOM[2]
    u, v = np.meshgrid(np.arange(K.width, dtype=np.float64), np.arange(K.height, dtype=np.float64))
    if K.distorted:  # each image pixel sees along its undistorted ray
        und = undistort_pixels(np.stack([u.ravel(), v.ravel()], axis=1), K)
        u, v = und[:, 0].reshape(u.shape), und[:, 1].reshape(v.shape)
    d_cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(u.shape)], -1).reshape(-1, 3)
    R, o = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d = d_cam @ R.T
    axis = _PLANES[:, 0].astype(np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        tt = (_PLANES[:, 1:2] - o[axis][:, None]) / d[:, axis].T  # (P, N)
    tt = np.where(np.isfinite(tt) & (tt > 1e-6), tt, np.inf)
    lo = np.array([cx - hs, cy - hs, 0.0])
    hi = np.array([cx + hs, cy + hs, H])
    for k in np.flatnonzero(_PLANES[:, 3] > 0):
        p = o + np.where(np.isfinite(tt[k]), tt[k], 0.0)[:, None] * d
        inside = np.all((p >= lo - 1e-9) & (p <= hi + 1e-9), axis=1)
        tt[k] = np.where(inside, tt[k], np.inf)
    k_best = np.argmin(tt, axis=0)
    t_best = tt[k_best, np.arange(len(d))]
    hit = np.isfinite(t_best)
    p = o + np.where(hit, t_best, 0.0)[:, None] * d
    a = axis[k_best]
    iu_ax, iv_ax = (a + 1) % 3, (a + 2) % 3
    rows = np.arange(len(d))
    n = TEXTURE.shape[0]
    iu = np.floor((p[rows, iu_ax] + 7.3 * k_best) / _TEX_M).astype(np.int64) % n
    iv = np.floor((p[rows, iv_ax] + 7.3 * k_best) / _TEX_M).astype(np.int64) % n
    grey = TEXTURE[iv, iu] * _PLANES[k_best, 2]
    depth = np.where(hit, t_best, 0.0)  # d_cam has z = 1, so t is the optical depth
    rgb = np.repeat(grey.reshape(K.height, K.width, 1), 3, axis=2).astype(np.uint8)
    depth_q = np.round(depth * 5000.0) / 5000.0
    return RgbdFrame(t, rgb, depth_q.reshape(K.height, K.width).astype(np.float32), K)


def true_surface_distance(xyz_world: np.ndarray) -> np.ndarray:
    """Distance (N,) of world points to the nearest surface of the room or the column."""
    A, B, H = ROOM
    cx, cy, hs = COLUMN
    x, y, z = xyz_world.T
    room = np.min(np.stack([z, H - z, A - x, A + x, B - y, B + y]), axis=0)
    qx, qy = np.abs(x - cx) - hs, np.abs(y - cy) - hs
    outside = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
    return np.minimum(np.abs(room), np.abs(outside))
