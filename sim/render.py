"""RGB-D + label camera by ray casting (Open3D RaycastingScene, Embree on the CPU).

One ray per pixel, directions precomputed once in the camera frame with z = 1, so the ray
parameter of a hit *is* the optical-axis depth. Triangle ids give the Tokaido label. Per triangle a
table holds, at its corners, the texture coordinates (planar mapping in world units, in texels)
and the baked light (sky visibility, soft sun shadows: ``sim.scene.bake_lighting``); the hit's
barycentric coordinates interpolate both, the texel comes from the seeded atlas at a mip level
chosen from the pixel footprint. Everything per pixel is a handful of vectorised numpy/OpenCV ops.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import open3d as o3d

from perception.camera import CameraIntrinsics
from sim.scene import SceneMesh
from sim.textures import LEVELS, TILE, TextureAtlas

MIN_DEPTH_M = 0.2
MAX_DEPTH_M = 10.0
SKY_HORIZON = np.array([205.0, 218.0, 232.0], np.float32)
SKY_ZENITH = np.array([120.0, 160.0, 215.0], np.float32)
TILE_BITS = TILE.bit_length() - 1
TEXEL_BIAS = 65536.0
"""Added to texel coordinates so that they are positive (the tiles repeat, so it is invisible)."""
MIP_BIAS = 1.5
"""Footprint (level-0 texels per pixel) at which mip level 1 starts; level l starts at bias x 2^(l-1)."""
LIGHT_ONE = 128.0
"""8-bit light value meaning 'nominal' (values up to 2x are representable)."""


class RaycastRenderer:
    """Renders (rgb, depth_m, labels) for a camera pose; rebuild() after the scene changes."""

    def __init__(
        self, mesh: SceneMesh, atlas: TextureAtlas, K: CameraIntrinsics, threads: int = 2
    ) -> None:
        self.K = K
        self.threads = max(1, int(threads))
        self._executor: ThreadPoolExecutor | None = None
        self.atlas = atlas
        u, v = np.meshgrid(
            np.arange(K.width, dtype=np.float32), np.arange(K.height, dtype=np.float32)
        )
        self.dirs_cam = np.stack(
            [(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], axis=-1
        ).reshape(-1, 3)
        self._rays = np.empty((K.width * K.height, 6), np.float32)
        self.rebuild(mesh)

    def rebuild(self, mesh: SceneMesh) -> None:
        """(Re)create the ray-casting scene and the per-triangle table (last row = sky)."""
        self.mesh = mesh
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh.triangles, dtype=np.uint32)),
        )
        T = len(mesh.triangles)
        self.n_tri = T
        self.tri_label = np.append(mesh.labels, np.uint8(0))
        tpm = self.atlas.texels_per_m[mesh.materials].astype(np.float64)
        v = mesh.vertices.astype(np.float64)[mesh.triangles]  # (T, 3 corners, 3)
        ax = mesh.uv_axes.astype(np.float64)
        tu = (np.einsum("tcj,tj->tc", v, ax[:, 0:3]) + ax[:, 3:4]) * tpm[:, None] + TEXEL_BIAS
        tv = (np.einsum("tcj,tj->tc", v, ax[:, 4:7]) + ax[:, 7:8]) * tpm[:, None] + TEXEL_BIAS
        attr = np.stack([tu, tv, mesh.corner_light.astype(np.float64)], -1)  # (T, corner, attr)
        table = np.zeros((T + 1, 12), np.float64)
        table[:T, 0:3] = attr[:, 0]
        table[:T, 3:6] = attr[:, 1] - attr[:, 0]
        table[:T, 6:9] = attr[:, 2] - attr[:, 0]
        # pixel footprint in level-0 texels = depth * tpm / fx; level l covers [2^(l-1), 2^l)
        table[:T, 9] = tpm / self.K.fx / MIP_BIAS
        table[:T, 10] = mesh.materials * LEVELS
        self.table = table.astype(np.float32)
        self._off = self.atlas.offsets.ravel().astype(np.int32)
        self.table = np.ascontiguousarray(self.table)

    def render(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB (H,W,3) uint8, depth (H,W) float32 metres (0 invalid), labels (H,W) uint8."""
        K = self.K
        H, W = K.height, K.width
        N = H * W
        rays = self._rays
        rays[:, :3] = T_world_cam[:3, 3].astype(np.float32)
        R = T_world_cam[:3, :3].astype(np.float32)
        rays[:, 3:] = cv2.transform(self.dirs_cam.reshape(-1, 1, 3), R).reshape(-1, 3)
        ans = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.threads)
        t = ans["t_hit"].numpy()
        prim = ans["primitive_ids"].numpy()
        bary = ans["primitive_uvs"].numpy()
        rgb = np.empty((N, 3), np.uint8)
        depth = np.empty(N, np.float32)
        labels = np.empty(N, np.uint8)
        # split the per-pixel work over threads (numpy and OpenCV release the GIL)
        bounds = np.linspace(0, H, self.threads + 1).astype(int) * W
        jobs = [(a, b, t, prim, bary, rgb, depth, labels) for a, b in zip(bounds[:-1], bounds[1:])]
        if self.threads > 1:
            list(self._pool().map(lambda j: self._shade(*j), jobs))
        else:
            self._shade(*jobs[0])
        return rgb.reshape(H, W, 3), depth.reshape(H, W), labels.reshape(H, W)

    def _pool(self) -> ThreadPoolExecutor:
        if self._executor is None:
            self._executor = ThreadPoolExecutor(self.threads, thread_name_prefix="sim-render")
        return self._executor

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None

    def _shade(
        self, a: int, b: int, t_all, prim_all, bary_all, rgb_out, depth_out, label_out
    ) -> None:
        """Pixels a:b (flat): label, depth, texture and light."""
        t = t_all[a:b]
        tri = np.minimum(prim_all[a:b], np.uint32(self.n_tri)).astype(np.intp)
        label_out[a:b] = np.take(self.tri_label, tri)
        depth_out[a:b] = np.where((t >= MIN_DEPTH_M) & (t <= MAX_DEPTH_M), t, np.float32(0.0))
        G = np.take(self.table, tri, axis=0)
        b1 = bary_all[a:b, 0]
        b2 = bary_all[a:b, 1]
        tu = G[:, 0] + b1 * G[:, 3] + b2 * G[:, 6]
        tv = G[:, 1] + b1 * G[:, 4] + b2 * G[:, 7]
        lt = G[:, 2] + b1 * G[:, 5] + b2 * G[:, 8]
        # mip level from the pixel footprint: frexp's exponent of depth * tpm / fx / bias
        hit = tri < self.n_tri
        _, lvl = np.frexp(np.where(hit, t, np.float32(0.0)) * G[:, 9])
        np.clip(lvl, 0, LEVELS - 1, out=lvl)
        iu = tu.astype(np.int32) >> lvl
        iv = tv.astype(np.int32) >> lvl
        mask = np.int32(TILE - 1) >> lvl
        idx = np.take(self._off, G[:, 10].astype(np.int32) + lvl)
        idx += ((iv & mask) << (TILE_BITS - lvl)) + (iu & mask)
        n = b - a
        rgba = np.take(self.atlas.texels, idx).view(np.uint8).reshape(n, 1, 4)
        light = np.clip(lt * LIGHT_ONE, 0, 255).astype(np.uint8).reshape(n, 1)
        out = cv2.multiply(
            cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB),
            cv2.cvtColor(light, cv2.COLOR_GRAY2RGB),
            scale=1.0 / LIGHT_ONE,
        ).reshape(n, 3)
        miss = np.flatnonzero(~hit)
        if len(miss):
            d = self._rays[a + miss, 3:]
            elev = np.clip(d[:, 2] / np.linalg.norm(d, axis=1), 0.0, 1.0)[:, None]
            sky = SKY_HORIZON + (SKY_ZENITH - SKY_HORIZON) * np.sqrt(elev)
            out[miss] = sky.astype(np.uint8)
        rgb_out[a:b] = out
