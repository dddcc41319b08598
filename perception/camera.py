"""Pinhole camera model and the RGB-D frame every module exchanges."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; ``depth_scale`` is the raw-units-per-metre of stored depth."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 5000.0

    @staticmethod
    def from_hfov(width: int, height: int, hfov_rad: float) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre, focal length from the horizontal FOV."""
        f = 0.5 * width / math.tan(0.5 * hfov_rad)
        return CameraIntrinsics(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same camera at another resolution."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
            width,
            height,
            self.depth_scale,
        )


@dataclass(frozen=True, eq=False)
class RgbdFrame:
    """One colour + depth frame, registered to each other.

    ``gt_labels`` is ground truth that only the simulator knows; only the oracle segmenter and the
    evaluation may read it, never the mission.
    """

    t: float
    """Timestamp in seconds on the robot's clock."""
    rgb: np.ndarray
    """(H, W, 3) uint8, RGB order."""
    depth_m: np.ndarray
    """(H, W) float32 metres, 0 where invalid."""
    intrinsics: CameraIntrinsics
    gt_labels: np.ndarray | None = None
    """(H, W) uint8 Tokaido ids (simulator only)."""


def backproject(
    u: np.ndarray, v: np.ndarray, depth_m: np.ndarray, K: CameraIntrinsics
) -> np.ndarray:
    """Pixels (N,) and depths (N,) to camera-frame points (N, 3) in metres (optical frame)."""
    z = np.asarray(depth_m, dtype=np.float64)
    x = (np.asarray(u, dtype=np.float64) - K.cx) * z / K.fx
    y = (np.asarray(v, dtype=np.float64) - K.cy) * z / K.fy
    return np.stack([x, y, z], axis=-1)


def project(xyz_cam: np.ndarray, K: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points (N, 3) to pixels (N, 2) and a mask of points in front of the camera."""
    xyz = np.asarray(xyz_cam, dtype=np.float64)
    z = xyz[:, 2]
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    uv = np.stack([K.fx * xyz[:, 0] / zs + K.cx, K.fy * xyz[:, 1] / zs + K.cy], axis=-1)
    return uv, front
