"""Structure compass: the walls of a bridge as a yaw reference that does not drift.

Visual odometry's yaw error grows as a random walk (2-5 degrees over a ten-minute viaduct
mission), and at 10-20 m from the start that is what puts the column boxes decimetres off. Loop
closure would bound it, but under a bridge it rarely recognises a place (plain column faces, a
floor texture that repeats). The structure itself does not drift: the faces of a bridge's columns,
its beams and pier caps are vertical planes in a few directions that stay the same for the whole
mission (one family modulo 90 degrees on a straight viaduct). Their normals come out of the depth
image to a fraction of a degree, so the yaw at which a keyframe sees them, against the direction
they had at the start, is the yaw drift of that keyframe.

``wall_directions``: depth image -> horizontal directions (map frame) of the normals of planar,
vertical 8x8-pixel patches (PCA per patch; floor, deck and edges drop out).
``wall_offset``: those directions against a reference, folded modulo 90 degrees: the offset of
the dominant wall family near the reference, or None when the view has too little wall or the
walls near the reference do not agree (clutter at another angle).
``reference_direction``: the dominant family of a view, to start the reference from.

The tracker (``SlamParams.compass``) turns a confirmed offset into a pose-graph correction like a
loop closure's, with the yaw of the newest keyframe as the measurement.
"""

from __future__ import annotations

import numpy as np

from core.camera import CameraIntrinsics, backproject

QUARTER = np.pi / 2


def fold(angle: np.ndarray | float) -> np.ndarray:
    """Angles folded into [-45, 45) degrees modulo 90 (a wall family's four normals are one)."""
    return (np.asarray(angle, dtype=float) + QUARTER / 2) % QUARTER - QUARTER / 2


def wall_directions(
    depth_m: np.ndarray,
    K: CameraIntrinsics,
    R_map_cam: np.ndarray,
    patch: int = 8,
    min_depth_m: float = 0.3,
    max_depth_m: float = 4.0,
    max_tilt: float = 0.05,
    max_flatness: float = 0.05,
) -> np.ndarray:
    """Yaw (rad, map frame) of the normal of every planar vertical patch of the depth image.

    The image is cut into ``patch`` x ``patch`` blocks; a block counts when all its depths are in
    range, its points are a plane (smallest over middle principal spread below ``max_flatness``:
    no edge, no corner) and its normal, turned into the map frame, is horizontal within
    ``max_tilt`` (sine). Depth noise grows with distance, hence ``max_depth_m``.
    """
    d = np.asarray(depth_m, dtype=np.float64)
    H, W = d.shape
    h, w = H // patch, W // patch
    if h == 0 or w == 0:
        return np.zeros(0)
    d = d[: h * patch, : w * patch]
    ok = np.isfinite(d) & (d >= min_depth_m) & (d <= max_depth_m)
    full = np.flatnonzero(ok.reshape(h, patch, w, patch).all(axis=(1, 3)))
    if not len(full):
        return np.zeros(0)
    r, c = np.divmod(full, w)
    # (n, patch * patch) per quantity, one row per full block: the reductions below then run
    # along contiguous rows
    z = d.reshape(h, patch, w, patch)[r, :, c, :].reshape(len(full), -1)
    xn, yn = _rays(K, h * patch, w * patch)
    x = xn.reshape(h, patch, w, patch)[r, :, c, :].reshape(len(full), -1) * z
    y = yn.reshape(h, patch, w, patch)[r, :, c, :].reshape(len(full), -1) * z
    x = x - x.mean(axis=1, keepdims=True)
    y = y - y.mean(axis=1, keepdims=True)
    z = z - z.mean(axis=1, keepdims=True)
    C = np.empty((len(full), 3, 3))  # covariances of the blocks' points
    C[:, 0, 0] = (x * x).mean(axis=1)
    C[:, 1, 1] = (y * y).mean(axis=1)
    C[:, 2, 2] = (z * z).mean(axis=1)
    C[:, 0, 1] = C[:, 1, 0] = (x * y).mean(axis=1)
    C[:, 0, 2] = C[:, 2, 0] = (x * z).mean(axis=1)
    C[:, 1, 2] = C[:, 2, 1] = (y * z).mean(axis=1)
    evals, normal = _plane_fits(C)
    spread = np.sqrt(np.maximum(evals, 0.0))
    planar = spread[:, 0] < max_flatness * np.maximum(spread[:, 1], 1e-12)
    n_map = normal[planar] @ np.asarray(R_map_cam, dtype=float)[:3, :3].T
    vertical = np.abs(n_map[:, 2]) < max_tilt
    n_map = n_map[vertical]
    return np.arctan2(n_map[:, 1], n_map[:, 0])


def _plane_fits(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (n, 3), ascending, of symmetric 3x3 matrices ``C`` (n, 3, 3), and the unit
    eigenvector (n, 3) of the smallest (a plane's normal, sign arbitrary).

    In closed form (the trigonometric solution of the characteristic cubic, the vector as the
    longest cross product of two rows of C - l I): a fraction of LAPACK's ``eigh`` time on
    thousands of 3x3 blocks, and as exact where it matters, a plane whose smallest eigenvalue
    lies well below the other two (``wall_directions`` keeps no other)."""
    a, b, c = C[:, 0, 0], C[:, 1, 1], C[:, 2, 2]
    d, e, f = C[:, 0, 1], C[:, 0, 2], C[:, 1, 2]
    q = (a + b + c) / 3.0
    off = d * d + e * e + f * f
    p = np.sqrt(((a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2.0 * off) / 6.0)
    ps = np.where(p > 0, p, 1.0)
    A, B, Cc = (a - q) / ps, (b - q) / ps, (c - q) / ps
    D, E, F = d / ps, e / ps, f / ps
    det = A * (B * Cc - F * F) - D * (D * Cc - F * E) + E * (D * F - B * E)
    phi = np.arccos(np.clip(0.5 * det, -1.0, 1.0)) / 3.0
    hi = q + 2.0 * p * np.cos(phi)
    lo = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    evals = np.stack([lo, 3.0 * q - hi - lo, hi], axis=1)
    al, bl, cl = a - lo, b - lo, c - lo  # the diagonal of C - lo I
    cand = np.empty((3, 3, len(C)))  # cross products of its rows 0x1, 0x2, 1x2
    cand[0] = (d * f - e * bl, e * d - al * f, al * bl - d * d)
    cand[1] = (d * cl - e * f, e * e - al * cl, al * f - d * e)
    cand[2] = (bl * cl - f * f, f * e - d * cl, d * f - bl * e)
    norm2 = (cand * cand).sum(axis=1)  # (3, n)
    best = np.argmax(norm2, axis=0)
    k = np.arange(len(C))
    vec = cand[best, :, k]  # (n, 3)
    length = np.sqrt(norm2[best, k])
    normal = vec / np.where(length > 0, length, 1.0)[:, None]
    normal[length == 0] = (0.0, 0.0, 1.0)  # isotropic or degenerate: no plane, any axis
    return evals, normal


_RAYS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _rays(K: CameraIntrinsics, H: int, W: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) x/z and y/z of every pixel's ray (``backproject`` at unit depth, lens distortion
    included), kept per camera: undistorting every pixel of every keyframe again would cost more
    than the rest of the compass."""
    key = (K, H, W)
    rays = _RAYS.get(key)
    if rays is None:
        v, u = np.mgrid[0:H, 0:W]
        P = backproject(u.astype(np.float64), v.astype(np.float64), np.ones((H, W)), K)
        rays = (np.ascontiguousarray(P[..., 0]), np.ascontiguousarray(P[..., 1]))
        if len(_RAYS) >= 4:
            _RAYS.clear()
        _RAYS[key] = rays
    return rays


def reference_direction(
    yaws: np.ndarray, min_support: int = 40, bin_rad: float = np.radians(0.5)
) -> float | None:
    """The dominant wall direction (folded, rad) of a view, when one family clearly leads."""
    f = fold(yaws)
    if f.size < min_support:
        return None
    # circular histogram over the 90-degree period, the peak refined by the mean around it
    n_bins = int(round(QUARTER / bin_rad))
    idx = np.floor((f + QUARTER / 2) / QUARTER * n_bins).astype(int) % n_bins
    counts = np.bincount(idx, minlength=n_bins)
    smooth = counts + np.roll(counts, 1) + np.roll(counts, -1)
    peak = -QUARTER / 2 + (int(np.argmax(smooth)) + 0.5) * QUARTER / n_bins
    near = np.abs(fold(f - peak)) <= 2 * bin_rad
    if near.sum() < min_support or near.sum() < 0.4 * f.size:
        return None
    return float(fold(peak + np.mean(fold(f[near] - peak))))


def wall_offset(
    yaws: np.ndarray,
    reference: float,
    max_offset_rad: float = np.radians(4.0),
    window_rad: float = np.radians(1.0),
    min_support: int = 30,
    min_share: float = 0.6,
) -> tuple[float, int] | None:
    """(offset, support): how far the view's walls near ``reference`` are turned from it.

    Only directions within ``max_offset_rad`` of the reference (modulo 90 degrees) take part;
    the offset is the mean of those within ``window_rad`` of their densest point. None when fewer
    than ``min_support`` patches are there, or they are less than ``min_share`` of the patches in
    the whole window (walls at two angles near the reference: which one is the bridge?).
    """
    off = fold(np.asarray(yaws, dtype=float) - reference)
    off = off[np.abs(off) <= max_offset_rad]
    if off.size < min_support:
        return None
    grid = np.linspace(
        -max_offset_rad, max_offset_rad, int(2 * max_offset_rad / window_rad * 4) + 1
    )
    counts = np.array([(np.abs(off - g) <= window_rad).sum() for g in grid])
    centre = float(grid[int(np.argmax(counts))])
    near = off[np.abs(off - centre) <= window_rad]
    if near.size < min_support or near.size < min_share * off.size:
        return None
    # one re-centring on the mean, so the window does not clip a peak it was not centred on
    centre = float(np.mean(near))
    near = off[np.abs(off - centre) <= window_rad]
    return float(np.median(near)), int(near.size)
