"""SE(3) helpers and the robust pose-only refinement (Gauss-Newton, Huber) used by tracking."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def skew(w: np.ndarray) -> np.ndarray:
    """(3,) vector to its 3x3 cross-product matrix."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) radians to a rotation matrix (Rodrigues).

    On Python floats: the pose refinement calls it once per iteration, and a dozen numpy calls
    on 3-vectors cost more than the rest of an iteration's scalar work."""
    wx, wy, wz = float(phi[0]), float(phi[1]), float(phi[2])
    theta2 = wx * wx + wy * wy + wz * wz
    if theta2 < 1e-20:
        return np.array([[1.0, -wz, wy], [wz, 1.0, -wx], [-wy, wx, 1.0]])
    theta = math.sqrt(theta2)
    a = math.sin(theta) / theta
    b = (1.0 - math.cos(theta)) / theta2
    # I + a [w]x + b [w]x^2, with [w]x^2 = w w^T - |w|^2 I
    return np.array(
        [
            [1.0 - b * (wy * wy + wz * wz), b * wx * wy - a * wz, b * wx * wz + a * wy],
            [b * wx * wy + a * wz, 1.0 - b * (wx * wx + wz * wz), b * wy * wz - a * wx],
            [b * wx * wz - a * wy, b * wy * wz + a * wx, 1.0 - b * (wx * wx + wy * wy)],
        ]
    )


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrix to its rotation vector (3,) radians."""
    r = R.tolist()
    cos = min(max((r[0][0] + r[1][1] + r[2][2] - 1.0) * 0.5, -1.0), 1.0)
    theta = math.acos(cos)
    wx, wy, wz = r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]
    if theta < 1e-7:
        return np.array([0.5 * wx, 0.5 * wy, 0.5 * wz])
    if np.pi - theta < 1e-4:
        # near pi: the axis from the symmetric part
        w = np.array([wx, wy, wz])
        axis = np.sqrt(np.maximum((np.diag(R) + 1.0) * 0.5, 0.0))
        i = int(np.argmax(axis))
        axis = (R[:, i] + R[i, :]) * 0.5
        axis /= np.linalg.norm(axis)
        if np.dot(axis, w) < 0:
            axis = -axis
        return axis * theta
    k = theta / (2.0 * math.sin(theta))
    return np.array([wx * k, wy * k, wz * k])


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Twist (rho (3,), phi (3,)) to a 4x4 transform; translation applied as-is (first order)."""
    T = np.eye(4)
    T[:3, :3] = so3_exp(xi[3:])
    T[:3, 3] = xi[:3]
    return T


def inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    Ti = np.eye(4)
    R = T[:3, :3]
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


def planar_pose(T_map_cam: np.ndarray, T_base_cam: np.ndarray) -> np.ndarray:
    """The camera pose of a robot standing on the start floor (base z = 0, no roll or pitch) at
    the x, y and heading of ``T_map_cam``'s base."""
    T_map_base = T_map_cam @ inv(T_base_cam)
    yaw = float(np.arctan2(T_map_base[1, 0], T_map_base[0, 0]))
    c, s = np.cos(yaw), np.sin(yaw)
    P = np.eye(4)
    P[:2, :2] = [[c, -s], [s, c]]
    P[:2, 3] = T_map_base[:2, 3]
    return P @ T_base_cam


def base_to_camera_information(info_base: np.ndarray, T_base_cam: np.ndarray) -> np.ndarray:
    """A 6x6 information matrix over the base's pose error (translation, rotation; base axes x fwd,
    y left, z up), expressed over the camera's (translation, rotation) error in camera axes.

    The camera sits ahead of and above the base, so a turn of the base moves the camera sideways:
    the map is the adjoint of ``T_base_cam`` (base error = Ad @ camera error), lever arm
    included, not a rotation of the axes alone; a tight prior on the base's sideways motion would
    otherwise fight every turn.
    """
    R, t = T_base_cam[:3, :3], T_base_cam[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[:3, 3:] = skew(t) @ R
    Ad[3:, 3:] = R
    return Ad.T @ info_base @ Ad


def orthonormalize(T: np.ndarray) -> np.ndarray:
    """The nearest rigid transform (rotation projected onto SO(3) by SVD).

    Poses here are products of many matrices; a rotation that is off by e makes ``inv`` (which
    transposes) off by e too, and the BA correction ``new @ inv(old)`` then multiplies the error by
    about three per keyframe until tracking diverges. Every stored pose passes through here.
    """
    out = np.array(T, dtype=np.float64, copy=True)
    U, _, Vt = np.linalg.svd(out[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1.0
        R = U @ Vt
    out[:3, :3] = R
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def rotation_angle(R: np.ndarray) -> float:
    """Angle of a rotation matrix (radians)."""
    return float(np.arccos(np.clip((np.trace(R[:3, :3]) - 1.0) * 0.5, -1.0, 1.0)))


def pose_delta(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Translation (m) and rotation (rad) between two 4x4 poses."""
    D = inv(T_a) @ T_b
    return float(np.linalg.norm(D[:3, 3])), rotation_angle(D[:3, :3])


def transform(T: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to points (N, 3)."""
    return xyz @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics plus the virtual stereo baseline of RGB-D residuals."""

    fx: float
    fy: float
    cx: float
    cy: float
    bf: float
    """Virtual baseline times fx (pixel * metre): the right-image u is ``u - bf / z``."""


def _basis_rows(*rows: dict[int, float]) -> np.ndarray:
    """(6, 9) from {basis row: factor} per tangent component."""
    out = np.zeros((6, 9))
    for i, row in enumerate(rows):
        for j, f in row.items():
            out[i, j] = f
    return out


# The Jacobians of the residuals over the tangent (rho, phi) as combinations of
# ``refine_pose``'s basis rows (x, y, z the point in the camera): 0 1/z, 1 x/z^2, 2 y/z^2,
# 3 xy/z^2, 4 1 + x^2/z^2, 5 1 + y^2/z^2, 6 y/z, 7 x/z, 8 1/z^2. u's is fx _JU, v's fy _JV, and
# that of the virtual right image's ur = u - bf / z is fx _JU + bf _JR_BF.
_JU = _basis_rows({0: 1}, {}, {1: -1}, {3: -1}, {4: 1}, {6: -1})
_JV = _basis_rows({}, {0: 1}, {2: -1}, {5: -1}, {3: 1}, {7: 1})
_JR_BF = _basis_rows({}, {}, {8: 1}, {2: 1}, {1: -1}, {})


def refine_pose(
    T_cam_map: np.ndarray,
    xyz_map: np.ndarray,
    uv: np.ndarray,
    depth_m: np.ndarray,
    sigma_px: np.ndarray,
    cam: Camera,
    huber_px: float,
    chi2_gate: float,
    rounds: int = 3,
    iterations: int = 6,
    prior: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Robust pose-only refinement of ``T_cam_map`` (map -> camera) against fixed map points.

    Residuals per point: reprojection (u, v) and, where ``depth_m > 0``, the virtual right-image
    coordinate ``u - bf/z``, each scaled by ``1 / sigma_px`` (the keypoint's pyramid scale). As in
    ORB-SLAM, ``rounds`` passes re-classify outliers with ``chi2_gate`` and optimise on inliers.
    ``prior`` = (T_cam_map, 6x6 information in the left tangent (rho, phi) of the camera frame)
    adds a Gaussian pose prior (wheel odometry's prediction).
    Returns the refined pose and the inlier mask (N,).
    """
    T = T_cam_map.copy()
    n = len(xyz_map)
    inlier = np.ones(n, dtype=bool)
    has_d = depth_m > 0
    ur_meas = uv[:, 0] - cam.bf / np.where(has_d, depth_m, 1.0)
    w_info = 1.0 / sigma_px**2
    fx, fy, cx, cy, bf = cam.fx, cam.fy, cam.cx, cam.cy, cam.bf
    damp = 1e-9 * np.eye(6)
    prior_inv = None if prior is None else inv(prior[0])
    prior_info = None if prior is None else prior[1]
    for r in range(rounds):
        # the round's inliers once, coordinates as rows (3, k) so that every quantity below is
        # a contiguous vector; each iteration works on them alone (a point behind the camera
        # drops out of that iteration only)
        sel = np.flatnonzero(inlier)
        X_r = np.ascontiguousarray(xyz_map[sel].T)
        U_r, V_r = uv[sel, 0], uv[sel, 1]
        UR_r, W_r, D_r = ur_meas[sel], w_info[sel], has_d[sel].astype(np.float64)
        for _ in range(iterations):
            pc = T[:3, :3] @ X_r + T[:3, 3:]
            x, y, zz = pc[0], pc[1], pc[2]
            front = zz > 1e-3
            if front.all():
                uu, vv, ur_m, w, d_ok = U_r, V_r, UR_r, W_r, D_r
            else:
                x, y, zz = x[front], y[front], zz[front]
                uu, vv, ur_m, w, d_ok = U_r[front], V_r[front], UR_r[front], W_r[front], D_r[front]
            m = len(zz)
            if m < 6:
                return T, np.zeros(n, dtype=bool)
            # the Jacobian rows (u, v, ur) of d(residual)/d(xi), xi = (rho, phi) left-perturbing
            # the pose, are fixed combinations (_JU, _JV, _JR_BF) of nine functions of the point
            # in the camera (basis rows B), so H = J W J^T needs only the Gram matrices of B
            iz = 1.0 / zz
            B = np.empty((9, m))
            xi, yi = np.multiply(x, iz, out=B[7]), np.multiply(y, iz, out=B[6])
            B[0] = iz
            np.multiply(xi, iz, out=B[1])
            np.multiply(yi, iz, out=B[2])
            np.multiply(xi, yi, out=B[3])
            np.multiply(xi, xi, out=B[4])
            B[4] += 1.0
            np.multiply(yi, yi, out=B[5])
            B[5] += 1.0
            np.multiply(iz, iz, out=B[8])
            u = fx * xi + cx
            e_u = u - uu
            e_v = fy * yi + cy - vv
            e_r = (u - bf * iz - ur_m) * d_ok  # no depth: no third residual
            chi = np.sqrt((e_u * e_u + e_v * e_v + e_r * e_r) * w)
            # Huber: 1 inside the threshold, threshold / chi beyond it
            wh = w * np.minimum(1.0, huber_px / np.maximum(chi, 1e-12))
            whd = wh * d_ok
            G = (B * wh) @ B.T
            G_d = (B * whd) @ B.T
            Bg = B @ np.stack([wh * e_u, wh * e_v, whd * e_r], axis=1)  # (9, 3)
            ju, jv = fx * _JU, fy * _JV
            jr = ju + bf * _JR_BF
            H = ju @ G @ ju.T + jv @ G @ jv.T + jr @ G_d @ jr.T
            g = ju @ Bg[:, 0] + jv @ Bg[:, 1] + jr @ Bg[:, 2]
            if prior_inv is not None and prior_info is not None:
                # left-tangent error to the prior, Jacobian ~ identity
                D = T @ prior_inv
                e_p = np.empty(6)
                e_p[:3] = D[:3, 3]
                e_p[3:] = so3_log(D[:3, :3])
                H += prior_info
                g += prior_info @ e_p
            try:
                dx = -np.linalg.solve(H + damp, g)
            except np.linalg.LinAlgError:
                return T, np.zeros(n, dtype=bool)
            T = se3_exp(dx) @ T
            if math.sqrt(float(dx @ dx)) < 1e-6:
                break
        # re-classify every point with the current pose
        pc = transform(T, xyz_map)
        z = np.maximum(pc[:, 2], 1e-3)
        u = fx * pc[:, 0] / z + cx
        v = fy * pc[:, 1] / z + cy
        e2 = (u - uv[:, 0]) ** 2 + (v - uv[:, 1]) ** 2
        e2 = e2 + np.where(has_d, ((u - bf / z) - ur_meas) ** 2, 0.0)
        chi2 = e2 * w_info
        gate = np.where(has_d, chi2_gate, chi2_gate * 5.991 / 7.815)
        inlier = (chi2 < gate) & (pc[:, 2] > 1e-3)
        if r == rounds - 2:
            huber_px = 1e9  # last round: plain least squares on the inliers
    return orthonormalize(T), inlier
