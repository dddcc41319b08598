"""RGB-D + label camera by ray casting (Open3D RaycastingScene, Embree on the CPU).

One ray per pixel, directions precomputed once in the camera frame with z = 1, so the ray
parameter of a hit *is* the optical-axis depth. Triangle ids give the Tokaido label; the hit point
projected on the triangle's plane gives texture coordinates in metres, sampled from the seeded
atlas at a mip level chosen from the pixel footprint; flat Lambert shading from a sun (shadowed
under the deck), a sky fill light and ambient.
"""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d

from perception.camera import CameraIntrinsics
from sim.scene import SceneMesh
from sim.textures import LEVELS, TILE, TextureAtlas
from sim.world import Deck

MIN_DEPTH_M = 0.2
MAX_DEPTH_M = 10.0
SKY_HORIZON = np.array([205.0, 218.0, 232.0], np.float32)
SKY_ZENITH = np.array([120.0, 160.0, 215.0], np.float32)
UNDER_DECK_SUN = 0.22
"""Share of direct sunlight that reaches surfaces under the deck."""


class RaycastRenderer:
    """Renders (rgb, depth_m, labels) for a camera pose; rebuild() after the scene changes."""

    def __init__(
        self, mesh: SceneMesh, atlas: TextureAtlas, K: CameraIntrinsics, deck: Deck
    ) -> None:
        self.K = K
        self.atlas = atlas
        self.deck = deck
        u, v = np.meshgrid(
            np.arange(K.width, dtype=np.float32), np.arange(K.height, dtype=np.float32)
        )
        self.dirs_cam = np.stack(
            [(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], axis=-1
        ).reshape(-1, 3)
        self._rays = np.empty((K.width * K.height, 6), np.float32)
        self.rebuild(mesh)

    def rebuild(self, mesh: SceneMesh) -> None:
        """(Re)create the ray-casting scene and the per-triangle tables (sentinel row = sky)."""
        self.mesh = mesh
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh.triangles, dtype=np.uint32)),
        )
        T = len(mesh.triangles)
        self.n_tri = T
        self.tri_label = np.append(mesh.labels, np.uint8(0))
        tpm = self.atlas.texels_per_m[mesh.materials]
        # uv axes pre-scaled to level-0 texels
        uvt = mesh.uv_axes * tpm[:, None]
        self.tri_uv = np.vstack([uvt, np.zeros((1, 8), np.float32)]).astype(np.float32)
        self.tri_tpm = np.append(tpm, np.float32(1.0)).astype(np.float32)
        self.tri_mat = np.append(mesh.materials, 0).astype(np.int64) * LEVELS
        self._off_flat = self.atlas.offsets.ravel()
        self.tri_shade = np.vstack([mesh.shade, np.zeros((1, 2), np.float32)])

    def render(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB (H,W,3) uint8, depth (H,W) float32 metres (0 invalid), labels (H,W) uint8."""
        K = self.K
        H, W = K.height, K.width
        R = T_world_cam[:3, :3].astype(np.float32)
        o = T_world_cam[:3, 3].astype(np.float32)
        rays = self._rays
        rays[:, :3] = o
        np.matmul(self.dirs_cam, R.T, out=rays[:, 3:])
        ans = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        t = ans["t_hit"].numpy()
        prim = ans["primitive_ids"].numpy()
        tri = np.minimum(prim, np.uint32(self.n_tri)).astype(np.int64)
        hit = tri < self.n_tri
        t = np.where(hit, t, np.float32(0.0))
        labels = self.tri_label[tri]
        depth = np.where((t >= MIN_DEPTH_M) & (t <= MAX_DEPTH_M), t, np.float32(0.0))

        # hit points, texture coordinates in level-0 texels
        d = rays[:, 3:]
        px = o[0] + t * d[:, 0]
        py = o[1] + t * d[:, 1]
        pz = o[2] + t * d[:, 2]
        A = self.tri_uv[tri]
        tu = px * A[:, 0] + py * A[:, 1] + pz * A[:, 2] + A[:, 3]
        tv = px * A[:, 4] + py * A[:, 5] + pz * A[:, 6] + A[:, 7]
        # mip level from the pixel footprint (texels per pixel along the ray)
        foot = t * self.tri_tpm[tri] * np.float32(1.0 / K.fx)
        lvl = (foot > 1.5).astype(np.int64) + (foot > 3.0) + (foot > 6.0)
        lvl = np.minimum(lvl, LEVELS - 1)
        iu = np.floor(tu).astype(np.int64) >> lvl
        iv = np.floor(tv).astype(np.int64) >> lvl
        size = np.int64(TILE) >> lvl
        idx = self._off_flat[self.tri_mat[tri] + lvl] + (iv & (size - 1)) * size + (iu & (size - 1))
        colour = self.atlas.texels[idx].astype(np.float32)

        # light: unshadowed + sun share, the sun blocked under the deck (soft edge)
        sh = self.tri_shade[tri]
        dk = self.deck
        c, s = math.cos(dk.yaw_rad), math.sin(dk.yaw_rad)
        qx = np.abs((px - dk.x) * c + (py - dk.y) * s) - dk.length / 2
        qy = np.abs(-(px - dk.x) * s + (py - dk.y) * c) - dk.width / 2
        inside = np.clip(-np.maximum(qx, qy) / 1.5, 0.0, 1.0) * (pz < dk.soffit)
        light = sh[:, 0] + sh[:, 1] * (1.0 - (1.0 - UNDER_DECK_SUN) * inside)
        rgb = colour * light[:, None]

        # sky where nothing was hit
        miss = ~hit
        if np.any(miss):
            dm = d[miss]
            elev = np.clip(dm[:, 2] / np.linalg.norm(dm, axis=1), 0.0, 1.0)[:, None]
            rgb[miss] = SKY_HORIZON + (SKY_ZENITH - SKY_HORIZON) * np.sqrt(elev)
        rgb8 = np.clip(rgb, 0, 255).astype(np.uint8).reshape(H, W, 3)
        return rgb8, depth.reshape(H, W).astype(np.float32), labels.reshape(H, W)
