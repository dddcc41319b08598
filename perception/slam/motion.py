"""Keypoints and their depths brought to the frame's timestamp while the camera moves.

Two timing effects of real RGB-D cameras matter when the camera turns fast (a robot turning in
place, a hand-held Kinect): the depth image is taken at another instant than the colour image
(a Kinect v1 streams them unsynchronised, so the pair nearest in time is up to 20 ms apart;
at 100 deg/s that is 2 degrees, 15 px at 640x480), and a rolling shutter exposes each image row
at its own instant. Given the camera's velocity, each keypoint's ray is turned back to the frame's
timestamp, and its depth is read where that ray was when the depth image was taken.

Conventions: ``twist`` is (v, w) per second in the camera frame, the pose at ``t + dt`` being
``T(t) @ exp(twist * dt)`` (what ``Slam`` estimates from consecutive frames).
"""

from __future__ import annotations

import numpy as np

from core.camera import CameraIntrinsics, distort_pixels, undistort_pixels
from perception.slam.features import Features, lookup_depth
from perception.slam.types import SlamParams


def rotate(bearing: np.ndarray, w_rad: np.ndarray) -> np.ndarray:
    """Vectors (N, 3) each turned by its rotation vector (N, 3) or one (3,) (Rodrigues)."""
    w = np.broadcast_to(np.asarray(w_rad, dtype=np.float64), bearing.shape)
    theta = np.linalg.norm(w, axis=1, keepdims=True)
    k = w / np.where(theta > 1e-12, theta, 1.0)
    kxb = np.cross(k, bearing)
    return bearing + np.sin(theta) * kxb + (1.0 - np.cos(theta)) * np.cross(k, kxb)


def row_time_s(v_px: np.ndarray, height: int, readout_s: float) -> np.ndarray:
    """Exposure instant of image rows relative to the frame's timestamp (the middle row's)."""
    return readout_s * (np.asarray(v_px, dtype=np.float64) / max(height, 1) - 0.5)


def at_frame_time(
    image_uv: np.ndarray,
    octave: np.ndarray,
    desc: np.ndarray,
    depth_m: np.ndarray,
    K: CameraIntrinsics,
    params: SlamParams,
    twist: np.ndarray | None = None,
    depth_dt_s: float = 0.0,
    readout_s: float = 0.0,
) -> Features:
    """Features of the keypoints at image pixels ``image_uv`` (N, 2): undistorted pinhole
    positions at the frame's timestamp and depths (metres, 0 = none) along those rays then.

    ``depth_dt_s`` is the depth image's timestamp minus the colour image's, ``readout_s`` the
    colour image's top-to-bottom readout time. Without ``twist`` (or with neither effect) the
    depth is read at the keypoint's own pixel, as for a synchronised global-shutter camera.
    """
    uv_u = undistort_pixels(image_uv, K)
    image = image_uv if K.distorted else None
    if twist is None or (depth_dt_s == 0.0 and readout_s == 0.0) or len(image_uv) == 0:
        return Features(uv_u, octave, desc, lookup_depth(depth_m, image_uv, params), image)
    twist = np.asarray(twist, dtype=np.float64)
    v_cam, w_cam = twist[:3], twist[3:]
    b = np.stack(
        [(uv_u[:, 0] - K.cx) / K.fx, (uv_u[:, 1] - K.cy) / K.fy, np.ones(len(uv_u))], axis=1
    )
    s = np.zeros(len(b))
    if readout_s != 0.0:
        # a row exposed s after the stamp saw its ray from the camera at t + s: X_t = R(s) X_(t+s)
        # + v s; the turn needs no depth, the translation does (found along the ray below)
        s = row_time_s(image_uv[:, 1], K.height, readout_s)
        b = rotate(b, w_cam[None, :] * s[:, None])
        b = b / b[:, 2:3]
    # the point is b z + v s in the camera at the stamp (z its depth there, unknown yet), seen by
    # the depth image's camera at t + dt as X_d = R_e^T (X_t - p_e): its depth there is affine in
    # z, so z follows from the depth read where X_d projects; two rounds settle the pixel (the
    # translation moves it by a fraction of a pixel at a robot's speed)
    offset = v_cam[None, :] * (s - depth_dt_s)[:, None]
    b_d = rotate(b, -w_cam * depth_dt_s)
    o_d = rotate(offset, -w_cam * depth_dt_s)
    front = b_d[:, 2] > 1e-6
    h, w = depth_m.shape
    z = np.zeros(len(b))
    d = np.zeros(len(b))
    for k in range(3):
        P_d = b_d * z[:, None] + o_d if k else b_d  # first round: the ray's direction alone
        ok = front & (P_d[:, 2] > 1e-6)
        P_d = P_d / np.where(ok, P_d[:, 2], 1.0)[:, None]
        q_img = distort_pixels(np.stack([K.fx * P_d[:, 0] + K.cx, K.fy * P_d[:, 1] + K.cy], 1), K)
        inside = ok & (q_img[:, 0] >= 0) & (q_img[:, 0] <= w - 1)
        inside &= (q_img[:, 1] >= 0) & (q_img[:, 1] <= h - 1)
        d = np.where(inside, lookup_depth(depth_m, q_img, params), 0.0)
        z = np.where(d > 0, (d - o_d[:, 2]) / np.where(front, b_d[:, 2], 1.0), 0.0)
        if not offset.any():
            break
    X_t = b * z[:, None] + v_cam[None, :] * s[:, None]
    has = (d > 0) & (X_t[:, 2] > 1e-6)
    # without a depth the translation cannot be undone: the turned ray stands
    proj = X_t / np.where(has, X_t[:, 2], 1.0)[:, None]
    b = np.where(has[:, None], proj, b)
    uv_t = np.stack([K.fx * b[:, 0] + K.cx, K.fy * b[:, 1] + K.cy], axis=1)
    z = np.where(has, X_t[:, 2], 0.0)
    return Features(uv_t, octave, desc, z, image)
