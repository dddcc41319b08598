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
    if readout_s != 0.0:
        # a row exposed s after the stamp saw its ray from the camera at t + s: X_t = R(s) X_(t+s)
        s = row_time_s(image_uv[:, 1], K.height, readout_s)
        b = rotate(b, w_cam[None, :] * s[:, None])
        b = b / b[:, 2:3]
    uv_t = np.stack([K.fx * b[:, 0] + K.cx, K.fy * b[:, 1] + K.cy], axis=1)
    # the same ray in the camera at the depth image's instant: X_d = R_e^T (X_t - p_e)
    b_d = rotate(b, -w_cam * depth_dt_s)
    front = b_d[:, 2] > 1e-6
    b_d = b_d / np.where(front, b_d[:, 2], 1.0)[:, None]
    q = np.stack([K.fx * b_d[:, 0] + K.cx, K.fy * b_d[:, 1] + K.cy], axis=1)
    q_img = distort_pixels(q, K)
    h, w = depth_m.shape
    inside = front & (q_img[:, 0] >= 0) & (q_img[:, 0] <= w - 1)
    inside &= (q_img[:, 1] >= 0) & (q_img[:, 1] <= h - 1)
    d = np.where(inside, lookup_depth(depth_m, q_img, params), 0.0)
    X_t = rotate(b_d * d[:, None], w_cam * depth_dt_s) + v_cam * depth_dt_s
    z = np.where(d > 0, X_t[:, 2], 0.0)
    return Features(uv_t, octave, desc, z, image)
