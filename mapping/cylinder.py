"""Round columns: a robust circle fit of a column's horizontal section, and the test that tells a
round column from a rectangular one.

Many real piers are circular. A column's points are seen from a few sides only, so the fit must
hold on an arc: an algebraic (Kasa) fit gives a start, a few Gauss-Newton steps on the geometric
distance with Tukey weights refine it, and points farther than ``outlier_m`` from the circle take
no part. Whether the column is round is decided by its residuals: the circle must fit the points
better than the box fitted to the same points, over an arc wide enough that a
flat face (which a large circle also fits) cannot pass for one, and with no sign of corners:
what the circle leaves unexplained must be noise, not a pattern that repeats with the direction
(``harmonic_rms``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CircleParams:
    """Tuning of :func:`fit_circle` and :func:`is_round`."""

    ransac_tries: int = 64
    """Three-point circles tried for the start (fixed seed, so the fit is deterministic)."""
    ransac_band_m: float = 0.03
    """A start circle is scored by the points within this of it."""
    iterations: int = 10
    """Gauss-Newton steps on the geometric distance."""
    outlier_m: float = 0.08
    """Points farther than this from the circle get no weight (Tukey's biweight cut-off, widened
    to 4 x the residual scale while the fit is still poor) and are not inliers."""
    min_points: int = 20
    """Fewer inliers than this: no circle."""
    min_radius_m: float = 0.08
    """Smaller circles are poles or noise, not columns."""
    max_radius_m: float = 1.5
    """Larger circles are flat faces fitted by a huge arc (a 3 m pier is a rare thing)."""
    min_arc_deg: float = 90.0
    """The inliers must cover at least this much of the circle, seen from its centre: a lone
    flat face is fitted by a large circle too, over a narrow arc."""
    max_rms_m: float = 0.03
    """A round column's points lie within about this of its circle (SLAM depth noise)."""
    harmonics: tuple[int, ...] = (1, 2, 3, 4, 8)
    """Multiples of the direction whose share of the residual tells a polygon from a circle
    (``harmonic_rms``)."""
    max_shape_excess: float = 1.12
    """The circle's RMS may exceed the harmonic fit's (the noise) by this factor at most: a
    0.25 m square under 1 cm of noise is 1.7 times over, a cylinder about 1.0."""
    shape_floor_m: float = 0.003
    """... or by this much (m), whichever is more: where the noise is a few millimetres (a
    well-tracked SLAM map), a small systematic excess (facets, a little drift between views)
    is no corner; a 0.25 m square's outline is 1-2 cm off its circle."""
    arc_bin_deg: float = 10.0
    """Directions are binned this finely to measure the arc ..."""
    arc_bin_share: float = 0.01
    """... and a bin counts with this share of the inliers (stray points do not widen it)."""


@dataclass(frozen=True, eq=False)
class CircleFit:
    """A circle in the floor plane fitted to a column's points (map frame)."""

    center_xy: np.ndarray
    """(2,) centre (m)."""
    radius_m: float
    rms_m: float
    """Robust residual: RMS distance of the inliers to the circle (m)."""
    arc_rad: float
    """Angular span of the inliers seen from the centre (2 pi = seen all round)."""
    n_inliers: int


def _kasa(xy: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Weighted algebraic circle fit: x^2 + y^2 + D x + E y + F = 0 in least squares."""
    A = np.column_stack([xy, np.ones(len(xy))]) * w[:, None]
    b = -(xy**2).sum(axis=1) * w
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = -sol[:2] / 2.0
    r2 = float(c @ c - sol[2])
    if not np.isfinite(r2) or r2 <= 0.0:
        return None
    return c, float(np.sqrt(r2))


def _start(pts: np.ndarray, params: CircleParams) -> tuple[np.ndarray, float] | None:
    """A first circle that stray points cannot drag: the algebraic fit of all points, or, when
    more points lie near it, one of ``params.ransac_tries`` circles through three points drawn
    with a fixed seed; scored by the points within ``ransac_band_m``, radius in range."""
    best, best_score = _kasa(pts, np.ones(len(pts))), -1
    rng = np.random.default_rng(0)
    cands = [best] + [
        _kasa(pts[rng.choice(len(pts), 3, replace=False)], np.ones(3))
        for _ in range(params.ransac_tries)
    ]
    for cand in cands:
        if cand is None or not params.min_radius_m <= cand[1] <= params.max_radius_m:
            continue
        score = int(
            np.sum(np.abs(np.linalg.norm(pts - cand[0], axis=1) - cand[1]) <= params.ransac_band_m)
        )
        if score > best_score:
            best, best_score = cand, score
    return best


def arc_span(angles_rad: np.ndarray, bin_deg: float = 0.0, min_share: float = 0.0) -> float:
    """Span (rad) of directions around a circle: 2 pi minus the widest gap between them. With
    ``bin_deg``, the directions are binned first and a bin counts only with at least
    ``min_share`` of them (and at least two): a few stray points do not widen the arc."""
    a = np.mod(np.asarray(angles_rad, dtype=float), 2 * np.pi)
    if bin_deg > 0.0:
        nbins = int(round(360.0 / bin_deg))
        hist, edges = np.histogram(a, bins=nbins, range=(0.0, 2 * np.pi))
        need = max(2.0, min_share * len(a))
        full = np.flatnonzero(hist >= need)
        if len(full) == 0:
            return 0.0
        if len(full) == 1:
            return float(edges[1] - edges[0])
        centers = 0.5 * (edges[full] + edges[full + 1])
        return arc_span(centers) + float(edges[1] - edges[0])
    if len(a) < 2:
        return 0.0
    a = np.sort(a)
    gaps = np.diff(np.concatenate([a, [a[0] + 2 * np.pi]]))
    return float(2 * np.pi - gaps.max())


def harmonic_rms(
    xy: np.ndarray, circle: CircleFit, params: CircleParams = CircleParams()
) -> tuple[float, float]:
    """(RMS residual of the circle, RMS after the radial residual is also fitted with the
    harmonics ``params.harmonics`` of the direction), over the points within 3 robust sigmas
    of the circle (and ``outlier_m``). The second is an estimate of the noise alone: a
    polygon's outline differs from its circle by such harmonics (a square's by 4, 8, ... times
    the direction, a rectangle's by 2, 4, ...), a circle's does not, so where the circle is the
    right shape the two agree."""
    d = np.asarray(xy, dtype=float).reshape(-1, 2) - circle.center_xy
    res = np.linalg.norm(d, axis=1) - circle.radius_m
    near = np.abs(res) <= params.outlier_m
    sigma = 1.4826 * float(np.median(np.abs(res[near]))) if near.any() else 0.0
    keep = near & (np.abs(res) <= max(3.0 * sigma, 1e-4))
    th, res = np.arctan2(d[keep, 1], d[keep, 0]), res[keep]
    cols = [np.ones(len(th))]
    for k in params.harmonics:
        cols += [np.cos(k * th), np.sin(k * th)]
    A = np.column_stack(cols)
    if len(res) <= 2 * A.shape[1]:
        return float("inf"), float("inf")
    sol, *_ = np.linalg.lstsq(A, res, rcond=None)
    return float(np.sqrt(np.mean(res**2))), float(np.sqrt(np.mean((res - A @ sol) ** 2)))


def fit_circle(xy: np.ndarray, params: CircleParams = CircleParams()) -> CircleFit | None:
    """The circle of a column's horizontal section from its points ``xy`` (N, 2), metres; None
    when the points do not define one (too few, collinear, radius out of range)."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < params.min_points:
        return None
    first = _start(pts, params)
    if first is None:
        return None
    c, r = first
    w = np.ones(len(pts))
    for _ in range(params.iterations):
        d = pts - c
        dist = np.linalg.norm(d, axis=1)
        res = dist - r
        scale = 1.4826 * float(np.median(np.abs(res[w > 0]))) if np.any(w > 0) else 0.0
        cut = max(params.outlier_m, 4.0 * scale)  # a poor start: wide enough to converge
        u = np.clip(np.abs(res) / cut, 0.0, 1.0)
        w = (1.0 - u**2) ** 2  # Tukey's biweight
        if w.sum() < 3:
            return None
        # Gauss-Newton on res(c, r): d res / d c = -(p - c)/|p - c|, d res / d r = -1
        unit = d / np.maximum(dist, 1e-9)[:, None]
        J = np.column_stack([-unit, -np.ones(len(pts))])
        sw = np.sqrt(w)
        step, *_ = np.linalg.lstsq(J * sw[:, None], -res * sw, rcond=None)
        c, r = c + step[:2], r + float(step[2])
        if not (np.all(np.isfinite(c)) and np.isfinite(r)) or r <= 0.0:
            return None
        if float(np.abs(step).max()) < 1e-5:
            break
    res = np.linalg.norm(pts - c, axis=1) - r
    inlier = np.abs(res) <= params.outlier_m
    if inlier.sum() < params.min_points:
        return None
    if not params.min_radius_m <= r <= params.max_radius_m:
        return None
    d = pts[inlier] - c
    arc = arc_span(np.arctan2(d[:, 1], d[:, 0]), params.arc_bin_deg, params.arc_bin_share)
    return CircleFit(
        center_xy=np.asarray(c, dtype=float),
        radius_m=float(r),
        rms_m=float(np.sqrt(np.mean(res[inlier] ** 2))),
        arc_rad=arc,
        n_inliers=int(inlier.sum()),
    )


def rect_residuals(
    xy: np.ndarray, center_xy: np.ndarray, size: np.ndarray, yaw_rad: float
) -> np.ndarray:
    """(N,) distance of points to the outline of a yawed rectangle (inside or out), metres."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    local = np.abs((np.asarray(xy, dtype=float) - center_xy) @ np.array([[c, -s], [s, c]]))
    q = local - np.asarray(size, dtype=float) / 2.0
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return np.abs(outside + inside)


def is_round(
    xy: np.ndarray,
    circle: CircleFit | None,
    rect: tuple[np.ndarray, np.ndarray, float] | None,
    params: CircleParams = CircleParams(),
) -> bool:
    """Whether the points ``xy`` (N, 2) are a round column: the circle covers ``min_arc_deg``,
    fits within ``max_rms_m``, no harmonic of the direction explains its residual (its RMS is
    within ``max_shape_excess`` or ``shape_floor_m`` of the noise, ``harmonic_rms``), and
    its median residual is below that of ``rect`` (centre, size, yaw of the box fitted to the
    same points; None when none fits)."""
    if circle is None:
        return False
    if circle.arc_rad < np.deg2rad(params.min_arc_deg) or circle.rms_m > params.max_rms_m:
        return False
    circle_rms, noise_rms = harmonic_rms(xy, circle, params)
    if circle_rms > max(params.max_shape_excess * noise_rms, noise_rms + params.shape_floor_m):
        return False
    if rect is None:
        return True
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    circ = np.abs(np.linalg.norm(pts - circle.center_xy, axis=1) - circle.radius_m)
    return bool(np.median(circ) < np.median(rect_residuals(pts, *rect)))
