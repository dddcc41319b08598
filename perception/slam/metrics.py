"""Trajectory error metrics of the TUM RGB-D benchmark: ATE (rigidly aligned) and RPE."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.slam.geometry import inv, rotation_angle


@dataclass(frozen=True)
class AteResult:
    """Absolute trajectory error statistics (metres) over ``n`` associated poses."""

    rmse: float
    mean: float
    median: float
    std: float
    max: float
    n: int
    T_gt_est: np.ndarray
    """(4, 4) rigid alignment applied to the estimate."""


@dataclass(frozen=True)
class RpeResult:
    """Relative pose error over pose pairs ``delta`` associated frames apart."""

    trans_rmse: float
    """Metres."""
    trans_mean: float
    rot_rmse: float
    """Radians."""
    rot_mean: float
    n: int


def associate(
    stamps_est: np.ndarray, stamps_gt: np.ndarray, max_dt: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (est, gt): each estimate with its nearest ground-truth stamp within ``max_dt``."""
    se = np.asarray(stamps_est, dtype=np.float64)
    sg = np.asarray(stamps_gt, dtype=np.float64)
    if len(se) == 0 or len(sg) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    order = np.argsort(sg, kind="stable")
    sgs = sg[order]
    j = (
        np.clip(np.searchsorted(sgs, se), 1, len(sgs) - 1)
        if len(sgs) > 1
        else np.zeros(len(se), np.int64)
    )
    if len(sgs) > 1:
        left_closer = np.abs(se - sgs[j - 1]) <= np.abs(sgs[j] - se)
        j = np.where(left_closer, j - 1, j)
    ok = np.abs(sgs[j] - se) <= max_dt
    return np.flatnonzero(ok).astype(np.int64), order[j[ok]].astype(np.int64)


def umeyama_rigid(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """4x4 rotation + translation minimising ``sum |dst - (R src + t)|^2`` (Umeyama 1991, s = 1)."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    C = (dst - mu_d).T @ (src - mu_s) / len(src)
    U, _, Vt = np.linalg.svd(C)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = mu_d - R @ mu_s
    return T


def ate(
    stamps_est: np.ndarray,
    poses_est: np.ndarray,
    stamps_gt: np.ndarray,
    poses_gt: np.ndarray,
    max_dt: float = 0.02,
    align: bool = True,
) -> AteResult:
    """ATE of positions after rigid alignment (or none with ``align=False``)."""
    ie, ig = associate(stamps_est, stamps_gt, max_dt)
    if len(ie) < 3 and align:
        raise ValueError(f"ATE needs 3 associated poses within {max_dt} s, got {len(ie)}")
    pe = np.asarray(poses_est)[ie, :3, 3]
    pg = np.asarray(poses_gt)[ig, :3, 3]
    T = umeyama_rigid(pe, pg) if align else np.eye(4)
    err = np.linalg.norm(pe @ T[:3, :3].T + T[:3, 3] - pg, axis=1)
    return AteResult(
        rmse=float(np.sqrt(np.mean(err**2))),
        mean=float(err.mean()),
        median=float(np.median(err)),
        std=float(err.std()),
        max=float(err.max()),
        n=len(err),
        T_gt_est=T,
    )


def rpe(
    stamps_est: np.ndarray,
    poses_est: np.ndarray,
    stamps_gt: np.ndarray,
    poses_gt: np.ndarray,
    delta: int = 1,
    max_dt: float = 0.02,
) -> RpeResult:
    """RPE between associated poses ``delta`` apart: ``(Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``."""
    ie, ig = associate(stamps_est, stamps_gt, max_dt)
    P = np.asarray(poses_est)[ie]
    Q = np.asarray(poses_gt)[ig]
    if len(P) <= delta:
        raise ValueError(f"RPE needs more than {delta} associated poses, got {len(P)}")
    te, re = [], []
    for i in range(len(P) - delta):
        j = i + delta
        E = inv(inv(Q[i]) @ Q[j]) @ (inv(P[i]) @ P[j])
        te.append(np.linalg.norm(E[:3, 3]))
        re.append(rotation_angle(E[:3, :3]))
    t, r = np.array(te), np.array(re)
    return RpeResult(
        trans_rmse=float(np.sqrt(np.mean(t**2))),
        trans_mean=float(t.mean()),
        rot_rmse=float(np.sqrt(np.mean(r**2))),
        rot_mean=float(r.mean()),
        n=len(t),
    )


def camera_heading(T: np.ndarray) -> np.ndarray:
    """Heading (rad) of the optical axis (camera z) projected on the floor, for one (4, 4) pose
    or a stack (N, 4, 4); z up, so this is the robot's yaw for a forward-looking camera."""
    T = np.asarray(T, dtype=float)
    return np.arctan2(T[..., 1, 2], T[..., 0, 2])


def heading_error_deg(T_est: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    """Heading of ``T_est`` minus that of ``T_true``, wrapped to (-180, 180] degrees."""
    d = camera_heading(T_est) - camera_heading(T_true)
    return np.degrees(np.angle(np.exp(1j * d)))
