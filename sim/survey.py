"""Survey paths for recording sequences, and a simple ground-truth path follower.

``auto_survey_path(world)`` visits every column like the mission would: around each column at the
stand-off distance (1-3 m from its faces), turning in place to face each face, with collision-free
legs between columns planned by A* on a small grid of the known world. This is a recorder's tool
(it uses ground truth), not the mission's navigation.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from core.geometry import wrap_angle
from robots.port import Pose2D
from robots.spec import TurtleBot3Spec
from sim.geometry import point_polygon_distance
from sim.world import (
    World,
    clutter_footprint,
    column_faces,
    column_footprint,
    deck_footprint,
    true_face_goals,
)


@dataclass(frozen=True)
class Waypoint:
    """Drive to (x, y); then, when ``yaw`` is set, turn in place to it."""

    x: float
    y: float
    yaw: float | None = None


class _Grid:
    """Occupancy of the world's columns and clutter, inflated by the robot's clearance."""

    def __init__(self, world: World, clearance_m: float, res_m: float = 0.1) -> None:
        polys = [column_footprint(c) for c in world.columns] + [
            clutter_footprint(c) for c in world.clutter
        ]
        pts = np.vstack([deck_footprint(world.deck)] + polys + [[[world.robot.x, world.robot.y]]])
        self.res = res_m
        self.origin = pts.min(0) - 4.0
        shape = np.ceil((pts.max(0) + 4.0 - self.origin) / res_m).astype(int)
        self.W, self.H = int(shape[0]), int(shape[1])
        xs = self.origin[0] + (np.arange(self.W) + 0.5) * res_m
        ys = self.origin[1] + (np.arange(self.H) + 0.5) * res_m
        X, Y = np.meshgrid(xs, ys)
        P = np.stack([X.ravel(), Y.ravel()], axis=-1)
        dist = np.full(len(P), np.inf)
        for poly in polys:
            dist = np.minimum(dist, _poly_distance(P, poly))
        self.occ = (dist < clearance_m).reshape(self.H, self.W)

    def cell(self, x: float, y: float) -> tuple[int, int]:
        i = int((y - self.origin[1]) / self.res)
        j = int((x - self.origin[0]) / self.res)
        return min(max(i, 0), self.H - 1), min(max(j, 0), self.W - 1)

    def center(self, i: int, j: int) -> tuple[float, float]:
        return self.origin[0] + (j + 0.5) * self.res, self.origin[1] + (i + 0.5) * self.res

    def free(self, x: float, y: float) -> bool:
        return not self.occ[self.cell(x, y)]

    def line_free(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (self.res / 2)))
        return all(
            self.free(a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)
            for k in range(n + 1)
        )

    def astar(
        self, a: tuple[float, float], b: tuple[float, float]
    ) -> list[tuple[float, float]] | None:
        """Shortest 8-connected path a -> b, shortcut by line of sight; None when unreachable."""
        if self.line_free(a, b):
            return [a, b]
        s, g = self.cell(*a), self.cell(*b)
        if self.occ[g]:
            return None
        best = {s: 0.0}
        parent: dict[tuple[int, int], tuple[int, int]] = {}
        heap = [(0.0, s)]
        steps = [(di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]
        while heap:
            _, c = heapq.heappop(heap)
            if c == g:
                break
            for di, dj, cost in steps:
                n = (c[0] + di, c[1] + dj)
                if not (0 <= n[0] < self.H and 0 <= n[1] < self.W) or self.occ[n]:
                    continue
                nc = best[c] + cost
                if nc < best.get(n, math.inf):
                    best[n] = nc
                    parent[n] = c
                    heapq.heappush(heap, (nc + math.hypot(g[0] - n[0], g[1] - n[1]), n))
        if g not in best:
            return None
        cells = [g]
        while cells[-1] != s:
            cells.append(parent[cells[-1]])
        pts = [a] + [self.center(*c) for c in reversed(cells[1:-1])] + [b]
        out = [pts[0]]
        k = 0
        while k < len(pts) - 1:
            j = len(pts) - 1
            while j > k + 1 and not self.line_free(pts[k], pts[j]):
                j -= 1
            out.append(pts[j])
            k = j
        return out


_poly_distance = point_polygon_distance


def auto_survey_path(world: World, standoff_m: float = 1.5) -> list[Waypoint]:
    """Waypoints that circle every column at ``standoff_m`` from its faces, facing each face."""
    radius = TurtleBot3Spec.by_name(world.robot.model).footprint_radius_m
    grid = _Grid(world, radius + 0.2)
    goals = true_face_goals(world, standoff_m)
    pos = (world.robot.x, world.robot.y)
    todo = list(range(len(world.columns)))
    path: list[Waypoint] = []
    while todo:
        # next column: the one with the nearest reachable face goal
        ci = min(
            todo,
            key=lambda i: min(
                math.hypot(g.x - pos[0], g.y - pos[1]) for g in goals if g.column_index == i
            ),
        )
        todo.remove(ci)
        col = world.columns[ci]
        cg = [g for g in goals if g.column_index == ci]
        first = min(range(4), key=lambda k: math.hypot(cg[k].x - pos[0], cg[k].y - pos[1]))
        faces = column_faces(col)
        for step in range(4):
            k = (first + step) % 4
            g = cg[k]
            if not grid.free(g.x, g.y):
                continue
            if step > 0:
                # go round the corner between the previous face and this one
                prev = (k - 1) % 4
                n_prev, n_k = faces[prev][2], faces[k][2]
                half = (col.width / 2, col.depth / 2)
                corner = (
                    np.array([col.x, col.y])
                    + n_prev * (half[prev % 2] + standoff_m)
                    + n_k * (half[k % 2] + standoff_m)
                ) - (n_prev + n_k) * standoff_m * (1 - 1 / math.sqrt(2))
                if grid.free(*corner):
                    pos = _leg(grid, pos, (float(corner[0]), float(corner[1])), path)
            pos = _leg(grid, pos, (g.x, g.y), path)
            path.append(Waypoint(g.x, g.y, g.yaw))
    return path


def _leg(grid: _Grid, a: tuple[float, float], b: tuple[float, float], path: list[Waypoint]):
    pts = grid.astar(a, b)
    if pts is None:
        return a
    for p in pts[1:]:
        path.append(Waypoint(float(p[0]), float(p[1])))
    return b


def load_path_file(path: str | Path) -> list[Waypoint]:
    """Waypoints from a file: YAML list of [x, y] / [x, y, yaw_deg], or text lines ``x y [yaw_deg]``."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: path file not found")
    rows: list[tuple[int, list]] = []
    if p.suffix in (".yaml", ".yml"):
        data = yaml.safe_load(p.read_text())
        if not isinstance(data, list):
            raise ValueError(f"{p}: expected a list of [x, y] or [x, y, yaw_deg]")
        rows = [(i + 1, r if isinstance(r, list) else [r]) for i, r in enumerate(data)]
    else:
        for n, line in enumerate(p.read_text().splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if line:
                rows.append((n, line.replace(",", " ").split()))
    out = []
    for n, r in rows:
        try:
            vals = [float(v) for v in r]
        except (TypeError, ValueError):
            raise ValueError(f"{p}:{n}: expected numbers 'x y [yaw_deg]'") from None
        if len(vals) not in (2, 3):
            raise ValueError(f"{p}:{n}: expected 'x y [yaw_deg]', got {len(vals)} values")
        out.append(Waypoint(vals[0], vals[1], math.radians(vals[2]) if len(vals) == 3 else None))
    if not out:
        raise ValueError(f"{p}: no waypoints")
    return out


@dataclass
class PathFollower:
    """Turn-then-drive follower on the true pose: cruise speed, gentle turns (SLAM-friendly)."""

    waypoints: list[Waypoint]
    cruise_mps: float = 0.18
    turn_radps: float = 0.6
    xy_tol_m: float = 0.08
    yaw_tol_rad: float = 0.04
    index: int = 0
    _turning: bool = False

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    def command(self, pose: Pose2D) -> tuple[float, float]:
        """(v, w) towards the current waypoint; advances through the list."""
        while not self.done:
            wp = self.waypoints[self.index]
            dx, dy = wp.x - pose.x, wp.y - pose.y
            dist = math.hypot(dx, dy)
            if not self._turning and dist > self.xy_tol_m:
                err = wrap_angle(math.atan2(dy, dx) - pose.yaw)
                w = float(np.clip(2.0 * err, -self.turn_radps, self.turn_radps))
                if abs(err) > 0.35:
                    return 0.0, w
                return min(self.cruise_mps, 0.8 * dist + 0.03) * math.cos(err), w
            if wp.yaw is not None:
                self._turning = True
                err = wrap_angle(wp.yaw - pose.yaw)
                if abs(err) > self.yaw_tol_rad:
                    return 0.0, float(np.clip(2.0 * err, -self.turn_radps, self.turn_radps))
            self._turning = False
            self.index += 1
        return 0.0, 0.0
