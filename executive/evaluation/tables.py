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

from navigation import tour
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
# the travel times and the tour are navigation.tour's: the mission orders its faces with the
# same solver (SelectTarget order="tour")
leg_costs = tour.leg_costs


def tour_time(
    order: Sequence[int],
    start: Sequence[float],
    goals_xyyaw: np.ndarray,
    v_max: float,
    w_max: float,
) -> float:
    """Seconds to drive ``start`` → goals in ``order`` on straight legs at ``v_max``, turning on
    the spot at ``w_max``: toward each leg, then to the goal's heading (the image's view)."""
    return tour.tour_cost(tour.leg_costs(start, goals_xyyaw, v_max, w_max), order)


def kinematic_lower_bound(
    start: Sequence[float],
    goals: Sequence[Any],
    v_max: float,
    w_max: float,
) -> dict[str, Any]:
    """The physical limit of a mission: the fastest open tour from ``start`` through every true
    face goal at top speed plus the turns at top rate, obstacles ignored
    (``navigation.tour.plan_tour``: exact up to 7 goals, 2-opt and or-opt beyond, so on the
    paper's <= 48 goals a tight estimate of the bound, not a certified one)."""
    G = np.array([[g.x, g.y, g.yaw] for g in goals], dtype=float).reshape(-1, 3)
    t = tour.plan_tour(start, G, v_max, w_max)
    return {"time_s": t.time_s, "distance_m": t.distance_m, "order": list(t.order)}
