"""The arithmetic of the paper's tables, on plain arrays and records (no files, no simulator).

Table 5 (mission success): for each attempt and each true column, count the face goals for which
an image was taken with the robot's *true* position within a tolerance of the true goal; a
column's success rate is its mean count / 4 over the attempts; the rates are sorted best to worst
and "k columns" is the k-th best. Table 1 (trajectory error), Table 2 (map points to true
surfaces) and the kinematic lower bound on mission time live here too.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.geometry import wrap_angle
from perception.slam import metrics as slam_metrics

FACES_PER_COLUMN = 4

PAPER_TOLERANCES_M = (0.25, 0.50)
"""Table 5 goal tolerances of the synthetic experiment (low, high)."""
LAB_TOLERANCES_M = (0.125, 0.25)
"""Table 6 tolerances of the 1/3-scale laboratory experiment."""


@dataclass(frozen=True)
class Goal:
    """A true face goal in the world frame (``sim.world.TrueGoal`` fits)."""

    column_index: int
    face: int
    x: float
    y: float
    yaw: float


# --- Table 5 ---------------------------------------------------------------------------------
def reached_goals(
    captures: Iterable[Mapping[str, Any]],
    goals: Sequence[Any],
    tol_m: float,
    yaw_tol_rad: float | None = None,
) -> set[tuple[int, int]]:
    """(column_index, face) of every goal for which some capture's ``pose_world`` lies within
    ``tol_m`` (and, if given, its heading within ``yaw_tol_rad``) of the goal.

    Captures without a true pose (``pose_world`` null: a real robot) count for nothing.
    """
    poses = [c["pose_world"] for c in captures if c.get("pose_world") is not None]
    if not poses or not goals:
        return set()
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    out: set[tuple[int, int]] = set()
    for g in goals:
        d = np.hypot(P[:, 0] - g.x, P[:, 1] - g.y)
        ok = d <= tol_m + 1e-12
        if yaw_tol_rad is not None:
            dyaw = np.abs((P[:, 2] - g.yaw + math.pi) % (2 * math.pi) - math.pi)
            ok &= dyaw <= yaw_tol_rad
        if ok.any():
            out.add((int(g.column_index), int(g.face)))
    return out


def column_counts(reached: set[tuple[int, int]], n_columns: int) -> np.ndarray:
    """(n_columns,) number of faces reached per true column (0..4)."""
    counts = np.zeros(n_columns, dtype=np.int64)
    for col, _face in reached:
        counts[col] += 1
    return counts


def column_rates(counts: np.ndarray) -> np.ndarray:
    """(C,) success rate per column: mean over attempts (rows) of count / 4."""
    counts = np.asarray(counts, dtype=np.float64).reshape(-1, np.shape(counts)[-1])
    return counts.mean(axis=0) / FACES_PER_COLUMN


def sorted_rates(counts: np.ndarray) -> list[float]:
    """Column rates sorted best to worst: element k-1 is the paper's "k columns" figure."""
    return sorted((float(r) for r in column_rates(counts)), reverse=True)


def table5(
    captures_per_attempt: Sequence[Sequence[Mapping[str, Any]]],
    goals: Sequence[Any],
    n_columns: int,
    tolerances_m: tuple[float, float] = PAPER_TOLERANCES_M,
) -> dict[str, Any]:
    """Table 5 of one world: ``{"low": [...], "high": [...], "tolerances_m", "counts"}``.

    ``counts[name]`` is the (attempts, columns) matrix of faces reached, kept for inspection.
    """
    out: dict[str, Any] = {"tolerances_m": list(tolerances_m), "counts": {}}
    for name, tol in zip(("low", "high"), tolerances_m):
        counts = np.array(
            [column_counts(reached_goals(c, goals, tol), n_columns) for c in captures_per_attempt],
            dtype=np.int64,
        ).reshape(len(captures_per_attempt), n_columns)
        out[name] = sorted_rates(counts) if len(captures_per_attempt) else []
        out["counts"][name] = counts.tolist()
    return out


# --- Table 1: trajectory error ---------------------------------------------------------------
# association and alignment are the SLAM metrics' own (one implementation, checked against evo)
associate = slam_metrics.associate
umeyama = slam_metrics.umeyama_rigid


def trajectory_errors(
    stamps_est: np.ndarray,
    poses_est: np.ndarray,
    stamps_gt: np.ndarray,
    poses_gt: np.ndarray,
    max_dt: float = 0.02,
    rpe_delta_s: float = 1.0,
) -> dict[str, Any] | None:
    """ATE after SE(3) alignment (as ``evo_ape tum -a``), ATE without alignment (meaningful when
    both trajectories share a frame: the drift) and translational RPE over ``rpe_delta_s``;
    metres. None when fewer than 3 poses pair up."""
    ia, ib = associate(stamps_est, stamps_gt, max_dt)
    if len(ia) < 3:
        return None
    E, G = np.asarray(poses_est)[ia], np.asarray(poses_gt)[ib]
    T = umeyama(E[:, :3, 3], G[:, :3, 3])
    aligned = (T[:3, :3] @ E[:, :3, 3].T).T + T[:3, 3]
    err = np.linalg.norm(aligned - G[:, :3, 3], axis=1)
    raw = np.linalg.norm(E[:, :3, 3] - G[:, :3, 3], axis=1)
    out: dict[str, Any] = {
        "ate_rmse_unaligned_m": float(np.sqrt(np.mean(raw**2))),
        "ate_rmse_m": float(np.sqrt(np.mean(err**2))),
        "ate_mean_m": float(err.mean()),
        "ate_median_m": float(np.median(err)),
        "ate_max_m": float(err.max()),
        "n_poses": int(len(err)),
    }
    t = np.asarray(stamps_est, dtype=float)[ia]
    k = np.searchsorted(t, t + rpe_delta_s)
    valid = k < len(t)
    if valid.any():
        i0, i1 = np.nonzero(valid)[0], k[valid]
        rel_e = np.einsum("nij,njk->nik", np.linalg.inv(E[i0]), E[i1])
        rel_g = np.einsum("nij,njk->nik", np.linalg.inv(G[i0]), G[i1])
        d = np.einsum("nij,njk->nik", np.linalg.inv(rel_g), rel_e)
        rpe = np.linalg.norm(d[:, :3, 3], axis=1)
        out["rpe_rmse_m"] = float(np.sqrt(np.mean(rpe**2)))
        out["rpe_delta_s"] = float(rpe_delta_s)
    return out


# --- Table 2: map points to true surfaces ----------------------------------------------------
def box_surface_distance(
    points: np.ndarray, center: np.ndarray, half_size: np.ndarray, yaw_rad: float
) -> np.ndarray:
    """(N,) distance of (N, 3) points to the surface of an oriented box (yaw about z)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    d = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
    q = np.abs(local) - np.asarray(half_size, dtype=float)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return np.abs(outside + inside)


def surface_distances(
    points_world: np.ndarray, boxes: Sequence[Any], floor: bool = True
) -> np.ndarray:
    """(N,) distance of each point to the nearest true surface: box solids (``TruthBox``-like:
    ``center``, ``half_size``, ``yaw_rad``) and, with ``floor``, the plane z = 0."""
    pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
    best = np.abs(pts[:, 2]) if floor else np.full(len(pts), np.inf)
    for b in boxes:
        best = np.minimum(best, box_surface_distance(pts, b.center, b.half_size, b.yaw_rad))
    return best


def cloud_stats(distances: np.ndarray, within_m: float = 0.05) -> dict[str, float] | None:
    """Table 2 figures: mean, std and share of points within ``within_m`` of a true surface."""
    d = np.asarray(distances, dtype=float)
    if d.size == 0:
        return None
    return {
        "mean_m": float(d.mean()),
        "std_m": float(d.std()),
        "within_5cm": float(np.mean(d <= within_m)),
        "n_points": int(d.size),
    }


# --- kinematic lower bound -------------------------------------------------------------------


def leg_costs(
    start: Sequence[float], goals_xyyaw: np.ndarray, v_max: float, w_max: float
) -> np.ndarray:
    """(n+1, n+1) seconds from node a to node b (node 0 = start, node i+1 = goal i): turn toward
    b, drive straight at ``v_max``, turn to b's heading at ``w_max``. The robot leaves every goal
    at that goal's heading, so the cost of a tour is the sum of its legs."""
    P = np.vstack([np.asarray(start[:3], dtype=float), np.asarray(goals_xyyaw, dtype=float)])
    dx = P[None, :, 0] - P[:, None, 0]
    dy = P[None, :, 1] - P[:, None, 1]
    dist = np.hypot(dx, dy)
    heading = np.arctan2(dy, dx)
    yaw_a, yaw_b = P[:, None, 2], P[None, :, 2]
    turns = np.where(
        dist > 1e-9,
        np.abs(wrap_angle(heading - yaw_a)) + np.abs(wrap_angle(yaw_b - heading)),
        np.abs(wrap_angle(yaw_b - yaw_a)),
    )
    return dist / v_max + turns / w_max


def _cost(C: np.ndarray, order: Sequence[int]) -> float:
    nodes = np.concatenate([[0], np.asarray(order, dtype=int) + 1])
    return float(C[nodes[:-1], nodes[1:]].sum())


def tour_time(
    order: Sequence[int],
    start: Sequence[float],
    goals_xyyaw: np.ndarray,
    v_max: float,
    w_max: float,
) -> float:
    """Seconds to drive ``start`` → goals in ``order`` on straight legs at ``v_max``, turning on
    the spot at ``w_max``: toward each leg, then to the goal's heading (the image's view)."""
    return _cost(leg_costs(start, goals_xyyaw, v_max, w_max), order)


def _neighbours(order: list[int]) -> Iterable[list[int]]:
    """2-opt reversals, then or-opt moves (a run of 1 to 3 goals moved elsewhere)."""
    n = len(order)
    for i in range(n - 1):
        for k in range(i + 1, n):
            yield order[:i] + order[i : k + 1][::-1] + order[k + 1 :]
    for length in (1, 2, 3):
        for i in range(n - length + 1):
            run, rest = order[i : i + length], order[:i] + order[i + length :]
            for j in range(len(rest) + 1):
                if j != i:
                    yield rest[:j] + run + rest[j:]


def kinematic_lower_bound(
    start: Sequence[float],
    goals: Sequence[Any],
    v_max: float,
    w_max: float,
    max_passes: int = 50,
) -> dict[str, Any]:
    """The physical limit of a mission: the shortest open tour from ``start`` through every true
    face goal at top speed plus the turns at top rate, obstacles ignored.

    The tour is nearest-neighbour, then 2-opt and or-opt on the full time (legs and turns); on the paper's
    ≤ 48 goals this lands on or near the optimum, so the figure is a tight estimate of the bound,
    not a certified one.
    """
    G = np.array([[g.x, g.y, g.yaw] for g in goals], dtype=float).reshape(-1, 3)
    n = len(G)
    if n == 0:
        return {"time_s": 0.0, "distance_m": 0.0, "order": []}
    left, order = set(range(n)), []
    px, py = float(start[0]), float(start[1])
    while left:
        j = min(left, key=lambda k: (G[k, 0] - px) ** 2 + (G[k, 1] - py) ** 2)
        order.append(j)
        left.remove(j)
        px, py = G[j, 0], G[j, 1]
    C = leg_costs(start, G, v_max, w_max)
    best = _cost(C, order)
    for _ in range(max_passes):
        improved = False
        for cand in _neighbours(order):
            t = _cost(C, cand)
            if t < best - 1e-9:
                order, best, improved = cand, t, True
        if not improved:
            break
    pts = np.vstack([np.asarray(start[:2], dtype=float), G[order, :2]])
    distance = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return {"time_s": float(best), "distance_m": distance, "order": [int(i) for i in order]}
