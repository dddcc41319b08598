"""Pose-graph optimisation over keyframes with gtsam: spreads a loop closure's correction.

Nodes are keyframe poses ``T_map_cam``; edges are relative poses ``T_i^-1 T_j`` (measured as the
current estimates give them, except the loop edges, which carry what the loop match measured).
Holding some nodes fixed sets the gauge. Levenberg-Marquardt then finds the poses that bend every
ordinary edge a little instead of leaving the whole loop error at the newest keyframe.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Edge:
    """A relative-pose constraint between keyframes ``i`` and ``j``."""

    i: int
    j: int
    T_ij: np.ndarray
    """(4, 4) pose of ``j`` in the frame of ``i``."""
    sigma_rot_rad: float
    sigma_trans_m: float


def relative(T_i: np.ndarray, T_j: np.ndarray) -> np.ndarray:
    """``T_i^-1 T_j``: where ``j`` is seen from ``i``."""
    R, t = T_i[:3, :3], T_i[:3, 3]
    inv_i = np.eye(4)
    inv_i[:3, :3] = R.T
    inv_i[:3, 3] = -R.T @ t
    return inv_i @ T_j


def optimise(
    poses: dict[int, np.ndarray],
    edges: list[Edge],
    fixed: set[int],
    iterations: int = 30,
) -> dict[int, np.ndarray]:
    """Optimised ``T_map_cam`` of every node; the ``fixed`` ones come back unchanged.

    Raises ``ValueError`` when no node is fixed (the problem would have no gauge) or an edge names
    a node without a pose.
    """
    import gtsam

    if not fixed & poses.keys():
        raise ValueError("pose graph: at least one node must be fixed (the gauge)")
    for e in edges:
        if e.i not in poses or e.j not in poses:
            raise ValueError(f"pose graph: edge ({e.i}, {e.j}) names a node without a pose")
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    key = {k: gtsam.symbol("x", k) for k in poses}
    hold = gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
    for k, T in poses.items():
        values.insert(key[k], gtsam.Pose3(T))
        if k in fixed:
            graph.add(gtsam.PriorFactorPose3(key[k], gtsam.Pose3(T), hold))
    noise: dict[tuple[float, float], Any] = {}
    for e in edges:
        nk = (e.sigma_rot_rad, e.sigma_trans_m)
        if nk not in noise:
            # gtsam's Pose3 tangent is (rotation, translation)
            noise[nk] = gtsam.noiseModel.Diagonal.Sigmas(
                np.r_[np.full(3, e.sigma_rot_rad), np.full(3, e.sigma_trans_m)]
            )
        graph.add(gtsam.BetweenFactorPose3(key[e.i], key[e.j], gtsam.Pose3(e.T_ij), noise[nk]))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(iterations)
    params.setRelativeErrorTol(1e-5)
    out = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    return {k: (poses[k] if k in fixed else out.atPose3(key[k]).matrix()) for k in poses}
