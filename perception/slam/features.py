"""ORB keypoints with a scale pyramid, grid bucketing and depth lookup."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from perception.slam.types import SlamParams


@dataclass(frozen=True, eq=False)
class Features:
    """Keypoints of one frame."""

    uv: np.ndarray
    """(N, 2) float64 pixel coordinates (u, v)."""
    octave: np.ndarray
    """(N,) int pyramid level."""
    desc: np.ndarray
    """(N, 32) uint8 ORB descriptors."""
    depth_m: np.ndarray
    """(N,) float64 depth at the keypoint, 0 where invalid (missing, out of range, on an edge)."""
    image_uv: np.ndarray | None = None
    """(N, 2) where the keypoints are in the image when ``uv`` holds their undistorted pinhole
    positions (a camera with lens distortion); None: ``uv`` is both."""

    def __len__(self) -> int:
        return len(self.uv)


def level_zero_uv(
    uv: np.ndarray, octave: np.ndarray, shape_hw: tuple[int, int], scale_factor: float
) -> np.ndarray:
    """(N, 2) OpenCV ORB keypoint positions moved to where they are in the full image.

    OpenCV reports a keypoint found on pyramid level L at its level coordinates times
    ``scale_factor ** L``, but the level image is a ``cv2.resize`` (pixel centres map as
    x0 = (xL + 0.5) * W / W_L - 0.5, W_L = round(W / s)), so the reported positions are off by
    0.5 (s - 1) px up and left (0.1 px on level 1, 1.3 px on level 7) plus the rounding of W_L
    times the position (checked against level 0 of the resized image: exact after this
    correction, ``tests/perception/slam/test_geometry.py``). A bias that grows with the
    level shifts a map point between the frame that made it and a frame that sees it larger or
    smaller — a rotation per generation of points, i.e. a yaw drift even with exact wheel
    odometry."""
    uv = np.asarray(uv, dtype=np.float64)
    if not uv.size:
        return uv.reshape(0, 2)
    h, w = shape_hw
    s = np.power(float(scale_factor), np.asarray(octave, dtype=np.float64))
    w_l = np.maximum(np.round(w / s), 1.0)
    h_l = np.maximum(np.round(h / s), 1.0)
    u = (uv[:, 0] / s + 0.5) * (w / w_l) - 0.5
    v = (uv[:, 1] / s + 0.5) * (h / h_l) - 0.5
    return np.stack([u, v], axis=1)


def keypoint_arrays(kps: Sequence[cv2.KeyPoint]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N,) int64 pyramid levels, (N, 2) float64 positions and (N,) float64 responses of OpenCV
    keypoints (positions through ``cv2.KeyPoint_convert``: a Python loop over 1500 keypoints'
    ``pt`` tuples costs milliseconds per frame)."""
    n = len(kps)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0)
    octave = np.fromiter((k.octave for k in kps), np.int64, n)
    response = np.fromiter((k.response for k in kps), np.float64, n)
    uv = cv2.KeyPoint_convert(kps).astype(np.float64).reshape(n, 2)  # type: ignore[attr-defined]
    return octave, uv, response


def make_orb(params: SlamParams) -> cv2.ORB:
    return cv2.ORB_create(  # type: ignore[attr-defined]
        nfeatures=params.n_detect,
        scaleFactor=params.scale_factor,
        nlevels=params.n_levels,
        edgeThreshold=19,
        patchSize=19,
        fastThreshold=params.fast_threshold,
    )


def bucket(
    uv: np.ndarray, response: np.ndarray, shape: tuple[int, int], cell_px: int, n_keep: int
) -> np.ndarray:
    """Indices of at most ``n_keep`` keypoints spread over a grid: the strongest per cell first.

    Each cell gets the same quota; cells with fewer corners leave their share to the others, so
    weakly textured regions still contribute while strong ones cannot take every slot.
    """
    n = len(uv)
    if n <= n_keep:
        return np.arange(n)
    h, w = shape
    gw = max(1, int(np.ceil(w / cell_px)))
    cell = (uv[:, 1] // cell_px).astype(np.int64) * gw + (uv[:, 0] // cell_px).astype(np.int64)
    order = np.lexsort((-response, cell))
    cell_sorted = cell[order]
    starts = np.r_[0, np.flatnonzero(np.diff(cell_sorted)) + 1]
    rank = np.arange(n) - np.repeat(starts, np.diff(np.r_[starts, n]))
    # keep ranks round by round: all rank-0 keypoints, then rank-1, ... until n_keep
    by_rank = np.lexsort((-response[order], rank))
    return np.sort(order[by_rank[:n_keep]])


def lookup_depth(depth_m: np.ndarray, uv: np.ndarray, params: SlamParams) -> np.ndarray:
    """Depth (N,) at pixels, 0 where missing, out of range or on a depth discontinuity.

    A discontinuity is judged on inverse depth, which is affine in the image for any plane: its
    second differences across the 3x3 neighbourhood vanish on a slanted floor but not on an edge.
    """
    h, w = depth_m.shape
    u = np.clip(np.rint(uv[:, 0]).astype(np.int64), 1, w - 2)
    v = np.clip(np.rint(uv[:, 1]).astype(np.int64), 1, h - 2)
    offs = np.array([-1, 0, 1])
    patch = depth_m[v[:, None, None] + offs[None, :, None], u[:, None, None] + offs[None, None, :]]
    patch = patch.reshape(len(uv), 9).astype(np.float64)
    d = patch[:, 4]
    ok = (d >= params.depth_min_m) & (d <= params.depth_max_m) & (patch.min(axis=1) > 0)
    inv_d = 1.0 / np.where(patch > 0, patch, 1.0)
    pairs = np.array([[3, 5], [1, 7], [0, 8], [2, 6]])
    second = inv_d[:, pairs[:, 0]] + inv_d[:, pairs[:, 1]] - 2.0 * inv_d[:, 4:5]
    ok &= np.abs(second).max(axis=1) * d <= params.depth_edge_ratio
    # sub-pixel depth: bilinear in inverse depth (exact on planes) towards the keypoint's offset
    du = np.clip(uv[:, 0] - u, -0.5, 0.5)
    dv = np.clip(uv[:, 1] - v, -0.5, 0.5)
    gx = np.where(du >= 0, inv_d[:, 5] - inv_d[:, 4], inv_d[:, 4] - inv_d[:, 3])
    gy = np.where(dv >= 0, inv_d[:, 7] - inv_d[:, 4], inv_d[:, 4] - inv_d[:, 1])
    inv_sub = inv_d[:, 4] + gx * du + gy * dv
    d_sub = 1.0 / np.where(inv_sub > 0, inv_sub, 1.0 / np.maximum(d, 1e-6))
    return np.where(ok, d_sub, 0.0)


def extract(
    orb: cv2.ORB,
    gray: np.ndarray,
    depth_m: np.ndarray,
    params: SlamParams,
    fill_orb: cv2.ORB | None = None,
) -> Features:
    """ORB keypoints and descriptors of a grey image, bucketed, with their depths.

    Detection is masked to pixels with usable depth: only those can become map points, and far
    high-contrast scenery (sky lines, facades beyond the sensor's range) would otherwise take every
    slot. With almost no depth (a broken sensor) the whole image is used.
    """
    valid = (depth_m >= params.depth_min_m) & (depth_m <= params.depth_max_m)
    mask: np.ndarray | None = (
        valid.view(np.uint8) if valid.mean() > params.min_depth_share else None
    )
    kps, desc = orb.detectAndCompute(gray, mask)
    if desc is None or len(kps) == 0:
        return Features(
            np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros((0, 32), np.uint8), np.zeros(0)
        )
    octave, uv, response = keypoint_arrays(kps)
    if params.keypoint_level_fix:
        uv = level_zero_uv(uv, octave, gray.shape[:2], params.scale_factor)
    keep = bucket(uv, response, gray.shape[:2], params.grid_cell_px, params.n_features)
    uv, octave, desc = uv[keep], octave[keep], desc[keep]
    if fill_orb is not None and mask is not None:
        extra = _fill(fill_orb, gray, valid, uv, params)
        if extra is not None:
            uv, octave, desc = (np.r_[uv, extra[0]], np.r_[octave, extra[1]], np.r_[desc, extra[2]])
    return Features(uv, octave, desc, lookup_depth(depth_m, uv, params))


def make_fill_orb(params: SlamParams) -> cv2.ORB | None:
    """The second, low-threshold detector for under-filled cells (None when switched off)."""
    if params.fill_fast_threshold is None:
        return None
    return cv2.ORB_create(  # type: ignore[attr-defined]
        nfeatures=params.fill_features,
        scaleFactor=params.scale_factor,
        nlevels=4,
        edgeThreshold=19,
        patchSize=19,
        fastThreshold=params.fill_fast_threshold,
    )


def _fill(
    orb: cv2.ORB, gray: np.ndarray, valid: np.ndarray, uv: np.ndarray, params: SlamParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Keypoints from cells with depth that the first pass left (nearly) empty: weak texture such
    as plain concrete columns, which strong neighbours (gravel, facades) would otherwise starve."""
    cell = params.grid_cell_px
    h, w = gray.shape[:2]
    gh, gw = -(-h // cell), -(-w // cell)
    count = np.zeros((gh, gw), np.int64)
    np.add.at(count, ((uv[:, 1] // cell).astype(np.int64), (uv[:, 0] // cell).astype(np.int64)), 1)
    under = np.kron((count < 2).astype(np.uint8), np.ones((cell, cell), np.uint8))[:h, :w]
    mask = (under & valid.view(np.uint8)).astype(np.uint8)
    if mask.mean() < 0.01:
        return None
    kps, desc = orb.detectAndCompute(gray, mask)
    if desc is None or not kps:
        return None
    octave, uv, _ = keypoint_arrays(kps)
    if params.keypoint_level_fix:
        uv = level_zero_uv(uv, octave, gray.shape[:2], params.scale_factor)
    return uv, octave, desc


def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamming distance between uint8 descriptor arrays (..., 32) that broadcast
    against each other. Counted on 64-bit words (a quarter of the byte-wise operations)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    if a.dtype == b.dtype == np.uint8 and a.shape[-1] == b.shape[-1] and a.shape[-1] % 8 == 0:
        a, b = a.view(np.uint64), b.view(np.uint64)
    return np.bitwise_count(np.bitwise_xor(a, b)).sum(axis=-1, dtype=np.int64)
