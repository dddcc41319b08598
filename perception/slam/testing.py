"""A tiny ray-cast RGB-D renderer of a textured box room: scenes for SLAM tests (numpy only).

The room is axis-aligned: floor z=0, ceiling z=H, walls at x=+-A, y=+-B (world frame, z up), plus
one free-standing textured box (a "column") so that there are occlusions and depth edges.
"""

from __future__ import annotations

import numpy as np

from perception.camera import CameraIntrinsics, RgbdFrame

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


def render(T_world_cam: np.ndarray, K: CameraIntrinsics, t: float = 0.0) -> RgbdFrame:
    """Colour and depth of the room seen from ``T_world_cam``."""
    A, B, H = ROOM
    cx, cy, hs = COLUMN
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    d_cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1).reshape(
        -1, 3
    )
    R, o = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d = d_cam @ R.T
    best = np.full(len(d), np.inf)
    tex_uv = np.zeros((len(d), 2))
    shade = np.ones(len(d))
    with np.errstate(divide="ignore", invalid="ignore"):
        # (axis, plane value, in-range check axes, texture axes, shade, inside-room?)
        planes = [
            (2, 0.0, 0.9),
            (2, H, 0.7),
            (0, A, 0.8),
            (0, -A, 0.85),
            (1, B, 0.75),
            (1, -B, 0.95),
            (0, cx + hs, 1.0),
            (0, cx - hs, 0.8),
            (1, cy + hs, 0.9),
            (1, cy - hs, 0.7),
        ]
        for k, (ax, val, sh) in enumerate(planes):
            tt = (val - o[ax]) / d[:, ax]
            p = o + tt[:, None] * d
            others = [i for i in range(3) if i != ax]
            ok = (tt > 1e-6) & (tt < best)
            if k >= 6:  # column faces: bounded patches
                for i in others:
                    lo, hi = (
                        (cx - hs, cx + hs) if i == 0 else (cy - hs, cy + hs) if i == 1 else (0.0, H)
                    )
                    ok &= (p[:, i] >= lo - 1e-9) & (p[:, i] <= hi + 1e-9)
            best = np.where(ok, tt, best)
            tex_uv = np.where(ok[:, None], p[:, others] + 7.3 * k, tex_uv)
            shade = np.where(ok, sh, shade)
    n = TEXTURE.shape[0]
    iu = np.floor(tex_uv[:, 0] / _TEX_M).astype(np.int64) % n
    iv = np.floor(tex_uv[:, 1] / _TEX_M).astype(np.int64) % n
    grey = TEXTURE[iv, iu] * shade
    depth = np.where(np.isfinite(best), best, 0.0)  # d_cam has z = 1, so t is the optical depth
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
