"""Reachability labels of a world (issue 29): for every true face, whether a collision-free goal
exists for a robot at a stand-off, by planning on the world's true occupancy.

``face_reachability(world, standoff_m)`` computes them: the world's columns, clutter and walls
are rasterised (at ``resolution_m``) into a grid in the deck frame, inflated by the robot's
footprint radius and bounded by the deck footprint grown by ``WORKSPACE_MARGIN_M`` (the
simulator's scenery, embankments and trees, stays beyond it); a face is reachable when its true
goal (``sim.world.true_face_goals``) lies in a free cell and the project's global planner
(``navigation.planner``) finds a path between it and the robot start. Rasterisation grows bodies
by up to a cell, so the labels err towards "unreachable" by at most that much. Beams and the deck
are above the robot and do not count. ``sim.generate`` writes the labels into a world's
``reachability:`` mapping; ``read_reachability(world)`` reads them back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.world import World, true_face_goals

WORKSPACE_MARGIN_M = 2.0
"""The reachability grid is the deck footprint grown by this much (the scenery starts 2.5 m past
the deck ends and 7.5 m past its sides, ``sim.scene``)."""


@dataclass(frozen=True)
class FaceReach:
    """Whether a collision-free goal exists for one true face, and why not."""

    column_index: int
    column_id: str
    face: int
    reachable: bool
    why: str
    """``""`` when reachable; ``goal_in_collision`` (the footprint at the goal touches a body),
    ``no_path`` (free goal, walled off from the start), ``off_workspace``, ``start_in_collision``."""
    clearance_m: float
    """Distance from the goal to the nearest body (grid cells, capped at 0.7 m)."""
    path_m: float | None
    """Length of the planned path from the robot start, when there is one."""


def footprint_radius(model: str) -> float:
    """Nav2 footprint radius of a TurtleBot3 model, metres."""
    from robots.spec import TurtleBot3Spec

    return TurtleBot3Spec.by_name(model).footprint_radius_m


def _disc_points(centre_xy: np.ndarray, r: float, resolution_m: float) -> np.ndarray:
    """(N, 3) points filling a disc of radius ``r`` (m) finer than a grid cell, with its rim,
    at a height inside the grid's obstacle band (so every cell the disc touches is occupied)."""
    step = resolution_m / 4
    ticks = np.arange(-r, r + step, step)
    xx, yy = np.meshgrid(ticks, ticks)
    keep = xx**2 + yy**2 <= r * r
    disc = np.stack([xx[keep], yy[keep]], axis=1)
    a = np.linspace(0, 2 * math.pi, max(int(2 * math.pi * r / step), 8), endpoint=False)
    disc = np.vstack([disc, r * np.stack([np.cos(a), np.sin(a)], axis=1)]) + centre_xy
    return np.column_stack([disc, np.full(len(disc), 0.5)])


def face_reachability(
    world: World,
    standoff_m: float,
    model: str | None = None,
    resolution_m: float = 0.05,
    margin_m: float = WORKSPACE_MARGIN_M,
) -> list[FaceReach]:
    """Per true face of ``world`` (``true_face_goals`` order), whether the robot (``model``,
    default the world's) can stand at the goal ``standoff_m`` from it and get there from its
    start, planned on the true occupancy (see the module docstring)."""
    from mapping.grid import INSCRIBED_COST, GridParams, build_grid
    from navigation.planner import GlobalPlanner, PlannerParams

    radius = footprint_radius(model or world.robot.model)
    d = world.deck
    c, s = math.cos(d.yaw_rad), math.sin(d.yaw_rad)
    centre = np.array([d.x, d.y])
    to_deck = np.array([[c, s], [-s, c]])  # world -> deck frame rotation

    def local(x: float, y: float) -> np.ndarray:
        return to_deck @ (np.array([x, y]) - centre)

    boxes: list[tuple[np.ndarray, np.ndarray, float]] = []
    points = [np.zeros((0, 3))]
    for col in world.columns:
        if col.round:  # a round column: its disc, like a post
            points.append(_disc_points(local(col.x, col.y), col.radius, resolution_m))
            continue
        boxes.append(
            (local(col.x, col.y), np.array([col.width, col.depth]), col.yaw_rad - d.yaw_rad)
        )
    for cl in world.clutter:
        if cl.type == "box":
            boxes.append((local(cl.x, cl.y), np.array(cl.size[:2]), cl.yaw_rad - d.yaw_rad))
            continue
        points.append(_disc_points(local(cl.x, cl.y), cl.size[0] / 2, resolution_m))
    half = np.array([d.length / 2 + margin_m, d.width / 2 + margin_m])
    params = GridParams(resolution_m=resolution_m, assume_free=True)
    grid = build_grid(
        np.vstack(points), boxes, params, robot_radius_m=radius, bounds=(*-half, *half)
    )
    planner = GlobalPlanner(PlannerParams(downsample=1, smooth=False))
    start = local(world.robot.x, world.robot.y)
    start_free = bool(grid.cost_at(start) < INSCRIBED_COST)
    out = []
    for g in true_face_goals(world, standoff_m):
        p = local(g.x, g.y)
        clearance = float(grid.clearance_at(p))
        path_m: float | None = None
        if np.any(np.abs(p) > half - radius):
            why = "off_workspace"
        elif grid.cost_at(p) >= INSCRIBED_COST:
            why = "goal_in_collision"
        elif not start_free:
            why = "start_in_collision"
        else:
            # searched from the start (one search serves every face): with both ends free the
            # grid's moves are symmetric, so a path goal -> start is one start -> goal reversed
            path = planner.plan(grid, p, start)
            why = "no_path" if path is None else ""
            if path is not None:
                path_m = float(np.hypot(*np.diff(path, axis=0).T).sum())
        out.append(FaceReach(g.column_index, g.column_id, g.face, not why, why, clearance, path_m))
    return out


@dataclass(frozen=True)
class Reachability:
    """The ``reachability:`` labels of a generated world, read back."""

    robot: str
    standoff_m: float
    faces: tuple[FaceReach, ...]

    @property
    def reachable(self) -> set[tuple[int, int]]:
        """(column index, face) of every reachable true face."""
        return {(f.column_index, f.face) for f in self.faces if f.reachable}


def read_reachability(world: World) -> Reachability | None:
    """The labels stored in ``world`` (None when it has none); a label that does not match the
    world's columns is a ValueError naming the file."""
    raw = world.reachability
    if not raw:
        return None
    where = world.path or world.name
    try:
        index = {c.id: i for i, c in enumerate(world.columns)}
        faces = []
        for rec in raw["per_face"]:
            cid, face = str(rec["column"]), int(rec["face"])
            if cid not in index or not 0 <= face < 4:
                raise ValueError(f"no face {face} of a column {cid!r}")
            path = rec.get("path_m")
            faces.append(
                FaceReach(
                    index[cid],
                    cid,
                    face,
                    bool(rec["reachable"]),
                    str(rec.get("why", "")),
                    float(rec.get("clearance_m", 0.0)),
                    None if path is None else float(path),
                )
            )
        out = Reachability(str(raw["robot"]), float(raw["standoff_m"]), tuple(faces))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{where}: reachability: cannot read the labels ({exc})") from None
    if len({(f.column_index, f.face) for f in faces}) != 4 * len(world.columns):
        raise ValueError(f"{where}: reachability: labels do not cover every true face once")
    return out
