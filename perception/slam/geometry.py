"""SE(3) helpers and the robust pose-only refinement (Gauss-Newton, Huber) used by tracking."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def skew(w: np.ndarray) -> np.ndarray:
    """(3,) vector to its 3x3 cross-product matrix."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) radians to a rotation matrix (Rodrigues)."""
    theta = float(np.linalg.norm(phi))
    if theta < 1e-10:
        return np.eye(3) + skew(phi)
    k = skew(phi / theta)
    return np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrix to its rotation vector (3,) radians."""
    cos = np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)
    theta = float(np.arccos(cos))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-7:
        return 0.5 * w
    if np.pi - theta < 1e-4:
        # near pi: the axis from the symmetric part
        axis = np.sqrt(np.maximum((np.diag(R) + 1.0) * 0.5, 0.0))
        i = int(np.argmax(axis))
        axis = (R[:, i] + R[i, :]) * 0.5
        axis /= np.linalg.norm(axis)
        if np.dot(axis, w) < 0:
            axis = -axis
        return axis * theta
    return w * (theta / (2.0 * np.sin(theta)))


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
    fx, fy, bf = cam.fx, cam.fy, cam.bf
    damp = 1e-9 * np.eye(6)
    for r in range(rounds):
        # the round's inliers once; each iteration works on them alone (a point behind the
        # camera drops out of that iteration only, as before)
        sel = np.flatnonzero(inlier)
        X_r, U_r, V_r = xyz_map[sel], uv[sel, 0], uv[sel, 1]
        UR_r, W_r, D_r = ur_meas[sel], w_info[sel], has_d[sel].astype(np.float64)
        for _ in range(iterations):
            pc = X_r @ T[:3, :3].T + T[:3, 3]
            front = pc[:, 2] > 1e-3
            if front.all():
                x, y, zz = pc[:, 0], pc[:, 1], pc[:, 2]
                uu, vv, ur_m, w, d_ok = U_r, V_r, UR_r, W_r, D_r
            else:
                x, y, zz = pc[front, 0], pc[front, 1], pc[front, 2]
                uu, vv, ur_m, w, d_ok = U_r[front], V_r[front], UR_r[front], W_r[front], D_r[front]
            m = len(zz)
            if m < 6:
                return T, np.zeros(n, dtype=bool)
            iz = 1.0 / zz
            xi, yi = x * iz, y * iz
            u = fx * xi + cam.cx
            v = fy * yi + cam.cy
            a, b = fx * iz, fy * iz
            c = bf * iz * iz
            # Jacobian rows (u, v, ur) of d(residual)/d(xi), xi = (rho, phi) left-perturbing the
            # pose, d(pc)/d(xi) = [I, -[pc]x]; stored transposed (6, 3m) so rows fill contiguously
            J = np.empty((6, 3 * m))
            Ju, Jv, Jr = J[:, :m], J[:, m : 2 * m], J[:, 2 * m :]
            Ju[0] = a
            Ju[1] = 0.0
            Ju[2] = -a * xi
            Ju[3] = -a * xi * y
            Ju[4] = a * (zz + x * xi)
            Ju[5] = -a * y
            Jv[0] = 0.0
            Jv[1] = b
            Jv[2] = -b * yi
            Jv[3] = -b * (zz + y * yi)
            Jv[4] = b * x * yi
            Jv[5] = b * x
            Jr[:] = Ju
            Jr[2] += c
            Jr[3] += c * y
            Jr[4] -= c * x
            e = np.empty(3 * m)
            e[:m] = u - uu
            e[m : 2 * m] = v - vv
            e[2 * m :] = ((u - bf * iz) - ur_m) * d_ok  # no depth: no third residual
            e2 = e[:m] ** 2 + e[m : 2 * m] ** 2 + e[2 * m :] ** 2
            chi = np.sqrt(e2 * w)
            hub = np.where(chi <= huber_px, 1.0, huber_px / np.maximum(chi, 1e-12))
            wh = w * hub
            wf = np.empty(3 * m)
            wf[:m] = wh
            wf[m : 2 * m] = wh
            wf[2 * m :] = wh * d_ok
            Jw = J * wf
            H = Jw @ J.T
            g = Jw @ e
            if prior is not None:  # left-tangent error to the prior, Jacobian ~ identity
                D = T @ inv(prior[0])
                e_p = np.r_[D[:3, 3], so3_log(D[:3, :3])]
                H = H + prior[1]
                g = g + prior[1] @ e_p
            try:
                dx = -np.linalg.solve(H + damp, g)
            except np.linalg.LinAlgError:
                return T, np.zeros(n, dtype=bool)
            T = se3_exp(dx) @ T
            if np.linalg.norm(dx) < 1e-6:
                break
        # re-classify every point with the current pose
        pc = transform(T, xyz_map)
        z = np.maximum(pc[:, 2], 1e-3)
        u = cam.fx * pc[:, 0] / z + cam.cx
        v = cam.fy * pc[:, 1] / z + cam.cy
        e2 = (u - uv[:, 0]) ** 2 + (v - uv[:, 1]) ** 2
        e2 = e2 + np.where(has_d, ((u - cam.bf / z) - ur_meas) ** 2, 0.0)
        chi2 = e2 * w_info
        gate = np.where(has_d, chi2_gate, chi2_gate * 5.991 / 7.815)
        inlier = (chi2 < gate) & (pc[:, 2] > 1e-3)
        if r == rounds - 2:
            huber_px = 1e9  # last round: plain least squares on the inliers
    return orthonormalize(T), inlier
