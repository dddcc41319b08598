"""Oriented boxes for vertical columns, fitted to the column points of one instance.

The fit follows Meng et al. (2025, section 3.5): point normals by PCA over a kNN (k = 15)
neighbourhood, or a radius neighbourhood once the instance has more than 200 points; the normals
are clustered and the mean normal of the largest cluster gives the box orientation; the points are
rotated into that orientation, an axis-aligned box is fitted, and the box is rotated back.

Columns are vertical, so the box has a yaw, two horizontal extents and a height. Two changes make
the fit hold up on partial, noisy views:

- Side-face normals are folded modulo 90 degrees before they are clustered, so every visible side
  face votes for the same orientation (the paper clusters raw normals, where each face is its own
  cluster and the largest one wins).
- Extents come from robust quantiles of the points of the faces that actually span them (the
  points of a +-y face span the x extent), corrected for the quantile's trim. An extent no face
  spans (only one face seen) is filled with the square assumption; the side of the face the body
  lies on is then taken from the viewpoint, and without one there is no box.

Round columns: the same points are also fitted with a circle (``mapping.cylinder``); when the
circle fits clearly better than the box, the column is a round ``Box`` (``shape == "round"``,
size = the diameter twice). A circle has no axes: its yaw is 0, the map's own axes, so its four
faces are the quadrant views along the map's x and y (the robot's start heading).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from core.geometry import wrap_angle
from mapping.cylinder import CircleParams, fit_circle, is_round

FACE_NORMALS_LOCAL = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
"""Outward normals of faces 0: +x, 1: +y, 2: -x, 3: -y in the box's own axes."""


@dataclass(frozen=True, eq=False)
class Box:
    """A vertical column box in the map frame (z up, floor at z = 0)."""

    center_xy: np.ndarray
    """(2,) centre of the footprint (m)."""
    size: np.ndarray
    """(2,) [extent along the yaw direction, extent across it] (m)."""
    yaw_rad: float
    """Direction of the box's own x axis."""
    z_min: float
    """Lowest point of the column (m)."""
    z_max: float
    """Highest observed point of the column (m)."""
    n_points: int = 0
    """Points the box was fitted to."""
    observed: tuple[bool, bool] = (True, True)
    """Whether each extent was measured (False: filled by the square assumption)."""
    side_fraction: float = 1.0
    """Share of the points whose normal is horizontal (a vertical column: most of them)."""
    shape: str = "box"
    """``box``, or ``round``: a cylinder of diameter ``size[0] == size[1]`` whose faces 0-3 are
    the quadrant views at ``yaw_rad + k * 90 deg`` (face centres on the curved surface)."""

    @property
    def height(self) -> float:
        return self.z_max - self.z_min

    @property
    def round(self) -> bool:
        return self.shape == "round"

    def rotation(self) -> np.ndarray:
        """(2, 2) box axes -> map frame."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return np.array([[c, -s], [s, c]])

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) map-frame points -> the box's own axes, origin at the centre."""
        return (np.asarray(xy, dtype=float).reshape(-1, 2) - self.center_xy) @ self.rotation()

    def contains_xy(self, xy: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """(N,) bool: the points lie in the footprint grown by ``margin_m`` on every side."""
        if self.round:
            return self.distance_xy(xy) <= margin_m
        local = np.abs(self.to_local(xy))
        half = self.size / 2.0 + margin_m
        return np.all(local <= half, axis=1)

    def distance_xy(self, xy: np.ndarray) -> np.ndarray:
        """(N,) distance of the points to the footprint (0 inside)."""
        if self.round:
            d = np.linalg.norm(np.asarray(xy, dtype=float).reshape(-1, 2) - self.center_xy, axis=1)
            return np.maximum(d - self.size[0] / 2.0, 0.0)
        local = np.abs(self.to_local(xy)) - self.size / 2.0
        return np.linalg.norm(np.maximum(local, 0.0), axis=1)

    def corners_xy(self) -> np.ndarray:
        """(4, 2) footprint corners, counter-clockwise from (+x, +y); of a round column, the
        square around its circle (a conservative outline for gaps and rasterising)."""
        hx, hy = self.size / 2.0
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        return local @ self.rotation().T + self.center_xy

    def face_normal(self, face: int) -> np.ndarray:
        """(2,) outward unit normal of ``face`` (0: +x, 1: +y, 2: -x, 3: -y) in the map frame."""
        return self.rotation() @ FACE_NORMALS_LOCAL[face]

    def face_center(self, face: int) -> np.ndarray:
        """(2,) centre of ``face`` on the floor, in the map frame."""
        half = self.size[face % 2] / 2.0
        return self.center_xy + self.face_normal(face) * half

    def area(self) -> float:
        return float(self.size[0] * self.size[1])

    def aligned_to(self, yaw_ref_rad: float) -> Box:
        """The same box, its yaw shifted by a multiple of 90 degrees to lie nearest ``yaw_ref_rad``.

        Face numbers follow the box's axes, so aligning a refitted box to the stored one keeps
        each face number on the same physical face.
        """
        k = int(np.round(wrap_angle(yaw_ref_rad - self.yaw_rad) / (np.pi / 2)))
        if k % 4 == 0:
            return self
        size = self.size[::-1].copy() if k % 2 else self.size.copy()
        observed = self.observed[::-1] if k % 2 else self.observed
        return Box(
            center_xy=self.center_xy.copy(),
            size=size,
            yaw_rad=float(wrap_angle(self.yaw_rad + k * np.pi / 2)),
            z_min=self.z_min,
            z_max=self.z_max,
            n_points=self.n_points,
            observed=(observed[0], observed[1]),
            side_fraction=self.side_fraction,
            shape=self.shape,
        )


@dataclass(frozen=True)
class BoxParams:
    """Tuning of :func:`fit_box`."""

    min_points: int = 30
    """Fewer finite points than this: no box."""
    knn_k: int = 15
    """Neighbours for the PCA normal of a point (paper: 15)."""
    radius_m: float = 0.15
    """Radius neighbourhood used instead of kNN for large instances."""
    radius_max_nn: int = 20
    """Neighbours kept at most inside the radius (the nearest ones)."""
    radius_min_nn: int = 8
    """Neighbours used at least, inside the radius or not."""
    normal_z_scale: float = 0.25
    """Vertical distances count this much when neighbours are searched (vertical faces)."""
    radius_switch_points: int = 200
    """Instances with more points than this use the radius neighbourhood (paper: 200)."""
    max_fit_points: int = 800
    """Instances are subsampled (deterministically) to this many points for the fit."""
    max_normal_points: int = 300
    """Normals are estimated at this many points at most (the others take the nearest's)."""
    horizontal_normal_max_z: float = 0.5
    """A normal with |n_z| below this (sin 30 deg) belongs to a side face."""
    normal_bin_deg: float = 2.0
    """Histogram bin of the folded normal directions (degrees of yaw)."""
    normal_cluster_deg: float = 10.0
    """Half-width of the largest normal cluster around the histogram peak (degrees of yaw)."""
    face_axis_cos: float = 0.85
    """A side point belongs to an x face when |n . x| exceeds this (about 30 deg)."""
    min_face_points: int = 12
    """Points a face needs before it counts as seen."""
    min_span_share: float = 0.1
    """Faces seen edge-on give a few points spread over a fraction of the extent they span: with
    only one of the two parallel faces seen, a span resting on fewer points than this share of
    that face's is not a measurement (the square assumption fills it): a column seen square-on
    from afar would otherwise come out a sliver, from a few grazing points beside hundreds on
    its face."""
    extent_quantile: float = 0.01
    """Trim at each end of an extent (outliers); the trim is added back assuming uniform spread."""
    plane_gap_m: float = 0.10
    """Two parallel faces lie at least this far apart along their normal."""
    second_plane_share: float = 0.2
    """A second parallel plane needs at least this share of the first one's points."""
    plane_tol_m: float = 0.05
    """Points within this of a face plane (along its normal) belong to it."""
    min_extent_m: float = 0.05
    """A horizontal spread below this is degenerate (collinear or a single vertical line)."""
    square_below_aspect: float | None = None
    """The paper's aspect rule: boxes whose aspect is at most this become square (paper: 2.0).
    Off by default: measured extents are trusted; only unmeasured ones are filled square."""
    circle: CircleParams | None = CircleParams()
    """The round-column test (``mapping.cylinder``); None: every column is a box."""


def estimate_normals(
    points: np.ndarray,
    params: BoxParams = BoxParams(),
    query: np.ndarray | None = None,
    tree: cKDTree | None = None,
) -> np.ndarray:
    """(Q, 3) unit normals by PCA over the neighbourhoods of ``points[query]`` (default: all)
    among ``points`` (sign arbitrary).

    kNN (``knn_k``) for up to ``radius_switch_points`` points, the radius neighbourhood above
    (at least ``radius_min_nn`` neighbours, at most ``radius_max_nn``).
    """
    n = len(points)
    centers = points if query is None else points[query]
    if n < 3:
        return np.full((len(centers), 3), np.nan)
    # Neighbours are searched with z squeezed: on a vertical face they then come from a
    # narrower horizontal span, so fewer neighbourhoods straddle a corner.
    squeeze = np.array([1.0, 1.0, params.normal_z_scale])
    tree = tree if tree is not None else cKDTree(points * squeeze)
    if n <= params.radius_switch_points:
        k = min(params.knn_k, n)
        dist, idx = tree.query(centers * squeeze, k=k)
        valid = np.isfinite(dist)
    else:
        # Radius neighbourhood, but never fewer than radius_min_nn neighbours (sparse SLAM maps).
        k = min(params.radius_max_nn, n)
        dist, idx = tree.query(centers * squeeze, k=k)
        valid = (dist <= params.radius_m) | (np.arange(k) < params.radius_min_nn)[None, :]
    w = valid.astype(float)
    count = w.sum(axis=1)
    nb = points[idx]  # (N, k, 3)
    mean = (nb * w[..., None]).sum(axis=1) / np.maximum(count, 1)[:, None]
    d = (nb - mean[:, None, :]) * w[..., None]
    cov = d.transpose(0, 2, 1) @ d  # scale does not change the eigenvectors
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    normals[count < 3] = np.nan
    return normals


def dominant_yaw(normals: np.ndarray, params: BoxParams = BoxParams()) -> float | None:
    """Yaw of the box axes in [-pi/4, pi/4) from side-face normals, or None without any.

    The horizontal normal directions are folded modulo 90 degrees (each face, and its opposite
    and perpendicular ones, vote for the same yaw), histogrammed, and the circular mean of the
    largest cluster (the normals within ``normal_cluster_deg`` of the peak) is the yaw.
    """
    ok = np.all(np.isfinite(normals), axis=1) & (
        np.abs(normals[:, 2]) < params.horizontal_normal_max_z
    )
    if ok.sum() < 3:
        return None
    nxy = normals[ok, :2]
    phi = 4.0 * np.arctan2(nxy[:, 1], nxy[:, 0])  # folded: 90 deg of yaw = a full turn
    nbins = int(round(90.0 / params.normal_bin_deg))
    hist, edges = np.histogram(np.mod(phi, 2 * np.pi), bins=nbins, range=(0.0, 2 * np.pi))
    # Smooth circularly (triangular kernel, +-2 bins) so a lone spike does not win.
    kernel = np.array([1.0, 2.0, 3.0, 2.0, 1.0])
    smooth = np.convolve(np.concatenate([hist[-2:], hist, hist[:2]]), kernel, "valid")
    peak = 0.5 * (edges[np.argmax(smooth)] + edges[np.argmax(smooth) + 1])
    width = 4.0 * np.deg2rad(params.normal_cluster_deg)
    for _ in range(3):  # mean shift: the cluster is the normals within the width of its mean
        member = np.abs(wrap_angle(phi - peak)) <= width
        if not member.any():
            return None
        peak = np.arctan2(np.sin(phi[member]).sum(), np.cos(phi[member]).sum())
    return float(wrap_angle(peak) / 4.0)


def fit_box(
    points: np.ndarray,
    params: BoxParams = BoxParams(),
    viewpoint_xy: np.ndarray | None = None,
) -> Box | None:
    """The vertical box of one column instance, or None when the points do not define one.

    ``points`` (N, 3) in the map frame; NaN/inf rows are dropped. ``viewpoint_xy`` (2,), where the
    points were seen from, decides which side of a lone face the column lies on.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < params.min_points:
        return None
    n_input = len(pts)
    if len(pts) > params.max_fit_points:
        pick = np.random.default_rng(0).choice(len(pts), params.max_fit_points, replace=False)
        pts = pts[np.sort(pick)]
    xy = pts[:, :2]
    if np.linalg.eigvalsh(np.cov(xy.T))[-1] < (params.min_extent_m / 4.0) ** 2:
        return None  # collinear or a vertical line: no footprint
    if len(pts) > params.max_normal_points:
        # Normals at a subsample only; every point takes the normal of its nearest sample.
        step = len(pts) / params.max_normal_points
        sample = (np.arange(params.max_normal_points) * step).astype(int)
        normals = estimate_normals(pts, params, query=sample)
        _, nearest = cKDTree(pts[sample]).query(pts)
        normals = normals[nearest]
    else:
        normals = estimate_normals(pts, params)
    good = np.all(np.isfinite(normals), axis=1) & (
        np.abs(normals[:, 2]) < params.horizontal_normal_max_z
    )
    box = _fit_rectangle(pts, normals, good, n_input, params, viewpoint_xy)
    if params.circle is None:
        return box
    circle = fit_circle(xy, params.circle)
    rect = None if box is None else (box.center_xy, box.size, box.yaw_rad)
    if circle is None or not is_round(xy, circle, rect, params.circle):
        return box
    q = params.extent_quantile
    z_lo, z_hi = np.quantile(pts[:, 2], [q, 1.0 - q])
    return Box(
        center_xy=circle.center_xy,
        size=np.full(2, 2.0 * circle.radius_m),
        yaw_rad=0.0,
        z_min=float(z_lo),
        z_max=float(z_hi),
        n_points=n_input,
        observed=(True, True),
        side_fraction=float(good.mean()),
        shape="round",
    )


def _fit_rectangle(
    pts: np.ndarray,
    normals: np.ndarray,
    good: np.ndarray,
    n_input: int,
    params: BoxParams,
    viewpoint_xy: np.ndarray | None,
) -> Box | None:
    """The rectangular box of ``fit_box`` from the points (N, 3), their normals and which of
    them lie on a side face; None when they define none."""
    xy = pts[:, :2]
    yaw = dominant_yaw(normals, params)
    if yaw is None:
        return None
    on_x_face, on_y_face = _face_members(xy, normals, good, yaw, params)
    yaw = _refine_yaw(xy, yaw, on_x_face, on_y_face, params)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    local = xy @ rot  # box axes
    view_local = None if viewpoint_xy is None else (np.asarray(viewpoint_xy, float) @ rot)

    lo, hi, seen = np.zeros(2), np.zeros(2), [False, False]
    lone_plane: list[float | None] = [None, None]
    for axis, spanning, parallel in ((0, on_y_face, on_x_face), (1, on_x_face, on_y_face)):
        bounds = _axis_bounds(local[:, axis], spanning, parallel, params)
        if bounds is None:
            # No face spans this axis: only the plane(s) of the parallel faces are known.
            planes = _planes(local[parallel, axis], params)
            if planes is None:
                return None
            lone_plane[axis] = planes[0]
            continue
        lo[axis], hi[axis] = bounds
        seen[axis] = True
    if not any(seen):
        return None
    size = hi - lo
    center_local = (lo + hi) / 2.0
    for axis in (0, 1):
        if seen[axis]:
            continue
        plane = lone_plane[axis]
        other = 1 - axis
        size[axis] = size[other]  # the square assumption
        if view_local is None or plane is None:
            return None  # which side of the face the column lies on is unknown
        side = -1.0 if view_local[axis] > plane else 1.0
        center_local[axis] = plane + side * size[axis] / 2.0
    if params.square_below_aspect is not None and all(seen):
        if max(size) <= params.square_below_aspect * max(min(size), 1e-9):
            size[:] = max(size)
    if min(size) < params.min_extent_m:
        return None
    q = params.extent_quantile
    z_lo, z_hi = np.quantile(pts[:, 2], [q, 1.0 - q])
    box = Box(
        center_xy=rot @ center_local,
        size=size,
        yaw_rad=yaw,
        z_min=float(z_lo),
        z_max=float(z_hi),
        n_points=n_input,
        observed=(seen[0], seen[1]),
        side_fraction=float(good.mean()),
    )
    return box


def _face_members(
    xy: np.ndarray, normals: np.ndarray, good: np.ndarray, yaw: float, params: BoxParams
) -> tuple[np.ndarray, np.ndarray]:
    """Side points whose normal is along the box's x axis, and those along its y axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    n_local = np.zeros((len(xy), 2))
    n_local[good] = normals[good, :2] @ np.array([[c, -s], [s, c]])
    on_x = good & (np.abs(n_local[:, 0]) > params.face_axis_cos)
    on_y = good & (np.abs(n_local[:, 1]) > params.face_axis_cos)
    return on_x, on_y


def _refine_yaw(
    xy: np.ndarray, yaw: float, on_x: np.ndarray, on_y: np.ndarray, params: BoxParams
) -> float:
    """Yaw from the directions of the faces themselves (the principal axis of each face's
    points in the floor plane), weighted by points x length^2; far more precise than the
    per-point normals, which rest on a handful of noisy neighbours."""
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    angles, weights = [], []
    for members, axis in ((on_x, 0), (on_y, 1)):
        if members.sum() < params.min_face_points:
            continue
        pts = xy[members]
        coord = (pts @ rot)[:, axis]
        for g in _plane_groups(coord, params):
            if len(g) < params.min_face_points:
                continue
            d = pts[g] - pts[g].mean(axis=0)
            w, v = np.linalg.eigh(d.T @ d)
            if w[1] < 16.0 * max(w[0], 1e-12):
                continue  # not a line: too short a face for its noise
            direction = v[:, 1]
            a = np.arctan2(direction[1], direction[0])
            angles.append(4.0 * a)  # a face runs along x or y of the box: fold by 90 deg
            weights.append(w[1])
    if not angles:
        return yaw
    ang, wt = np.array(angles), np.array(weights)
    mean = np.arctan2((wt * np.sin(ang)).sum(), (wt * np.cos(ang)).sum()) / 4.0
    # Keep the refinement near the normal-based yaw (a 90-degree fold can wrap).
    delta = float(wrap_angle(4.0 * (mean - yaw))) / 4.0
    if abs(delta) > np.deg2rad(params.normal_cluster_deg):
        return yaw
    return float(yaw + delta)


def _axis_bounds(
    coord: np.ndarray, spanning: np.ndarray, parallel: np.ndarray, params: BoxParams
) -> tuple[float, float] | None:
    """[lo, hi] of the box along one axis from the faces that span it and the parallel planes.

    None when nothing spans the axis (too few points, or a grazing few beside a lone parallel
    face: ``min_span_share``). A seen parallel face is the bound on its side (the median of its plane is more precise than
    the noisy ends of the spanning faces); a "plane" well inside the spanning faces' extent is
    stray points, not a face, and is ignored.
    """
    planes = _planes(coord[parallel], params) or []
    n_span = int(spanning.sum())
    grazing = len(planes) < 2 and n_span < params.min_span_share * int(parallel.sum())
    if n_span < params.min_face_points or grazing:
        return (planes[0], planes[1]) if len(planes) == 2 else None
    q = params.extent_quantile
    a, b = np.quantile(coord[spanning], [q, 1.0 - q])
    pad = (b - a) * q / (1.0 - 2.0 * q)  # add back the trimmed tails of a uniform spread
    lo, hi = float(a - pad), float(b + pad)
    inner = params.plane_gap_m
    for p in planes:
        if p >= hi - inner:
            hi = p
        elif p <= lo + inner:
            lo = p
    return lo, hi


def _plane_groups(coord: np.ndarray, params: BoxParams) -> list[np.ndarray]:
    """Index arrays of up to two parallel face planes in ``coord`` (positions along their
    normal), sorted by position: the densest 1-D modes, each with the points within
    ``plane_tol_m``; points between or beyond the planes (outliers) belong to none."""
    groups: list[np.ndarray] = []
    remaining = np.arange(len(coord))
    tol = params.plane_tol_m
    for _ in range(2):
        if len(remaining) < params.min_face_points:
            break
        c = coord[remaining]
        lo, hi = c.min(), c.max()
        width = tol / 2.0
        nbins = max(1, int(np.ceil((hi - lo) / width)))
        hist, edges = np.histogram(c, bins=nbins, range=(lo, lo + nbins * width))
        smooth = np.convolve(np.pad(hist, 1), [1.0, 2.0, 1.0], "valid")
        center = 0.5 * (edges[np.argmax(smooth)] + edges[np.argmax(smooth) + 1])
        for _ in range(2):  # re-centre on the median of the members
            member = np.abs(c - center) <= tol
            center = float(np.median(c[member]))
        member = np.abs(c - center) <= tol
        if member.sum() < params.min_face_points:
            break
        if groups and member.sum() < params.second_plane_share * len(groups[0]):
            break
        if groups and abs(center - float(np.median(coord[groups[0]]))) < params.plane_gap_m:
            break
        groups.append(remaining[member])
        remaining = remaining[~member]
    groups.sort(key=lambda g: float(np.median(coord[g])))
    return groups


def _planes(coord: np.ndarray, params: BoxParams) -> list[float] | None:
    """Positions of one or two parallel face planes along their normal (median of each)."""
    groups = _plane_groups(coord, params)
    if not groups:
        return None
    return [float(np.median(coord[g])) for g in groups]
