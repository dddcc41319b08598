"""Camera model (pinhole with plumb-bob lens distortion) and the RGB-D frame every module
exchanges."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

NO_DISTORTION: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
"""OpenCV's default 5 iterations leave 0.1 px at the corners of a Kinect v1 image (k1 0.26,
k3 1.16); 20 leave 1e-8 px."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; ``depth_scale`` is the raw-units-per-metre of stored depth.

    ``distortion`` is the plumb-bob (Brown-Conrady) model of OpenCV and ROS ``CameraInfo``:
    (k1, k2, p1, p2, k3) on normalised image coordinates, so it does not change with the image
    size. All zeros (the default) is a rectified image, where pixels are the pinhole's.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 5000.0
    distortion: tuple[float, float, float, float, float] = NO_DISTORTION

    def __post_init__(self) -> None:
        d = tuple(float(x) for x in self.distortion)
        if len(d) == 4:  # (k1, k2, p1, p2): k3 = 0, as OpenCV reads four coefficients
            d = d + (0.0,)
        if len(d) != 5:
            raise ValueError(f"distortion: expected k1 k2 p1 p2 [k3], got {len(d)} numbers")
        object.__setattr__(self, "distortion", d)

    @property
    def distorted(self) -> bool:
        """True when pixels must be undistorted before the pinhole geometry applies."""
        return any(x != 0.0 for x in self.distortion)

    def pinhole(self) -> CameraIntrinsics:
        """The same camera without distortion: the model of undistorted pixels."""
        return replace(self, distortion=NO_DISTORTION) if self.distorted else self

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
            self.distortion,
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
    depth_t: float | None = None
    """Timestamp (seconds) of the depth image where it was taken at another instant than the
    colour image (an unsynchronised sensor such as the Kinect v1, up to 20 ms apart); None:
    at ``t``."""


def undistort_pixels(uv: np.ndarray, K: CameraIntrinsics) -> np.ndarray:
    """Image pixels (N, 2) to where the undistorted pinhole ``K.pinhole()`` sees the same rays.

    Unchanged (a copy) for a camera without distortion."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if not K.distorted or len(uv) == 0:
        return uv.copy()
    Km = K.K()
    out = cv2.undistortPointsIter(
        uv.reshape(-1, 1, 2), Km, np.asarray(K.distortion), np.eye(3), Km, _UNDISTORT_CRITERIA
    )
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def distort_pixels(uv: np.ndarray, K: CameraIntrinsics) -> np.ndarray:
    """Undistorted pinhole pixels (N, 2) to the image pixels of the same rays (the inverse of
    ``undistort_pixels``)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if not K.distorted or len(uv) == 0:
        return uv.copy()
    x = (uv[:, 0] - K.cx) / K.fx
    y = (uv[:, 1] - K.cy) / K.fy
    k1, k2, p1, p2, k3 = K.distortion
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([K.fx * xd + K.cx, K.fy * yd + K.cy], axis=-1)


def backproject(
    u: np.ndarray, v: np.ndarray, depth_m: np.ndarray, K: CameraIntrinsics
) -> np.ndarray:
    """Image pixels (N,) and their depths (N,) to camera-frame points (N, 3) in metres (optical
    frame). With distortion the pixels are undistorted first: depth registered to the colour
    image is sampled at its (distorted) pixels, and the ray is the undistorted one."""
    z = np.asarray(depth_m, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if K.distorted:
        und = undistort_pixels(np.stack([u.ravel(), v.ravel()], axis=-1), K)
        u, v = und[:, 0].reshape(u.shape), und[:, 1].reshape(v.shape)
    x = (u - K.cx) * z / K.fx
    y = (v - K.cy) * z / K.fy
    return np.stack([x, y, z], axis=-1)


def project(xyz_cam: np.ndarray, K: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points (N, 3) to image pixels (N, 2), distorted as the camera does, and a
    mask of points in front of the camera."""
    xyz = np.asarray(xyz_cam, dtype=np.float64)
    z = xyz[:, 2]
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    uv = np.stack([K.fx * xyz[:, 0] / zs + K.cx, K.fy * xyz[:, 1] / zs + K.cy], axis=-1)
    return distort_pixels(uv, K), front
