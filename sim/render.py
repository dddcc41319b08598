"""RGB-D + label camera by ray casting (Open3D RaycastingScene, Embree on the CPU).

One ray per pixel, directions precomputed once in the camera frame with z = 1, so the ray
parameter of a hit *is* the optical-axis depth; Embree casts every other pixel's in x and y and
those beside samples that met different triangles, the rest are interpolated on their triangle
(``_cast_coherent``). Triangle ids give the Tokaido label. Per triangle a
table holds, at its corners, the texture coordinates (planar mapping in world units, in texels)
and the baked light (sky visibility, soft sun shadows: ``sim.lighting``); the hit's barycentric
coordinates interpolate both, the texel comes from the seeded atlas at a mip level chosen from the
pixel footprint and the viewing slant. Where one ray per pixel would alias (the floor ahead, a face
seen edge-on: the footprint many texels long) a few more rays along the footprint are averaged, as
a camera pixel integrates (``GROUND_SAMPLES``, ``SLANT_SAMPLES``); depth and labels stay the pixel
centre's. The ground plane z = 0 is intersected analytically (it is
most of the rays and would be the costliest part of the cast), with its light from a baked grid.
Per pixel the work is a few dozen vectorised numpy/OpenCV operations on a few large row blocks
(``CHUNK``), spread over threads; the result does not depend on the thread count. Normals and
planar texture axes are turned into camera axes once per frame, so a pixel's dot products take
its camera ray (x, y, 1).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import open3d as o3d

from core.camera import CameraIntrinsics
from core.labels import Label
from sim.scene import GroundLight, SceneMesh
from sim.sensor import distorted_rays
from sim.textures import LEVELS, MATERIAL_INDEX, TILE, TextureAtlas

MIN_DEPTH_M = 0.2
MAX_DEPTH_M = 10.0
SKY_HORIZON = np.array([205.0, 218.0, 232.0], np.float32)
SKY_ZENITH = np.array([120.0, 160.0, 215.0], np.float32)
TILE_BITS = TILE.bit_length() - 1
TEXEL_BIAS = 65536.0
"""Added to texel coordinates so that they are positive (the tiles repeat, so it is invisible)."""
MIP_BIAS = 1.5
"""Footprint (level-0 texels per pixel) at which mip level 1 starts; level l starts at bias x 2^(l-1)."""
GROUND_SAMPLES = (1, 4)
"""Rays per pixel on the floor, across x along the image's columns (``_ground_texels``)."""
SLANT_SAMPLES = 4
"""Rays per pixel on a mesh surface seen at a grazing angle, along its footprint's long axis
(``_slant_texels``; 1: one ray)."""
SLANT_COS = 0.5
"""A surface is grazing (its pixel footprint over twice as long as wide) below this cosine of the
angle between the ray and its normal."""
CHUNK = 49152
"""Pixels shaded per block, at most (whole rows, the image split evenly): a block's work is a
few hundred numpy/OpenCV calls whatever its size, so blocks this large keep their overhead
small (a 640x480 frame: 7 blocks, ~5 % less CPU than 16384-pixel blocks), and still spread
over the threads."""
LIGHT_ROW = 1024
"""Floor points per row of the map the baked light is looked up with (``cv2.remap`` takes
maps under 32767 wide)."""
OCCLUDER_CELL = 4
"""Side (pixels) of the cells on which the floor's possible occluders are marked
(``_floor_occluders``): coarser cells mark a few more rays to cast, on a smaller grid."""
LIGHT_ONE = 128.0
"""8-bit light value meaning 'nominal' (values up to 2x are representable)."""
CAST_STRIDE = 2
"""Spacing (pixels, in x and y) of the rays Embree casts first (``_cast_coherent``): a pixel
between samples that all met the same triangle is that triangle's, its hit interpolated from
theirs; 1 casts every ray."""
NOT_CAST = np.uint32(0xFFFFFFFE)
"""Sample-grid entry of a sample that was not cast (a floor pixel, or beyond the image): it
agrees with nothing, so the pixels beside it are cast."""


def _mip_level(foot: np.ndarray) -> np.ndarray:
    """Mip level (int32) of a pixel footprint in level-0 texels (float32, ``MIP_BIAS`` folded in):
    frexp's exponent, read from the float32 bits (positive, normal after the clip)."""
    foot = np.clip(foot, np.float32(0.5), np.float32(2.0 ** (LEVELS - 1) - 1e-3))
    lvl = foot.astype(np.float32, copy=False).view(np.int32) >> 23
    lvl -= np.int32(126)
    return lvl


def _texel_index(
    offsets: np.ndarray,
    level_row: np.ndarray | np.int32,
    tu: np.ndarray,
    tv: np.ndarray,
    lvl: np.ndarray,
) -> np.ndarray:
    """Flat atlas index of the texel at (tu, tv) (level-0 texel coordinates) on mip level
    ``lvl`` of the material whose first level is ``level_row`` in ``offsets`` (in place on
    the integer coordinates: no temporaries beyond them)."""
    mask = np.int32(TILE - 1) >> lvl
    iu = tu.astype(np.int32)
    iu >>= lvl
    iu &= mask
    iv = tv.astype(np.int32)
    iv >>= lvl
    iv &= mask
    iv <<= np.int32(TILE_BITS) - lvl
    iv += iu
    iv += np.take(offsets, level_row + lvl)
    return iv


class RaycastRenderer:
    """Renders (rgb, depth_m, labels) for a camera pose; rebuild() after the scene changes."""

    def __init__(
        self,
        mesh: SceneMesh,
        atlas: TextureAtlas,
        K: CameraIntrinsics,
        threads: int = 2,
        ground_samples: tuple[int, int] = GROUND_SAMPLES,
        slant_samples: int = SLANT_SAMPLES,
        cast_stride: int = CAST_STRIDE,
    ) -> None:
        self.K = K
        if cast_stride < 1:
            raise ValueError(f"cast_stride {cast_stride}: need at least 1")
        self.cast_stride = int(cast_stride)
        su, sv = ground_samples
        if su < 1 or sv < 1:
            raise ValueError(f"ground_samples {ground_samples}: need at least one per axis")
        if slant_samples < 1:
            raise ValueError(f"slant_samples {slant_samples}: need at least one")
        # sub-pixel offsets (pixels) of a grazing surface's samples along the footprint's long axis
        self._slant_offsets = (
            np.arange(slant_samples, dtype=np.float32) + 0.5
        ) / slant_samples - 0.5
        # sub-pixel offsets of the floor's samples (a regular grid over the pixel's square)
        gu = (np.arange(su, dtype=np.float32) + 0.5) / su - 0.5
        gv = (np.arange(sv, dtype=np.float32) + 0.5) / sv - 0.5
        self._ground_offsets = np.stack(np.meshgrid(gu, gv), -1).reshape(-1, 2)
        self._ground_cache: dict[int, tuple[np.ndarray, np.ndarray, list]] = {}
        """Per row block (by its first pixel): its floor pixels, their centre's offset from the
        camera (m, for the baked light; zero-padded to whole ``LIGHT_ROW`` rows) and, for their
        samples, the offsets in texels (sample-major), the mip level, its texel mask and first
        texel (``_floor_at``)."""
        self._ground_R0 = np.eye(3, dtype=np.float32)
        """The rotation the floor was cached at."""
        self._floor_px: dict[str, np.ndarray] = {}
        """Per pixel, what a floor ray answers (``_floor_at``): t (inf: not a floor ray), up
        (not a floor ray), the label, depth and cosine of a pixel that meets the floor, or the
        sky's."""
        self.threads = max(1, int(threads))
        self._executor: ThreadPoolExecutor | None = None
        self._sky_key: tuple | None = None
        self._sky_rgb = np.zeros((0, 3), np.uint8)
        self._ground_key: tuple | None = None
        self.atlas = atlas
        # through the lens: with K.distortion each pixel's ray is its undistorted one, so the
        # image comes out distorted as the camera's and core.camera.undistort_pixels inverts it
        self.dirs_cam = distorted_rays(K)
        self._dir_x = np.ascontiguousarray(self.dirs_cam[:, 0])
        self._dir_y = np.ascontiguousarray(self.dirs_cam[:, 1])
        """Each pixel's ray in camera axes (x, y; z = 1), for the shading's per-pixel dot
        products with the frame's camera-axes normals and texture axes."""
        self._inv_norm = (1.0 / np.linalg.norm(self.dirs_cam, axis=1)).astype(np.float32)
        self._rays = np.empty((K.width * K.height, 6), np.float32)
        self.rays_cast = 0
        """How many rays the last render gave Embree."""
        self.cos_view = np.zeros(K.width * K.height, np.float32)
        """Per pixel of the last render: the cosine between its ray and the surface's normal
        (0 on the sky), for the depth sensor's grazing-angle model (``sim.sensor``)."""
        self._ray_map = np.zeros((6, 4), np.float32)
        """(origin | R) as one affine map: cv2.transform writes whole rays in one pass."""
        blocks = -(-K.width * K.height // CHUNK)
        self._step = max(1, -(-K.height // blocks)) * K.width
        """Pixels per row block (whole rows, so OpenCV sees 2-D blocks)."""
        # the image's rays on a grid of normalised image coordinates, a cell per OCCLUDER_CELL
        # pixels square (a pinhole's pixels; with distortion the cells only index rays)
        xy = self.dirs_cam[:, :2].astype(np.float64)
        self._cell_m = OCCLUDER_CELL / float(K.fx), OCCLUDER_CELL / float(K.fy)
        self._cell_lo = xy.min(0) - np.array(self._cell_m)
        cell = np.floor((xy - self._cell_lo) / self._cell_m).astype(np.int64)
        self._cells = int(cell[:, 0].max()) + 2, int(cell[:, 1].max()) + 2
        self._pixel_cell = (cell[:, 1] * self._cells[0] + cell[:, 0]).astype(np.intp)
        on_grid = np.zeros((K.height, K.width), bool)
        on_grid[:: self.cast_stride, :: self.cast_stride] = True
        self._on_grid = on_grid.ravel()
        """Per pixel: whether it is a node of the coherent cast's sample grid."""
        N = K.width * K.height
        self._hit = (np.empty(N, np.float32), np.empty(N, np.uint32), np.empty((N, 2), np.float32))
        """Per pixel of the frame: the ray parameter, primitive id and barycentric uv of its
        hit (set where the pixel's ray is cast, ``_shade`` reads only there)."""
        self.rebuild(mesh)

    def rebuild(self, mesh: SceneMesh) -> None:
        """(Re)create the ray-casting scene and the per-triangle table.

        The table has one row per cast triangle, then a row for the sky (misses) and one for the
        ground plane, which is intersected analytically (z = 0) rather than by Embree.
        """
        self.mesh = mesh
        keep = (
            ~mesh.ground
            if len(mesh.ground) == len(mesh.triangles)
            else np.ones(len(mesh.triangles), bool)
        )
        tris = mesh.triangles[keep]
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(tris, dtype=np.uint32)),
        )
        T = len(tris)
        self.n_tri = T
        self.sky_row, self.ground_row = T, T + 1
        materials = mesh.materials[keep]
        ground_mat = MATERIAL_INDEX["asphalt"]
        if np.any(~keep):
            ground_mat = int(mesh.materials[~keep][0])
        self.tri_label = np.concatenate([mesh.labels[keep], [0, Label.NONBRIDGE]]).astype(np.uint8)
        tpm = self.atlas.texels_per_m[materials].astype(np.float64)
        v = mesh.vertices.astype(np.float64)[tris]  # (T, 3 corners, 3)
        ax = mesh.uv_axes[keep].astype(np.float64)
        tu = (np.einsum("tcj,tj->tc", v, ax[:, 0:3]) + ax[:, 3:4]) * tpm[:, None] + TEXEL_BIAS
        tv = (np.einsum("tcj,tj->tc", v, ax[:, 4:7]) + ax[:, 7:8]) * tpm[:, None] + TEXEL_BIAS
        light = mesh.corner_light[keep].astype(np.float64)
        attr = np.stack([tu, tv, light], -1)  # (T, corner, attr)
        table = np.zeros((T + 2, 20), np.float64)
        table[:T, 0:3] = attr[:, 0]
        table[:T, 3:6] = attr[:, 1] - attr[:, 0]
        table[:T, 6:9] = attr[:, 2] - attr[:, 0]
        # pixel footprint in level-0 texels = depth * tpm / fx; level l covers [2^(l-1), 2^l)
        table[:T, 9] = tpm / self.K.fx / MIP_BIAS
        table[:T, 10] = materials * LEVELS
        self.ground_tpm = float(self.atlas.texels_per_m[ground_mat])
        table[T + 1, 9] = self.ground_tpm / self.K.fx / MIP_BIAS
        table[T + 1, 10] = ground_mat * LEVELS
        # unit normals, for the slant of the surface in the pixel footprint
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        table[:T, 11:14] = n / (np.linalg.norm(n, axis=1, keepdims=True) + 1e-12)
        table[T + 1, 13] = 1.0
        # texel coordinates per metre of world position (the planar mapping's axes)
        table[:T, 14:17] = ax[:, 0:3] * tpm[:, None]
        table[:T, 17:20] = ax[:, 4:7] * tpm[:, None]
        self.table = np.ascontiguousarray(table.astype(np.float32))
        self._table_shade = np.ascontiguousarray(self.table[:, :14].T)
        """The columns every pixel needs (texture, light, mip, material, normal) as rows, so a
        gather gives each its own contiguous array; the normal is in camera axes, rewritten per
        frame (``_frame_axes``)."""
        self._axes_w = np.ascontiguousarray(self.table[:, 11:20].reshape(-1, 3, 3))
        """Per row: the unit normal and the two planar texture axes, in world axes."""
        self._table_slant = np.zeros((6, T + 2), np.float32)
        """Per table row (a column here), this frame: the planar texture axes in camera axes
        (``_frame_axes``), gathered only for the grazing pixels."""
        self._off = self.atlas.offsets.ravel().astype(np.int32)
        corners = mesh.vertices.astype(np.float64)[tris]  # (T, 3, 3) world
        self._tri_corners = corners
        self._tri_zmin = corners[:, :, 2].min(1)
        gl = mesh.ground_light
        if gl is None:
            gl = GroundLight((0.0, 0.0), 1.0, np.ones((1, 1), np.float32))
        self.ground_light = gl

    def render(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB (H,W,3) uint8, depth (H,W) float32 metres (0 invalid), labels (H,W) uint8."""
        K = self.K
        H, W = K.height, K.width
        N = H * W
        origin = T_world_cam[:3, 3].astype(np.float32)
        R = T_world_cam[:3, :3].astype(np.float32)
        floor = self._floor(float(origin[2]), R)
        # Embree sees only the rays whose answer can differ from the analytic floor's: those
        # that do not go down, and the floor rays some low triangle's image covers
        self.rays_cast = 0
        to_cast = floor["up"] | self._floor_occluders(origin, R)
        cast = np.flatnonzero(to_cast)
        self._frame_axes(R)
        if self.cast_stride > 1:
            hit = self._cast_coherent(to_cast, origin, R)
        else:
            hit = self._hit
            for a, b in zip(hit, self._cast(cast, origin, R)):
                a[cast] = b
        step = self._step
        rgb = np.empty((N, 3), np.uint8)
        depth = np.empty(N, np.float32)
        labels = np.empty(N, np.uint8)
        # per-pixel work in cache-sized row blocks, spread over threads (numpy/OpenCV drop the
        # GIL); a block's cast rays are one slice of the (sorted) cast list
        starts = range(0, N, step)
        bounds = np.searchsorted(cast, np.append(np.asarray(starts), N))
        sky = self._sky(R)
        jobs = [
            (a, min(a + step, N), int(bounds[i]), int(bounds[i + 1])) for i, a in enumerate(starts)
        ]
        # the blocks with the most cast (mesh) rays, the costliest to shade, first: the threads
        # then finish together rather than one of them on a last heavy block
        jobs.sort(key=lambda j: j[2] - j[3])

        def shade(j: tuple[int, int, int, int]) -> None:
            self._shade(*j, origin, R, sky, floor, cast, hit, rgb, depth, labels)

        self._run(shade, jobs)
        return rgb.reshape(H, W, 3), depth.reshape(H, W), labels.reshape(H, W)

    def _cast(
        self, pixels: np.ndarray, origin: np.ndarray, R: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Embree's (t, primitive id, barycentric uv) for the rays of ``pixels`` (flat)."""
        n = len(pixels)
        self.rays_cast += n
        # each ray = (origin, R @ dir): an affine map of the camera-frame direction, computed by
        # cv2.transform straight into the ray buffer, in blocks over the threads
        m = self._ray_map
        m[0:3, 3] = origin
        m[3:6, 0:3] = R
        step = self._step
        rays = self._rays[:n]
        out = rays.reshape(-1, 1, 6)

        def build(c: int) -> None:
            dirs = np.take(self.dirs_cam, pixels[c : c + step], axis=0).reshape(-1, 1, 3)
            cv2.transform(dirs, m, out[c : c + step])

        self._run(build, range(0, n, step))
        ans = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.threads)
        return ans["t_hit"].numpy(), ans["primitive_ids"].numpy(), ans["primitive_uvs"].numpy()

    def _cast_coherent(
        self, to_cast: np.ndarray, origin: np.ndarray, R: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per pixel, what ``_cast`` answers for the rays of the pixels ``to_cast`` (N,) bool,
        with Embree casting only the rays on the sample grid (every ``cast_stride`` pixels in
        x and y) and those beside samples that disagree.

        On a plane, a ray (x, y, 1) (camera axes) meets it at a ray parameter t with 1 / t
        affine in (x, y), and the barycentric coordinates over t, u / t and v / t, too. A cell
        of the grid whose four corner samples met the same triangle (or all missed) is that
        triangle's inside: through a pinhole a pixel's ray in the cell is a positive
        combination of the corners' rays, so it meets the triangle's plane at a convex
        combination of their hits, inside the (convex) triangle, and the bilinear
        interpolation of the corners' 1 / t, u / t, v / t gives its values exactly (an affine
        function's). A pixel that only such cells hold (two, on a side two cells share) takes
        them; the lens moves a pixel's ray off the corners' bilinear mean by at most 0.0023
        px at 640x480 (``TurtleBot3Spec.camera_distortion``), so such a pixel shows that much
        beside its own point. The rest are cast. What this can miss is geometry that meets no
        sample and comes before the triangle: an image narrower than ``cast_stride`` pixels
        across (a post 2 px wide covers a sample in every row of samples it crosses).
        """
        s = self.cast_stride
        H, W = self.K.height, self.K.width
        t_px, prim_px, uv_px = self._hit
        hn, wn = (H - 1) // s + 2, (W - 1) // s + 2
        # the samples on the node grid (a row and column more, never cast): the primitive id,
        # and 1 / t, u / t, v / t (0 where the ray met nothing)
        ni, nj = np.nonzero(to_cast.reshape(H, W)[::s, ::s])
        first = ni * (s * W) + nj * s
        node = ni * wn + nj
        t1, p1, uv1 = self._cast(first, origin, R)
        g = np.full((hn, wn), NOT_CAST, np.uint32)
        g.ravel()[node] = p1
        f_flat = np.zeros((3, hn * wn), np.float32)
        w1 = np.float32(1.0) / t1
        f_flat[0, node] = w1
        f_flat[1, node] = uv1[:, 0] * w1
        f_flat[2, node] = uv1[:, 1] * w1
        f = f_flat.reshape(3, hn, wn)
        # cells whose four corners agree, on a grid padded by a row and column that do not
        k = g[:-1, :-1]
        same = np.zeros((hn, wn), bool)
        same[1:, 1:] = (k == g[:-1, 1:]) & (k == g[1:, :-1]) & (k == g[1:, 1:]) & (k != NOT_CAST)
        done = self._on_grid.reshape(H, W).copy()
        t_img, p_img = t_px.reshape(H, W), prim_px.reshape(H, W)
        uv_img = uv_px.reshape(H, W, 2)
        uv_flat = uv_px.view(np.uint64).reshape(-1)  # a pixel's (u, v) as one element

        def offset(ab: tuple[int, int]) -> None:
            """The pixels at offset (a, b) in their cell: rows a, a + s, ... and columns b,
            b + s, ..., interpolated from their cell's corners (the nodes from (i, j) to
            (i + 1, j + 1), weights a / s and b / s); held by cell i (padded: i + 1) inside, by
            cells i - 1 and i on a side (a = 0). Or (0, 0): the samples' own hits."""
            a, b = ab
            if a == 0 and b == 0:
                t_px[first], prim_px[first] = t1, p1
                uv_flat[first] = np.ascontiguousarray(uv1).view(np.uint64).reshape(-1)
                return
            nr, nc = len(range(a, H, s)), len(range(b, W, s))
            rows = [(0, 1.0 - a / s), (1, a / s)] if a else [(0, 1.0)]
            cols = [(0, 1.0 - b / s), (1, b / s)] if b else [(0, 1.0)]
            views = [f[:, i : i + nr, j : j + nc] for i, _ in rows for j, _ in cols]
            weights = [np.float32(wr * wc) for _, wr in rows for _, wc in cols]
            if len(set(weights)) == 1:  # equal weights (s = 2): sum, then scale once
                acc = views[0] + views[1] if len(views) > 1 else views[0].copy()
                for v in views[2:]:
                    acc += v
                acc *= weights[0]
            else:
                acc = views[0] * weights[0]
                for v, w in zip(views[1:], weights[1:]):
                    acc += v * w
            ok = done[a::s, b::s]
            ok[:] = True
            for i in (1,) if a else (0, 1):
                for j in (1,) if b else (0, 1):
                    ok &= same[i : i + nr, j : j + nc]
            with np.errstate(divide="ignore", invalid="ignore"):  # a miss: 1 / 0, 0 * inf
                tt = np.divide(np.float32(1.0), acc[0], out=t_img[a::s, b::s])
                np.multiply(acc[1], tt, out=uv_img[a::s, b::s, 0])
                np.multiply(acc[2], tt, out=uv_img[a::s, b::s, 1])
            p_img[a::s, b::s] = g[:nr, :nc]

        # the offsets write disjoint pixels: spread over the threads
        self._run(offset, [(a, b) for a in range(s) for b in range(s)])
        again = np.flatnonzero(to_cast & ~done.ravel())
        if len(again):
            t2, p2, uv2 = self._cast(again, origin, R)
            t_px[again], prim_px[again] = t2, p2
            uv_flat[again] = np.ascontiguousarray(uv2).view(np.uint64).reshape(-1)
        return self._hit

    def _frame_axes(self, R: np.ndarray) -> None:
        """This frame's normals and planar texture axes in camera axes (v_c = R^T v_w, for
        every table row at once), so that a pixel's dot products with them take its ray in
        camera axes, (x, y, 1), a table read instead of a world ray per pixel."""
        w = self._axes_w
        c = w[..., 0:1] * R[0] + w[..., 1:2] * R[1] + w[..., 2:3] * R[2]  # (rows, 3 vectors, 3)
        self._table_shade[11:14] = c[:, 0].T
        self._table_slant[:] = c[:, 1:3].reshape(-1, 6).T

    def _run(self, fn, items) -> None:
        """``fn`` over ``items``, on the pool when there are threads."""
        if self.threads > 1:
            list(self._pool().map(fn, items))
        else:
            for x in items:
                fn(x)

    def _ground_texels(self, a: int, o: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The floor pixels of the row block starting at pixel ``a`` (block indices) and their
        (M,) packed RGBA floor colour: the mean of ``ground_samples`` rays spread over each pixel,
        each read at the mip level of its share of the footprint (occluded ones too: the mesh
        shading overwrites them).

        A camera pixel integrates the light over its footprint; one ray per pixel does not, and on
        the floor ahead (seen at a grazing angle, the footprint many texels long) it aliases: the
        pattern a frame shows there is a beat of texture and pixel grid that slides with the
        camera. Keypoints on it move as if they lay farther than the floor, and SLAM measured the
        distance driven 0.25-0.33 % short on the survey (``benchmarks/slam.py --part scale``).
        Where each sample meets the floor, relative to the camera, depends only on the camera's
        height and tilt (cached in ``_floor_at``); a frame turns those offsets by its yaw
        and moves them by its position: one affine map of the texel coordinates (cv2.transform).
        """
        pix, _, groups = self._ground_cache[a]
        rgba = np.empty(len(pix), np.uint32)
        if len(pix) == 0:
            return pix, rgba
        # the frame's rotation is R = Rz(psi) R0 (same height and tilt): Rz = R R0^T
        Rz = R @ self._ground_R0.T
        c, s = float(Rz[0, 0]), float(Rz[1, 0])
        tpm = self.ground_tpm
        au, av = float(o[0]) * tpm + TEXEL_BIAS, float(o[1]) * tpm + TEXEL_BIAS
        for lvl, sel, P, base in groups:
            # the offsets were scaled to this level's texels; so is the frame's translation
            k = 0.5**lvl
            m = np.array([[c, -s, au * k], [s, c, av * k]])
            uv = cv2.transform(P, m).astype(np.int32).reshape(-1, len(sel), 2)  # (S, M, 2)
            uv &= np.int32((TILE >> lvl) - 1)
            idx = uv[..., 1] << np.int32(TILE_BITS - lvl)
            idx += uv[..., 0]
            idx += base
            rgba[sel] = self._mean_texels(idx)
        return pix, rgba

    def _mean_texels(self, idx: np.ndarray) -> np.ndarray:
        """(M,) packed RGBA (uint32, as the atlas): the rounded mean over axis 0 of the atlas
        texels at ``idx`` (S, M: sample-major, so each sample's texels are one contiguous row).

        For a power-of-two S the four channels are summed two at a time in the 16-bit halves of
        the packed uint32 texels (bytes 0 and 2, then 1 and 3: no carry crosses a half for
        S <= 128) and divided by a shift: the same numbers as a per-channel mean, without
        unpacking S x M x 4 bytes for a reduction; in place, into two sums and one scratch row."""
        S = idx.shape[0]
        texels = np.take(self.atlas.texels, idx)
        if S & (S - 1) or S > 128:
            b = texels.view(np.uint8).reshape(S, -1, 4)
            mean = ((b.sum(axis=0, dtype=np.uint32) + S // 2) // S).astype(np.uint8)
            return np.ascontiguousarray(mean).view(np.uint32).ravel()
        mask = np.uint32(0x00FF00FF)
        eight = np.uint32(8)
        lo = texels[0] & mask
        hi = texels[0] >> eight
        hi &= mask
        tmp = np.empty_like(lo)
        for k in range(1, S):
            np.bitwise_and(texels[k], mask, out=tmp)
            lo += tmp
            np.right_shift(texels[k], eight, out=tmp)
            tmp &= mask
            hi += tmp
        shift = np.uint32(S.bit_length() - 1)
        half = np.uint32((S // 2) * 0x00010001)
        for x in (lo, hi):
            x += half
            x >>= shift
            x &= mask
        hi <<= eight
        lo |= hi
        return lo

    def _slant_texels(
        self,
        x: np.ndarray,
        y: np.ndarray,
        t: np.ndarray,
        G: np.ndarray,
        A: np.ndarray,
        cos: np.ndarray,
        tu: np.ndarray,
        tv: np.ndarray,
    ) -> np.ndarray:
        """(M,) packed RGBA colour of grazing mesh pixels (their rays in camera axes ``(x, y, 1)``,
        depth ``t``, shading table columns ``G`` (14, M) and slant table columns ``A`` (6, M) of
        this frame, cosine to the normal ``cos``, the centre ray's texel coordinates ``tu``,
        ``tv``): the mean of ``slant_samples`` rays along each pixel's footprint's long axis,
        met with the surface's plane, each at the mip level of its share.

        The floor's reason (``_ground_texels``) holds for any surface seen edge-on: a column face
        beside the view, 6 m ahead at 10 degrees, is a few pixels wide and many texels long, and
        with one ray its pattern slides across those pixels as the camera drives past (tracking
        from known starts turned by 0.50 degrees per metre there with one ray, 0.42 with the
        samples). The long axis, in the image, is the direction in which depth on the plane
        changes fastest.
        """
        K = self.K
        fx, fy = np.float32(K.fx), np.float32(K.fy)
        n0, n1, n2 = G[11], G[12], G[13]  # the normal in camera axes
        au, av = n0 / fx, n1 / fy
        norm = np.sqrt(au * au + av * av) + np.float32(1e-12)
        # e = (ea, eb, 0): the camera-axes direction of one pixel along the long axis
        ea, eb = au / (norm * fx), av / (norm * fy)
        off = self._slant_offsets[:, None]  # (S, 1) pixels
        S = off.shape[0]
        # sample s's ray is the centre's w = (x, y, 1) plus off_s e; it meets the plane through
        # the centre's hit t w (t is the optical depth) at t r_s, with r_s = n.w / (n.w + off_s
        # n.e); its texel coordinates move from the centre's by t ((r_s - 1) w + r_s off_s e) .
        # axes: dot products per pixel, then (S, M) arithmetic
        nw = x * n0 + y * n1 + n2
        den = nw + off * (ea * n0 + eb * n1)
        ok = np.abs(den) > np.float32(1e-6)
        r = np.divide(nw, den, out=np.ones_like(den), where=ok)
        # a sample that would run off towards the plane's horizon keeps the centre's point
        r[(r <= 0) | (r >= np.float32(4.0))] = 1.0
        ro = r * off
        r -= np.float32(1.0)

        def moved(c: np.ndarray, a: np.ndarray) -> np.ndarray:
            """(S, M) texel coordinates of the samples, the centre's ``c`` moved along axis ``a``."""
            out = r * (t * (x * a[0] + y * a[1] + a[2]))
            out += ro * (t * (ea * a[0] + eb * a[1]))
            out += c
            return out

        su, sv = moved(tu, A[0:3]), moved(tv, A[3:6])
        foot = t * G[9] / np.sqrt(cos * np.float32(S))
        return self._mean_texels(
            _texel_index(self._off, G[10].astype(np.int32), su, sv, _mip_level(foot))
        )

    def _floor_at(self, height: float, R: np.ndarray) -> None:
        """Cache what the floor z = 0 gives each pixel at this camera height and tilt (the key
        of ``_floor``): the ray parameter, label, depth and cosine where the ray goes down,
        where the centre and each sample meet the floor (x, y offsets from the camera, world
        axes at this rotation) and the samples' mip level."""
        K = self.K
        d = self.dirs_cam  # (N, 3), z = 1
        dz = d @ R[2]
        down_c = dz < 0
        tg = np.where(down_c, np.float32(-height) / np.where(down_c, dz, -1.0), np.inf)
        tg = tg.astype(np.float32)
        floor = np.isfinite(tg)
        cos_c = np.abs(dz) * self._inv_norm
        ok = floor & (tg >= MIN_DEPTH_M) & (tg <= MAX_DEPTH_M)
        self._floor_px = {
            "t": tg,
            "up": ~floor,
            "labels": np.where(floor, np.uint8(Label.NONBRIDGE), np.uint8(0)).astype(np.uint8),
            "depth": np.where(ok, tg, np.float32(0.0)).astype(np.float32),
            "cos": np.where(floor, cos_c, np.float32(0.0)).astype(np.float32),
        }
        off = self._ground_offsets  # (S, 2) pixels
        step = np.zeros((len(off), 3), np.float32)  # each sample's offset in camera directions
        step[:, 0] = off[:, 0] / np.float32(K.fx)
        step[:, 1] = off[:, 1] / np.float32(K.fy)
        ds = d[:, None, :] + step[None]
        w = ds @ R.T  # (N, S, 3) world directions
        down = w[..., 2] < -1e-6
        # samples that miss the floor (at the horizon) take the pixel centre's point
        tc = np.where(floor, tg, 0.0).astype(np.float32)
        ts = np.where(down, np.float32(-height) / np.where(down, w[..., 2], -1.0), tc[:, None])
        P = (ts[..., None] * w[..., :2]).astype(np.float32)
        centre = (tc[:, None] * (d @ R.T)[:, :2]).astype(np.float32)
        cos = np.maximum(cos_c, np.float32(0.02))
        # a sample covers 1/S of the pixel: its footprint's sides shrink by sqrt(S)
        foot = tc * self.table[self.ground_row, 9] / np.sqrt(cos * np.float32(len(off)))
        lvl = _mip_level(foot)
        row = int(self.table[self.ground_row, 10])
        self._ground_cache = {}
        for a in range(0, len(d), self._step):
            pix = np.flatnonzero(floor[a : a + self._step])
            q = a + pix
            groups = []  # per mip level: its pixels (of pix), their offsets in its texels
            for lv in np.unique(lvl[q]):
                sel = np.flatnonzero(lvl[q] == lv)
                scale = np.float32(self.ground_tpm * 0.5 ** int(lv))
                # sample-major (S, M): each sample's texels come out as one contiguous row
                Pl = np.ascontiguousarray((P[q[sel]] * scale).transpose(1, 0, 2)).reshape(-1, 1, 2)
                groups.append((int(lv), sel, Pl, np.int32(self._off[row + int(lv)])))
            # the centres padded to whole rows of the light's lookup map (``_floor_light``)
            cq = np.zeros((-(-len(q) // LIGHT_ROW) * LIGHT_ROW, 2), np.float32)
            cq[: len(q)] = centre[q]
            self._ground_cache[a] = (pix, cq.reshape(-1, 1, 2), groups)
        self._ground_R0 = R.astype(np.float32).copy()

    def _floor_occluders(self, o: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(N,) bool: pixels whose floor ray a mesh triangle might stop before the floor.

        A ray going down from the camera at height h meets the floor z = 0 after a segment
        that lies in 0 <= z <= h: only triangles reaching below h can come first on it, and
        only within their image. So each such triangle's image is bounded (its corners in
        front of the camera and its edges' crossings of a plane just in front, projected:
        a box of normalised image coordinates, one cell wider each way than the float32 cast
        could stray) and the boxes are marked on the cell grid. Rays outside every box meet
        the floor first, as Embree would have found; the rest are cast. Geometry nearer than
        0.1 mm to the optical centre (inside the robot) is not bounded.
        """
        h = float(o[2])
        low = self._tri_corners[self._tri_zmin <= h + 1e-3]
        nx, ny = self._cells
        if len(low) == 0:
            return np.zeros(len(self._pixel_cell), bool)
        pc = (low - o.astype(np.float64)) @ R.astype(np.float64)  # (M, 3, 3) camera frame
        eps = 1e-4
        z = pc[..., 2]
        nxt = np.roll(pc, -1, axis=1)  # edges 0-1, 1-2, 2-0
        zn = nxt[..., 2]
        crosses = (z - eps) * (zn - eps) < 0
        s = np.where(crosses, (eps - z) / np.where(crosses, zn - z, 1.0), 0.0)
        pts = np.concatenate([pc, pc + s[..., None] * (nxt - pc)], axis=1)  # (M, 6, 3)
        ok = np.concatenate([z >= eps, crosses], axis=1)
        zz = np.maximum(pts[..., 2], eps)
        cell_x, cell_y = self._cell_m
        gx = (pts[..., 0] / zz - self._cell_lo[0]) / cell_x
        gy = (pts[..., 1] / zz - self._cell_lo[1]) / cell_y
        big = 1e9
        x0 = np.floor(np.where(ok, gx, big).min(1)) - 1
        x1 = np.floor(np.where(ok, gx, -big).max(1)) + 1
        y0 = np.floor(np.where(ok, gy, big).min(1)) - 1
        y1 = np.floor(np.where(ok, gy, -big).max(1)) + 1
        seen = ok.any(1) & (x1 >= 0) & (x0 <= nx - 1) & (y1 >= 0) & (y0 <= ny - 1)
        if not seen.any():
            return np.zeros(len(self._pixel_cell), bool)
        x0, x1 = (np.clip(a[seen], 0, nx - 1).astype(np.intp) for a in (x0, x1))
        y0, y1 = (np.clip(a[seen], 0, ny - 1).astype(np.intp) for a in (y0, y1))
        # the boxes as a 2-D difference array: +1/-1 at their corners, summed up
        d = np.zeros((ny + 1, nx + 1), np.int32)
        np.add.at(d, (y0, x0), 1)
        np.add.at(d, (y0, x1 + 1), -1)
        np.add.at(d, (y1 + 1, x0), -1)
        np.add.at(d, (y1 + 1, x1 + 1), 1)
        covered = np.cumsum(np.cumsum(d, axis=0), axis=1)[:ny, :nx].ravel() > 0
        return np.take(covered, self._pixel_cell)

    def _pool(self) -> ThreadPoolExecutor:
        if self._executor is None:
            self._executor = ThreadPoolExecutor(self.threads, thread_name_prefix="sim-render")
        return self._executor

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None

    def _sky(self, R: np.ndarray) -> np.ndarray:
        """(N, 3) uint8 sky colour per pixel; depends only on the camera's tilt, so it is cached."""
        key = tuple(np.round(R[2], 6))
        if self._sky_key != key:
            dz = self.dirs_cam @ R[2].astype(np.float32)
            elev = np.clip(dz / np.linalg.norm(self.dirs_cam, axis=1), 0.0, 1.0)[:, None]
            self._sky_rgb = (SKY_HORIZON + (SKY_ZENITH - SKY_HORIZON) * np.sqrt(elev)).astype(
                np.uint8
            )
            self._sky_key = key
        return self._sky_rgb

    def _floor(self, height: float, R: np.ndarray) -> dict[str, np.ndarray]:
        """What the floor gives each pixel (``_floor_at``). It depends only on the camera's
        height and tilt, which a robot on a flat floor keeps, so it is cached like the sky."""
        key = (round(height, 6), *np.round(R[2], 6))
        if self._ground_key != key:
            self._floor_at(height, R)
            self._ground_key = key
        return self._floor_px

    def _shade(
        self,
        a: int,
        b: int,
        ca: int,
        cb: int,
        o: np.ndarray,
        R: np.ndarray,
        sky: np.ndarray,
        floor: dict[str, np.ndarray],
        cast: np.ndarray,
        hit: tuple[np.ndarray, np.ndarray, np.ndarray],
        rgb_out: np.ndarray,
        depth_out: np.ndarray,
        label_out: np.ndarray,
    ) -> None:
        """Pixels a:b (flat), whose cast rays are ca:cb of ``cast`` (their hits in ``hit``,
        per pixel of the frame): floor, label, depth, texture and light.

        Every pixel starts as the floor's (or the sky's) answer, cached; the cast rays that
        met a triangle nearer than the floor (or no floor) overwrite theirs. Mesh and floor
        pixels are shaded apart, each on its own compressed subset: a floor pixel's colour
        comes from its samples and its light from the baked grid, so the mesh interpolation
        would be wasted on it (and the reverse)."""
        n = b - a
        shape2d = (n // self.K.width, self.K.width)
        pix = cast[ca:cb] - a  # block pixels of the cast rays
        t = np.take(hit[0][a:b], pix)
        tf = np.take(floor["t"][a:b], pix)
        met = np.isfinite(t)
        # a triangle is seen where it is met no farther than the floor (ties: the triangle)
        m_sel = np.flatnonzero(met & (t <= tf))
        sky_sel = np.flatnonzero(~met & ~np.isfinite(tf))
        m_idx = pix[m_sel]
        tri = np.take(hit[1][a:b], m_idx).astype(np.intp)
        tm = np.take(t, m_sel)
        labels = label_out[a:b]
        labels[:] = floor["labels"][a:b]
        labels[m_idx] = np.take(self.tri_label, tri)
        depth = depth_out[a:b]
        depth[:] = floor["depth"][a:b]
        depth[m_idx] = np.where((tm >= MIN_DEPTH_M) & (tm <= MAX_DEPTH_M), tm, np.float32(0.0))
        cos_view = self.cos_view[a:b]
        cos_view[:] = floor["cos"][a:b]
        rgba = np.zeros(n, np.uint32)  # packed RGBA texels
        lt = np.zeros(n, np.float32)
        # the floor, at every floor pixel (those a triangle hides are overwritten below)
        f_idx, f_rgba = self._ground_texels(a, o, R)
        if len(f_idx) == n:  # a block of floor rays only
            rgba[:] = f_rgba
            lt[:] = self._floor_light(a, o, R)
        elif len(f_idx):
            rgba[f_idx] = f_rgba
            lt[f_idx] = self._floor_light(a, o, R)
        if len(m_idx):
            G = np.take(self._table_shade, tri, axis=1)  # (14, M)
            # (u, v) gathered as one 8-byte element per pixel
            bary = np.take(hit[2][a:b].view(np.uint64).reshape(-1), m_idx)
            bary = bary.view(np.float32).reshape(-1, 2)
            b1, b2 = bary[:, 0], bary[:, 1]
            tu = G[0] + b1 * G[3] + b2 * G[6]
            tv = G[1] + b1 * G[4] + b2 * G[7]
            lt[m_idx] = G[2] + b1 * G[5] + b2 * G[8]
            # mip level from the pixel footprint: frexp's exponent of depth * tpm / fx / bias ...
            # ... grown by 1/sqrt(cos) of the viewing angle: between the footprint's two axes, so
            # grazing views (the floor ahead) neither shimmer nor blur away
            # (the ray in camera axes is (x, y, 1), the normal this frame's in camera axes)
            x, y = np.take(self._dir_x[a:b], m_idx), np.take(self._dir_y[a:b], m_idx)
            dn = np.abs(x * G[11] + y * G[12] + G[13])
            cos = dn * np.take(self._inv_norm[a:b], m_idx)
            cos_view[m_idx] = cos
            cos = np.maximum(cos, np.float32(0.02))
            # one texel at the centre, or (grazing) the mean of the slant samples over it: the
            # centre's texel is read for every mesh pixel, cheaper than first gathering the
            # non-grazing ones' seven arrays
            lvl = _mip_level(tm * G[9] / np.sqrt(cos))
            idx = _texel_index(self._off, G[10].astype(np.int32), tu, tv, lvl)
            rgba[m_idx] = np.take(self.atlas.texels, idx)
            if len(self._slant_offsets) > 1:
                s_sel = np.flatnonzero(cos < np.float32(SLANT_COS))
                if len(s_sel):
                    A = np.take(self._table_slant, tri[s_sel], axis=1)
                    rgba[m_idx[s_sel]] = self._slant_texels(
                        x[s_sel],
                        y[s_sel],
                        tm[s_sel],
                        G[:, s_sel],
                        A,
                        cos[s_sel],
                        tu[s_sel],
                        tv[s_sel],
                    )
        lt *= np.float32(LIGHT_ONE)
        light = np.clip(lt, 0, 255, out=lt).astype(np.uint8).reshape(shape2d)
        out = cv2.multiply(
            cv2.cvtColor(rgba.view(np.uint8).reshape(*shape2d, 4), cv2.COLOR_RGBA2RGB),
            cv2.cvtColor(light, cv2.COLOR_GRAY2RGB),
            scale=1.0 / LIGHT_ONE,
        ).reshape(n, 3)
        if len(sky_sel):
            miss = pix[sky_sel]
            out[miss] = sky[a + miss]
        rgb_out[a:b] = out

    def _floor_light(self, a: int, o: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The baked light at the floor pixels of the row block at ``a`` (bilinear in the
        grid): their floor points are the cached centre offsets turned by the frame's yaw and
        moved by its position, one affine map into grid coordinates."""
        _, centre, *_ = self._ground_cache[a]
        gl = self.ground_light
        Rz = R @ self._ground_R0.T
        c, s = float(Rz[0, 0]), float(Rz[1, 0])
        inv = 1.0 / gl.res_m
        m = np.array(
            [
                [c * inv, -s * inv, (float(o[0]) - gl.origin_xy[0]) * inv],
                [s * inv, c * inv, (float(o[1]) - gl.origin_xy[1]) * inv],
            ]
        )
        xy = cv2.transform(centre, m).reshape(-1, LIGHT_ROW, 2)
        light = cv2.remap(  # type: ignore[call-overload]
            gl.light, xy, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        return light.reshape(-1)[: len(self._ground_cache[a][0])]
