"""The robot's real footprint (a polygon in ``base_footprint``), checked against the grid.

Nav2 plans a TurtleBot3 as a circle, but the ROBOTIS footprints are rectangles off the wheel
axis: the Waffle Pi is 0.31 m wide and reaches 0.205 m behind its axis, so turning in place
sweeps a circle of 0.26 m, not the 0.15 m "robot radius". These functions answer, on an
``OccupancyGrid``, whether the oriented footprint at a pose touches an occupied cell, whether a
turn in place from one heading to another sweeps one, and where along a path it does.
Occupied means cost ``LETHAL_COST`` (the obstacle itself, not its inflation); off the grid
counts as occupied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.geometry import wrap_angle
from mapping.grid import LETHAL_COST, OccupancyGrid


@dataclass(frozen=True)
class Footprint:
    """A convex polygon (counter-clockwise, metres) in the robot frame: x forward, y left,
    origin on the wheel axis (the point the robot turns about)."""

    vertices: tuple[tuple[float, float], ...]
    padding_m: float = 0.0
    """Grown by this much on every side when checked (Nav2 ``footprint_padding``)."""

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.isfinite(v).all():
            raise ValueError(f"Footprint.vertices: need 3 or more (x, y) points, got {v.shape}")
        if self.padding_m < 0 or not math.isfinite(self.padding_m):
            raise ValueError(f"Footprint.padding_m must be >= 0, got {self.padding_m}")

    @staticmethod
    def burger() -> Footprint:
        """ROBOTIS ``costmap_common_params_burger.yaml``."""
        return Footprint(((-0.105, -0.105), (0.041, -0.105), (0.041, 0.105), (-0.105, 0.105)))

    @staticmethod
    def waffle_pi() -> Footprint:
        """ROBOTIS ``costmap_common_params_waffle_pi.yaml``."""
        return Footprint(((-0.205, -0.155), (0.077, -0.155), (0.077, 0.155), (-0.205, 0.155)))

    @staticmethod
    def by_model(model: str) -> Footprint:
        """The footprint of a TurtleBot3 model (``burger``, ``waffle_pi``, ``waffle``)."""
        key = model.lower().replace("-", "_").removesuffix("_tilt")
        if key == "burger":
            return Footprint.burger()
        if key in ("waffle_pi", "waffle"):
            return Footprint.waffle_pi()
        raise ValueError(f"no footprint for robot model {model!r} (burger or waffle_pi)")

    def polygon(self) -> np.ndarray:
        """(N, 2) vertices, grown by ``padding_m`` away from the polygon's centroid."""
        v = np.asarray(self.vertices, dtype=float)
        if self.padding_m == 0.0:
            return v
        c = v.mean(axis=0)
        d = v - c
        return v + self.padding_m * np.sign(d) * (np.abs(d) > 1e-12)

    @property
    def circumscribed_radius_m(self) -> float:
        """Farthest point from the turning axis: what a turn in place sweeps."""
        return float(np.hypot(*self.polygon().T).max())

    @property
    def inscribed_radius_m(self) -> float:
        """Distance from the turning axis to the nearest edge (the circle that always fits)."""
        v = self.polygon()
        e = np.roll(v, -1, axis=0) - v
        n = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(*e.T)[:, None]
        return float(np.abs(np.einsum("ij,ij->i", v, n)).min())

    def samples(self, spacing_m: float) -> np.ndarray:
        """(K, 2) points covering the polygon (outline and inside), at most ``spacing_m`` apart."""
        v = self.polygon()
        out = [v]
        for a, b in zip(v, np.roll(v, -1, axis=0)):
            n = max(int(math.ceil(np.hypot(*(b - a)) / spacing_m)), 1)
            out.append(a + (b - a) * (np.arange(n) / n)[:, None])
        lo, hi = v.min(axis=0), v.max(axis=0)
        xs = np.arange(lo[0], hi[0] + 1e-9, spacing_m)
        ys = np.arange(lo[1], hi[1] + 1e-9, spacing_m)
        X, Y = np.meshgrid(xs, ys)
        inner = np.stack([X.ravel(), Y.ravel()], axis=1)
        out.append(inner[_inside(inner, v)])
        return np.concatenate(out)


def _inside(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(N,) points inside a convex counter-clockwise polygon (edges included)."""
    e = np.roll(poly, -1, axis=0) - poly
    rel = p[:, None, :] - poly[None, :, :]
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    return np.all(cross >= -1e-9, axis=1)


def _placed(pts: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(P, K, 2) footprint points ``pts`` (K, 2) placed at poses (P, 3) = (x, y, yaw)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    x = poses[:, None, 0] + c[:, None] * pts[None, :, 0] - s[:, None] * pts[None, :, 1]
    y = poses[:, None, 1] + s[:, None] * pts[None, :, 0] + c[:, None] * pts[None, :, 1]
    return np.stack([x, y], axis=-1)


def footprint_collides(grid: OccupancyGrid, poses: np.ndarray, footprint: Footprint) -> np.ndarray:
    """(P,) whether the footprint at each pose (P, 3) or (3,) covers an occupied cell."""
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    pts = footprint.samples(grid.resolution_m / 2.0)
    cost = grid.cost_at(_placed(pts, P))
    return np.asarray((cost >= LETHAL_COST).any(axis=1))


def body_collides(
    grid: OccupancyGrid, poses: np.ndarray, footprint: Footprint, radius_m: float
) -> np.ndarray:
    """(P,) whether the robot at each pose (P, 3) or (3,) covers an occupied cell with its
    polygon or with the circle of ``radius_m`` about its wheel axis: the body the local planner
    keeps clear (Nav2's robot radius, the circle the simulator collides, reaches 0.15 m ahead
    of a Waffle Pi whose polygon ends 0.077 m ahead of the axis)."""
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    hit = footprint_collides(grid, P, footprint)
    disc = _disc_samples(radius_m, grid.resolution_m / 2.0)
    cost = grid.cost_at(P[:, None, :2] + disc[None, :, :])
    return np.asarray(hit | (cost >= LETHAL_COST).any(axis=1))


def _disc_samples(radius_m: float, step_m: float) -> np.ndarray:
    """(N, 2) offsets covering the disc of ``radius_m``: a ``step_m`` lattice inside it and its
    rim sampled at about ``step_m``, so that no grid cell of twice ``step_m`` it touches is
    missed."""
    ticks = np.arange(-radius_m, radius_m + 1e-9, step_m)
    X, Y = np.meshgrid(ticks, ticks)
    disc = np.stack([X.ravel(), Y.ravel()], axis=1)
    disc = disc[np.hypot(*disc.T) <= radius_m]
    n_rim = max(int(2 * math.pi * radius_m / step_m), 8)
    a = np.linspace(0.0, 2 * math.pi, n_rim, endpoint=False)
    return np.concatenate([disc, radius_m * np.stack([np.cos(a), np.sin(a)], axis=1)])


def turn_headings(
    yaw_from: float, yaw_to: float, footprint: Footprint, step_m: float, direction: int = 0
) -> np.ndarray:
    """Headings from ``yaw_from`` to ``yaw_to``, so close that the footprint's farthest point
    moves at most ``step_m`` between two of them: the short way round (``direction`` 0),
    counter-clockwise (+1) or clockwise (-1)."""
    d = float(wrap_angle(yaw_to - yaw_from))
    if direction > 0 and d < 0:
        d += 2.0 * math.pi
    elif direction < 0 and d > 0:
        d -= 2.0 * math.pi
    r = max(footprint.circumscribed_radius_m, 1e-6)
    n = max(int(math.ceil(abs(d) * r / step_m)), 1)
    return yaw_from + d * np.arange(n + 1) / n


def turn_collides(
    grid: OccupancyGrid,
    pose: np.ndarray,
    yaw_to: float,
    footprint: Footprint,
    direction: int = 0,
) -> bool:
    """Whether turning in place at ``pose`` (x, y, yaw) to ``yaw_to`` sweeps an occupied cell
    (``direction`` as in ``turn_headings``)."""
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float)[:3])
    headings = turn_headings(yaw, yaw_to, footprint, grid.resolution_m / 2.0, direction)
    poses = np.column_stack([np.full(len(headings), x), np.full(len(headings), y), headings])
    return bool(footprint_collides(grid, poses, footprint).any())


def free_turn_direction(
    grid: OccupancyGrid, pose: np.ndarray, yaw_to: float, footprint: Footprint
) -> int:
    """The way to turn in place at ``pose`` onto ``yaw_to`` without sweeping an occupied cell:
    the short way (its sign: +1 counter-clockwise, -1 clockwise) when it is free, else the
    long way when that is, else 0 (neither: the turn cannot be made here). A turn of nothing
    is the short way."""
    yaw = float(np.asarray(pose, dtype=float)[2])
    d = float(wrap_angle(yaw_to - yaw))
    short = 1 if d >= 0 else -1
    for way in (short, -short):
        if not turn_collides(grid, pose, yaw_to, footprint, way):
            return way
    return 0


def can_turn_around(grid: OccupancyGrid, xy: np.ndarray, footprint: Footprint) -> bool:
    """Whether a full turn in place at ``xy`` is free: nothing occupied within the circle the
    footprint sweeps (its circumscribed radius)."""
    disc = _disc_samples(footprint.circumscribed_radius_m, grid.resolution_m / 2.0)
    pts = disc + np.asarray(xy, dtype=float)[:2]
    return bool((grid.cost_at(pts) < LETHAL_COST).all())


def path_headings(path: np.ndarray) -> np.ndarray:
    """(M,) heading of a robot driving forwards along a path (M, 2): each point takes the
    direction of the segment leaving it, the last the one arriving."""
    xy = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(xy) < 2:
        return np.zeros(len(xy))
    d = np.diff(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.concatenate([yaw, yaw[-1:]])


def path_collisions(
    grid: OccupancyGrid,
    path: np.ndarray,
    footprint: Footprint,
    start_yaw: float | None = None,
    goal_yaw: float | None = None,
) -> np.ndarray:
    """(M,) for each point of a path (M, 2) driven forwards, whether the footprint collides
    there: at the point's heading, and while turning in place onto it from the previous
    heading (from ``start_yaw`` at the first point, onto ``goal_yaw`` at the last)."""
    xy = np.asarray(path, dtype=float).reshape(-1, 2)
    yaw = path_headings(xy)
    prev = np.concatenate([[yaw[0] if start_yaw is None else start_yaw], yaw[:-1]])
    bad = footprint_collides(grid, np.column_stack([xy, yaw]), footprint)
    turns = np.abs(wrap_angle(yaw - prev)) > 1e-6
    for i in np.flatnonzero(turns & ~bad):
        bad[i] = turn_collides(grid, np.array([*xy[i], prev[i]]), float(yaw[i]), footprint)
    if goal_yaw is not None and len(xy) and not bad[-1]:
        bad[-1] = turn_collides(grid, np.array([*xy[-1], yaw[-1]]), goal_yaw, footprint)
    return bad
