"""The realistic camera model: what a RealSense D435 on a moving robot does to a clean render.

The ray caster (``sim.render``) draws what an ideal camera would see at one instant. A real one
does not: its lens bends straight lines (plumb-bob distortion, rendered by the ray table itself,
``RaycastRenderer(K)`` with ``K.distortion``), its exposure integrates over the robot's motion
(motion blur), its rows are read out one after the other (rolling shutter), its exposure and
white balance wander, its corners are darker (vignetting), its pixels are noisy and the stream
is compressed (JPEG's loss: 4:2:0 chroma and quantised 8x8 DCT blocks). The depth of an active
stereo camera is triangulated from a disparity: its error grows with z^2, it comes in disparity
steps, there is none behind a near object's left edge (the right imager does not see there), on
depth edges, on dark and on grazing surfaces, and none nearer than the minimum range.

Functions on arrays first (each effect alone, for tests and reuse), and ``SensorModel`` on top:
the per-camera state (the exposure and white-balance drift, precomputed maps and noise) and one
``apply()`` per frame. numpy and OpenCV only; seeded, so a frame sequence is the same for a seed.
Random numbers come from precomputed buffers read at seeded offsets: drawing 900 000 normals per
frame would cost more than the rest of the model.
"""

from __future__ import annotations

import functools
import math
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from core.camera import CameraIntrinsics, undistort_pixels


@dataclass(frozen=True)
class SensorParams:
    """The realistic sensor (``SimParams.sensor``): a RealSense D435 on a TurtleBot3.

    Depth figures are the D435 datasheet's (Intel RealSense D400 series datasheet, rev. 2019+)
    and the depth RMS formula of Intel's "Tuning depth cameras for best performance" white paper;
    the colour figures are the OV2740 sensor's class, assumptions where no datasheet says.
    """

    lens_distortion: bool = True
    """Render through the robot's lens distortion (``TurtleBot3Spec.camera_distortion``) and
    publish it in the intrinsics (and ROS ``CameraInfo.d``); False: a rectified pinhole image."""
    exposure_s: float = 0.008
    """Colour exposure time (s) that motion blurs over (auto exposure under a deck, 5-15 ms)."""
    rolling_shutter_s: float = 0.02
    """Colour readout time, top row to bottom row (s); the frame's time is the middle row's."""
    baseline_m: float = 0.050
    """Stereo baseline of the D435's two imagers (datasheet: 50 mm)."""
    depth_hfov_deg: float = 87.0
    """Depth field of view, horizontal (datasheet: 87 deg +- 3)."""
    depth_width_px: int = 848
    """Depth stream width the noise figures are for (848x480, Intel's recommended mode)."""
    subpixel_rms_px: float = 0.08
    """Disparity noise, RMS in depth pixels (white paper: 0.05-0.1 on a well-textured target);
    with the baseline and focal length it gives sigma_z = z^2 x this / (f B): 3.6 mm at 1 m,
    32 mm at 3 m, under the datasheet's 2 % at 2 m."""
    disparity_step_px: float = 1.0 / 32.0
    """Disparity quantisation (the D4 ASIC's 5 subpixel bits)."""
    depth_unit_m: float = 0.001
    """Depth output unit (``depth_units`` 1 mm, the realsense-ros default)."""
    min_range_m: float = 0.28
    """No depth nearer than this (datasheet min-Z at 1280x720: ~28 cm)."""
    max_range_m: float = 10.0
    """No depth farther than this (datasheet: ideal range up to 10 m)."""
    edge_jump: float = 0.05
    """A depth edge: a relative depth jump above this between neighbouring pixels; the
    correlation window straddles it and the left-right check drops it."""
    edge_holes_px: int = 2
    """Half-width (colour pixels) of the hole band along a depth edge."""
    dark_luma: float = 12.0
    """Surfaces rendered darker than this (8-bit luma) lose depth with a probability rising to 1
    at black (too little of the projector's pattern comes back)."""
    grazing_deg: tuple[float, float] = (82.0, 88.0)
    """Incidence angles (deg from the normal) over which depth fades from always to never valid:
    stereo matching fails where a surface is seen nearly edge-on."""
    ae_target_luma: float = 128.0
    """Auto exposure's target mean luma (8-bit): mid-scale, about the clean render's median over
    a survey (viaduct_2/6: 129-131), so the exposure corrects scenes darker or brighter than that."""
    ae_time_s: float = 0.5
    """Auto exposure's time constant (s): it follows the scene's brightness with this lag."""
    ae_gain_range: tuple[float, float] = (0.7, 1.4)
    """Gains auto exposure can reach (relative to the renderer's nominal light)."""
    exposure_drift_sigma: float = 0.04
    """Slow random drift of the exposure (standard deviation of its log gain)."""
    white_balance_sigma: float = 0.03
    """Slow random drift of the red and blue gains of the white balance (relative)."""
    drift_time_s: float = 20.0
    """Correlation time (s) of the exposure and white-balance drift."""
    vignetting: float = 0.2
    """Relative darkening at the image corners (what lens shading correction leaves)."""
    read_noise: float = 1.0
    """Read noise sigma, in 8-bit units."""
    shot_noise: float = 0.06
    """Shot noise: variance grows by this per 8-bit unit of signal (sigma 3.5 at 200)."""
    jpeg_quality: int = 90
    """Quality (1-100) of the JPEG-like compression of the colour image; 0 turns it off."""

    def __post_init__(self) -> None:
        for name in ("exposure_s", "rolling_shutter_s", "subpixel_rms_px", "read_noise"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SensorParams.{name} {getattr(self, name)}: must be >= 0")
        if not (self.baseline_m > 0 and self.disparity_step_px >= 0 and self.depth_unit_m >= 0):
            raise ValueError("SensorParams: baseline_m must be > 0, steps >= 0")
        if not 0 < self.min_range_m < self.max_range_m:
            raise ValueError(
                f"SensorParams: need 0 < min_range_m ({self.min_range_m}) < max_range_m "
                f"({self.max_range_m})"
            )
        if not 0 <= self.jpeg_quality <= 100:
            raise ValueError(f"SensorParams.jpeg_quality {self.jpeg_quality}: must be 0-100")
        lo, hi = self.grazing_deg
        if not 0 < lo < hi <= 90:
            raise ValueError(f"SensorParams.grazing_deg {self.grazing_deg}: need 0 < lo < hi <= 90")

    @property
    def depth_focal_px(self) -> float:
        """Focal length (px) of the depth imagers at ``depth_width_px``."""
        return 0.5 * self.depth_width_px / math.tan(math.radians(self.depth_hfov_deg) / 2)

    def depth_sigma_m(self, z_m: np.ndarray | float) -> np.ndarray | float:
        """Depth noise RMS (m) at depth ``z_m``: z^2 x subpixel / (focal x baseline)."""
        return np.asarray(z_m) ** 2 * self.subpixel_rms_px / (self.depth_focal_px * self.baseline_m)


@dataclass(frozen=True)
class CameraMotion:
    """The camera's twist during a frame, in its optical frame (x right, y down, z forward)."""

    linear_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def still(self) -> bool:
        return not any(self.linear_mps) and not any(self.angular_radps)


RS_GRID_PX = 8
"""Grid step (px) on which the rolling shutter's shift field is computed, then interpolated."""

# ---------------------------------------------------------------------------------------------
# geometry of the motion


def distorted_rays(K: CameraIntrinsics) -> np.ndarray:
    """(H*W, 3) float32 camera-frame ray of every image pixel (z = 1): through the lens'
    distortion when ``K`` has one, so a ray caster using this table renders the distorted image
    whose pixels ``core.camera.undistort_pixels`` maps back to the pinhole's."""
    u, v = np.meshgrid(np.arange(K.width, dtype=np.float32), np.arange(K.height, dtype=np.float32))
    if K.distorted:
        und = undistort_pixels(np.stack([u.ravel(), v.ravel()], -1), K).astype(np.float32)
        u, v = und[:, 0].reshape(u.shape), und[:, 1].reshape(v.shape)
    return np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], -1).reshape(-1, 3)


def image_flow(
    motion: CameraMotion,
    K: CameraIntrinsics,
    x: np.ndarray | float,
    y: np.ndarray | float,
    depth_m: float,
) -> tuple[Any, Any]:
    """Image velocity (px/s, du/dt and dv/dt) of static points at normalised coordinates (x, y)
    seen by a camera moving with ``motion``; the translation's part is taken at ``depth_m``
    (the rotation's, which dominates on a turning robot, needs no depth)."""
    vx, vy, vz = motion.linear_mps
    wx, wy, wz = motion.angular_radps
    inv_z = 1.0 / max(depth_m, 1e-3)
    du = K.fx * ((x * vz - vx) * inv_z + x * y * wx - (1.0 + x * x) * wy + y * wz)
    dv = K.fy * ((y * vz - vy) * inv_z + (1.0 + y * y) * wx - x * y * wy - x * wz)
    return du, dv


def blur_vector_px(
    motion: CameraMotion, K: CameraIntrinsics, exposure_s: float, depth_m: float
) -> tuple[float, float]:
    """How far (px, du and dv) the image centre moves during the exposure."""
    du, dv = image_flow(motion, K, np.float64(0.0), np.float64(0.0), depth_m)
    return float(du) * exposure_s, float(dv) * exposure_s


def motion_blur(rgb: np.ndarray, length_px: float, angle_rad: float = 0.0) -> np.ndarray:
    """Linear motion blur of ``length_px`` along ``angle_rad`` (0: horizontal, image x; what
    yawing during the exposure does): a box blur for whole horizontal lengths, else a line
    kernel with its ends weighted by the fraction they cover."""
    if length_px < 1.0:
        return rgb
    dx, dy = length_px * math.cos(angle_rad), length_px * math.sin(angle_rad)
    if abs(dy) < 1e-9 and float(length_px).is_integer():
        if length_px < 2:
            return rgb
        return cv2.blur(rgb, (int(length_px), 1), borderType=cv2.BORDER_REFLECT)
    return cv2.filter2D(rgb, -1, line_kernel(dx, dy), borderType=cv2.BORDER_REFLECT)


def line_kernel(dx: float, dy: float) -> np.ndarray:
    """Normalised float32 kernel of a segment from -(dx, dy)/2 to +(dx, dy)/2 (px), sampled
    every quarter pixel and splatted bilinearly."""
    r = int(math.ceil(max(abs(dx), abs(dy)) / 2.0)) + 1
    k = np.zeros((2 * r + 1, 2 * r + 1), np.float64)
    n = max(2, int(math.ceil(4 * math.hypot(dx, dy))) + 1)
    s = np.linspace(-0.5, 0.5, n)
    px, py = r + s * dx, r + s * dy
    x0, y0 = np.floor(px).astype(int), np.floor(py).astype(int)
    fx, fy = px - x0, py - y0
    for ox, oy, w in (
        (0, 0, (1 - fx) * (1 - fy)),
        (1, 0, fx * (1 - fy)),
        (0, 1, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        np.add.at(k, (y0 + oy, x0 + ox), w)
    return (k / k.sum()).astype(np.float32)


def pixel_grid(K: CameraIntrinsics) -> np.ndarray:
    """(H, W, 2) float32 (u, v) of every pixel: the identity ``cv2.remap`` map."""
    u, v = np.meshgrid(np.arange(K.width, dtype=np.float32), np.arange(K.height, dtype=np.float32))
    return np.dstack([u, v])


def rolling_shutter_map(
    motion: CameraMotion,
    K: CameraIntrinsics,
    xy: tuple[np.ndarray, np.ndarray],
    readout_s: float,
    depth_m: float,
    grid: np.ndarray | None = None,
) -> np.ndarray:
    """``cv2.remap`` map (H, W, 2) float32 (u, v) of a rolling-shutter image: row v is exposed
    ``readout_s x (v / H - 0.5)`` after the frame's time (``perception.slam.motion``'s
    convention), when a static point has moved by the image flow times that offset; the pixel
    then shows what the frame's instant saw that far back. ``xy``: each pixel's normalised
    (undistorted) coordinates, (H, W) each; ``grid``: ``pixel_grid(K)``, when the caller keeps
    it."""
    H, W = K.height, K.width
    step = RS_GRID_PX
    x, y = xy[0][::step, ::step], xy[1][::step, ::step]
    rows = np.arange(0, H, step, dtype=np.float32)
    s = (readout_s * (rows / np.float32(max(H, 1)) - 0.5))[:, None]
    du, dv = image_flow(motion, K, x, y, depth_m)
    # the shift is smooth over the image: computed on a coarse grid, interpolated up (both
    # components in one two-channel resize) and taken off the pixel grid in one pass
    shift = cv2.resize(np.dstack([du * s, dv * s]).astype(np.float32), (W, H))
    return cv2.subtract(pixel_grid(K) if grid is None else grid, shift)


# ---------------------------------------------------------------------------------------------
# depth


def stereo_depth(
    depth_m: np.ndarray,
    p: SensorParams,
    noise: np.ndarray | None,
) -> np.ndarray:
    """Depth as a D435 triangulates it: the disparity f B / z with ``noise`` (standard normals,
    the depth image's shape, or None) x ``subpixel_rms_px`` added, quantised to
    ``disparity_step_px``, back to depth, quantised to ``depth_unit_m``; 0 outside
    [min_range_m, max_range_m]."""
    fb = np.float32(p.depth_focal_px * p.baseline_m)
    valid = (depth_m >= p.min_range_m) & (depth_m <= p.max_range_m)
    step = np.float32(p.disparity_step_px) if p.disparity_step_px > 0 else np.float32(1.0)
    # disparity in quantisation steps; invalid pixels get a harmless one
    d = np.divide(fb / step, depth_m, out=np.ones_like(depth_m, np.float32), where=valid)
    if noise is not None and p.subpixel_rms_px > 0:
        d += noise * np.float32(p.subpixel_rms_px / step)
    if p.disparity_step_px > 0:
        np.round(d, out=d)
    np.maximum(d, np.float32(1.0), out=d)
    z = np.divide(fb / step, d, out=d)
    if p.depth_unit_m > 0:
        unit = np.float32(p.depth_unit_m)
        z *= 1 / unit
        np.round(z, out=z)
        z *= unit
    ok = valid & (z >= p.min_range_m) & (z <= p.max_range_m)
    z *= ok  # (z >= 0: zero where not ok, itself elsewhere)
    return z


def occlusion_mask(depth_m: np.ndarray, fx_px: float, baseline_m: float) -> np.ndarray:
    """(H, W) bool: pixels the right imager (``baseline_m`` to the right of the colour/left
    imager) cannot see, behind nearer surfaces: a point at column u with disparity d (px) is
    hidden when some u' > u has d' - d > u' - u, i.e. when d - u is below the running maximum of
    d' - u' to its right. Exact for a rectified pair, one pass."""
    H, W = depth_m.shape
    valid = depth_m > 0
    h = np.zeros((H, W), np.float32)
    np.divide(np.float32(fx_px * baseline_m), depth_m, out=h, where=valid)
    h -= np.arange(W, dtype=np.float32)[None, :]
    # the running maximum from the right, taken down the columns of the transposed image
    # (numpy accumulates along axis 0 a whole row of lanes at a time, along axis 1 one by one),
    # compared there, and only the 8-bit mask turned back
    hT = np.asarray(cv2.transpose(h), np.float32)  # (W, H)
    ahead = np.empty_like(hT)
    ahead[-1] = -np.inf
    np.maximum.accumulate(hT[:0:-1], axis=0, out=ahead[-2::-1])  # ahead[u]: max over u' > u
    hT += np.float32(0.5)
    hidden = cv2.transpose(np.greater(ahead, hT).view(np.uint8)).view(bool)
    return hidden & valid


def edge_mask(depth_m: np.ndarray, jump: float, half_width_px: int) -> np.ndarray:
    """(H, W) bool: pixels within ``half_width_px`` of a depth edge (neighbours differing by
    more than ``jump`` of the nearer depth, or valid next to invalid)."""
    z = np.asarray(depth_m, np.float32)
    big = np.where(z > 0, z, np.float32(1e4))
    kern = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(z, kern)
    lo = cv2.erode(big, kern)
    edge = (hi - lo) > np.float32(jump) * lo
    if half_width_px > 1:
        size = 2 * half_width_px - 1
        edge = cv2.dilate(edge.view(np.uint8), np.ones((size, size), np.uint8)).view(bool)
    return edge & (z > 0)


# ---------------------------------------------------------------------------------------------
# colour


def vignetting_map(K: CameraIntrinsics, corner_loss: float) -> np.ndarray:
    """(H, W) float32 gain: 1 at the principal point, 1 - ``corner_loss`` at the farthest
    corner, falling with the squared radius."""
    u, v = np.meshgrid(np.arange(K.width, dtype=np.float32), np.arange(K.height, dtype=np.float32))
    r2 = (u - K.cx) ** 2 + (v - K.cy) ** 2
    return (1.0 - corner_loss * r2 / max(float(r2.max()), 1e-9)).astype(np.float32)


_JPEG_LUMA = np.array(
    [
        [16, 11, 10, 16, 24, 40, 51, 61],
        [12, 12, 14, 19, 26, 58, 60, 55],
        [14, 13, 16, 24, 40, 57, 69, 56],
        [14, 17, 22, 29, 51, 87, 80, 62],
        [18, 22, 37, 56, 68, 109, 103, 77],
        [24, 35, 55, 64, 81, 104, 113, 92],
        [49, 64, 78, 87, 103, 121, 120, 101],
        [72, 92, 95, 98, 112, 100, 103, 99],
    ],
    np.float32,
)
_JPEG_CHROMA = np.full((8, 8), 99.0, np.float32)
_JPEG_CHROMA[:4, :4] = [[17, 18, 24, 47], [18, 21, 26, 66], [24, 26, 56, 99], [47, 66, 99, 99]]
"""The JPEG standard's (ITU T.81 Annex K) quantisation tables."""


def _dct_matrix() -> np.ndarray:
    k = np.arange(8)[:, None]
    n = np.arange(8)[None, :]
    D = np.cos(np.pi * (2 * n + 1) * k / 16) * np.sqrt(2 / 8)
    D[0] /= np.sqrt(2)
    return D.astype(np.float32)


_DCT = _dct_matrix()
_DCT_T = np.ascontiguousarray(_DCT.T)
_TILED: dict[tuple[int, int, int, int], np.ndarray] = {}
"""Quantisation tables tiled over a plane, by (table id, quality, height, width)."""


@functools.lru_cache(maxsize=16)
def _quality_tables(quality: int) -> tuple[np.ndarray, np.ndarray]:
    """The (luma, chroma) tables for ``quality`` (cached: the same objects every frame)."""
    return _quality_table(_JPEG_LUMA, quality), _quality_table(_JPEG_CHROMA, quality)


def _quality_table(table: np.ndarray, quality: int) -> np.ndarray:
    """libjpeg's scaling of a base table for ``quality``."""
    q = max(1, min(100, int(quality)))
    scale = 5000 / q if q < 50 else 200 - 2 * q
    return np.clip(np.floor((table * scale + 50) / 100), 1, 255).astype(np.float32)


def _dct_quantise(plane: np.ndarray, table: np.ndarray) -> np.ndarray:
    """A float32 plane (sides multiples of 8) through 8x8 DCT, quantisation with ``table`` and
    the inverse DCT: the loss of JPEG (its entropy coding is lossless). Each 1-D pass is one
    matrix product over all blocks; coefficient (k, l) of a block stays at its pixel (k, l)."""
    h, w = plane.shape
    # (rows, blocks, 8) @ (8, 8): numpy's own stacked product; a 2-D (N, 8) @ (8, 8) would go
    # to BLAS, whose threads cost ten times more CPU on a busy machine
    c = (plane.reshape(h, w // 8, 8) @ _DCT_T).reshape(h // 8, 8, w)
    c = (_DCT @ c).reshape(h, w)
    key = (id(table), int(table[0, 0]), h, w)
    if key not in _TILED:
        _TILED[key] = np.tile(table, (h // 8, w // 8))
    q = _TILED[key]
    np.divide(c, q, out=c)
    np.round(c, out=c)
    np.multiply(c, q, out=c)
    c = (_DCT_T @ c.reshape(h // 8, 8, w)).reshape(h, w // 8, 8)
    return (c @ _DCT).reshape(h, w)


def jpeg_like(rgb: np.ndarray, quality: int, pool: ThreadPoolExecutor | None = None) -> np.ndarray:
    """(H, W, 3) uint8 through JPEG's lossy steps at ``quality``: YCrCb, 4:2:0 chroma, the
    standard tables' quantisation of 8x8 DCT blocks; entropy coding is lossless and skipped, so
    this is a JPEG round trip's loss at a fraction of libjpeg's time. With ``pool`` the chroma
    planes are done there, beside the luma (the same numbers)."""
    if quality <= 0:
        return rgb
    H, W = rgb.shape[:2]
    ph, pw = -H % 16, -W % 16
    img = cv2.copyMakeBorder(rgb, 0, ph, 0, pw, cv2.BORDER_REPLICATE) if ph or pw else rgb
    ycc = cv2.cvtColor(img, cv2.COLOR_RGB2YCrCb)
    y8, cr8, cb8 = cv2.split(ycc)
    # luma: level shift, DCT, quantise; chroma: 4:2:0, then the chroma table on the half planes
    ql, qc = _quality_tables(int(quality))
    chroma = functools.partial(_chroma_420, (cr8, cb8), qc)
    job = pool.submit(chroma) if pool is not None else None
    y = _dct_quantise(_shifted(y8), ql)
    planes = [_to_u8(y, 128.0), *(chroma() if job is None else job.result())]
    return cv2.cvtColor(cv2.merge(planes), cv2.COLOR_YCrCb2RGB)[:H, :W]


def _chroma_420(planes: tuple[np.ndarray, ...], table: np.ndarray) -> list[np.ndarray]:
    """Chroma planes (uint8, sides multiples of 16) through 4:2:0 subsampling, the DCT
    quantisation with ``table`` on the half planes and back up to full size."""
    out = []
    for c8 in planes:
        h, w = c8.shape
        half = cv2.resize(c8, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        half8 = _to_u8(_dct_quantise(_shifted(half), table), 128.0)
        out.append(cv2.resize(half8, (w, h), interpolation=cv2.INTER_LINEAR))
    return out


def _shifted(plane: np.ndarray) -> np.ndarray:
    """uint8 plane - 128 as float32 (JPEG's level shift and the conversion in one pass)."""
    return cv2.subtract(plane, 128.0, dtype=cv2.CV_32F)  # type: ignore[call-overload]


def _to_u8(f: np.ndarray, offset: float = 0.0) -> np.ndarray:
    """float32 + ``offset`` rounded and saturated to uint8 (OpenCV's conversion, one pass)."""
    return cv2.add(f, offset, dtype=cv2.CV_8U)  # type: ignore[call-overload]


def luma(rgb: np.ndarray) -> np.ndarray:
    """(H, W) uint8 Rec. 601 luma."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


# ---------------------------------------------------------------------------------------------
# the model with its state


class _Noise:
    """Standard normals and uniforms read at seeded offsets from buffers drawn once."""

    def __init__(self, rng: np.random.Generator, size: int, uniform: bool = True) -> None:
        self.rng = rng
        self.size = size
        self.normal = rng.standard_normal(2 * size + 4096, dtype=np.float32)
        self.uniform = rng.random(2 * size + 4096 if uniform else 1, dtype=np.float32)

    def take(self, buf: np.ndarray, n: int) -> np.ndarray:
        if n > self.size:  # another image size (the inspection camera): draw afresh
            return (
                self.rng.standard_normal(n, dtype=np.float32)
                if buf is self.normal
                else self.rng.random(n, dtype=np.float32)
            )
        a = int(self.rng.integers(0, len(buf) - n))
        return buf[a : a + n]


@dataclass(frozen=True)
class _SizeMaps:
    """What the model keeps per image size: the vignetting gain (H, W, 3) uint8 (x 1/255),
    each pixel's normalised coordinates (x, y), (H, W) each, and ``pixel_grid``."""

    vig: np.ndarray
    xy: tuple[np.ndarray, np.ndarray]
    grid: np.ndarray


class SensorModel:
    """The realistic sensor of one camera (``params``, intrinsics ``K`` of the images it is
    given, ``seed``; ``buffered``: keep noise buffers for a camera used every frame).
    ``apply()`` turns a clean render into the frame a D435 would deliver;
    ``apply_colour()`` does the colour part alone (the inspection stream). Stateful: the
    exposure and white balance drift between calls with the frames' timestamps."""

    def __init__(
        self, params: SensorParams, K: CameraIntrinsics, seed: int = 0, buffered: bool = True
    ) -> None:
        self.p = params
        self.K = K
        # the colour and the depth paths draw from their own generators, so the depth path can
        # run beside the colour path on another thread and a seed still gives one sequence
        self.rng = np.random.default_rng([seed, 41])
        # buffered=False (a camera used now and then, such as the 1920x1080 inspection stream):
        # no buffers, numbers drawn afresh per image
        n = K.width * K.height if buffered else 0
        self._noise = _Noise(self.rng, 3 * n, uniform=False)
        self._noise_depth = _Noise(np.random.default_rng([seed, 42]), n)
        self._pool: ThreadPoolExecutor | None = None
        self._maps: dict[tuple[int, int], _SizeMaps] = {}
        self._t: float | None = None
        self._ae_gain: float | None = None
        self._drift = np.zeros(3, np.float64)  # log exposure, log red, log blue
        lut = np.sqrt(params.read_noise**2 + params.shot_noise * np.arange(256, dtype=np.float32))
        self._sigma_lut = lut.astype(np.float32)

    def _static(self, K: CameraIntrinsics) -> _SizeMaps:
        """Vignetting gain, normalised pixel coordinates and pixel grid of an image size
        (cached)."""
        key = (K.width, K.height)
        if key not in self._maps:
            rays = distorted_rays(K)
            xy = (
                rays[:, 0].reshape(K.height, K.width).copy(),
                rays[:, 1].reshape(K.height, K.width).copy(),
            )
            vig = np.round(vignetting_map(K, self.p.vignetting) * 255.0).astype(np.uint8)
            self._maps[key] = _SizeMaps(cv2.merge([vig, vig, vig]), xy, pixel_grid(K))
        return self._maps[key]

    def _advance(self, t_s: float, mean_luma: float) -> np.ndarray:
        """Step auto exposure and the drift to ``t_s``; the (3,) RGB gains."""
        p = self.p
        lo, hi = p.ae_gain_range
        target = float(np.clip(p.ae_target_luma / max(mean_luma, 1.0), lo, hi))
        dt = 0.0 if self._t is None else max(0.0, t_s - self._t)
        self._t = t_s
        if self._ae_gain is None:
            self._ae_gain = target
            sig = np.array([p.exposure_drift_sigma, p.white_balance_sigma, p.white_balance_sigma])
            self._drift = self.rng.standard_normal(3) * sig
        else:
            a = math.exp(-dt / max(p.ae_time_s, 1e-6))
            self._ae_gain = target + (self._ae_gain - target) * a
            b = math.exp(-dt / max(p.drift_time_s, 1e-6))
            sig = np.array([p.exposure_drift_sigma, p.white_balance_sigma, p.white_balance_sigma])
            self._drift = self._drift * b + sig * math.sqrt(1 - b * b) * self.rng.standard_normal(3)
        e, r, bl = np.exp(self._drift)
        return np.array([r, 1.0, bl]) * self._ae_gain * e

    def apply(
        self,
        rgb: np.ndarray,
        depth_m: np.ndarray,
        labels: np.ndarray,
        t_s: float,
        motion: CameraMotion,
        cos_view: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb, depth_m, labels) of a clean render at time ``t_s`` (s) taken with ``motion``;
        ``cos_view`` (H, W), the cosine between each pixel's ray and the surface normal,
        drives the grazing-angle holes (None: no grazing holes)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="sim-sensor")
        depth_job = self._pool.submit(self.depth, depth_m, rgb, cos_view)
        valid = depth_m[::8, ::8]
        valid = valid[valid > 0]
        z_typ = float(np.median(valid)) if len(valid) else 3.0
        # the labels' shift and the JPEG chroma go to the depth path's thread (after the
        # depth), which is otherwise done before the colour path
        out, moved = self._geometric(rgb, labels, motion, z_typ, self._pool)
        out = self.apply_colour(out, t_s, self.K, self._pool)
        z = depth_job.result()
        if isinstance(moved, Future):
            moved = moved.result()
        assert moved is not None
        return out, z, moved

    def geometric(
        self, rgb: np.ndarray, labels: np.ndarray | None, motion: CameraMotion, depth_m: float
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Motion blur over the exposure and the rolling shutter's row shifts (labels follow
        the shift, nearest); ``depth_m`` is the depth the translation's flow is taken at."""
        out, moved = self._geometric(rgb, labels, motion, depth_m, None)
        assert not isinstance(moved, Future)
        return out, moved

    def _geometric(
        self,
        rgb: np.ndarray,
        labels: np.ndarray | None,
        motion: CameraMotion,
        depth_m: float,
        pool: ThreadPoolExecutor | None,
    ) -> tuple[np.ndarray, np.ndarray | Future | None]:
        """``geometric``, the labels' remap submitted to ``pool`` when there is one (then the
        labels come back as its future)."""
        if motion.still:
            return rgb, labels
        K = self.K.scaled(rgb.shape[1], rgb.shape[0]) if rgb.shape[1] != self.K.width else self.K
        p = self.p
        moved: np.ndarray | Future | None = labels
        if p.rolling_shutter_s > 0:
            size = self._static(K)
            rs = rolling_shutter_map(motion, K, size.xy, p.rolling_shutter_s, depth_m, size.grid)
            if labels is not None:
                job = functools.partial(
                    cv2.remap, labels, rs, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE
                )
                moved = job() if pool is None else pool.submit(job)
        if p.exposure_s > 0:
            bu, bv = blur_vector_px(motion, K, p.exposure_s, depth_m)
            rgb = motion_blur(rgb, math.hypot(bu, bv), math.atan2(bv, bu))
        if p.rolling_shutter_s > 0:
            rgb = cv2.remap(  # type: ignore[call-overload]
                rgb, rs, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
        return rgb, moved

    def depth(
        self, depth_m: np.ndarray, rgb: np.ndarray | None, cos_view: np.ndarray | None
    ) -> np.ndarray:
        """The D435's depth of a clean depth image (and the colour render, for dark holes)."""
        p = self.p
        n = depth_m.size
        noise = self._noise_depth
        nz = noise.take(noise.normal, n).reshape(depth_m.shape)
        z = stereo_depth(depth_m, p, nz)
        holes = occlusion_mask(depth_m, self.K.fx, p.baseline_m)
        if p.edge_holes_px > 0:
            holes |= edge_mask(depth_m, p.edge_jump, p.edge_holes_px)
        u = noise.take(noise.uniform, n).reshape(depth_m.shape)
        if rgb is not None and p.dark_luma > 0:
            holes |= luma(rgb) < np.float32(p.dark_luma) * u
        if cos_view is not None:
            c0, c1 = (math.cos(math.radians(a)) for a in p.grazing_deg)
            # share of holes: 0 above cos c0 (steeper than grazing_deg[0]), 1 below c1
            # (unclipped: a share over 1 or under 0 compares with u in [0, 1) as 1 or 0 would)
            share = (np.float32(c0) - cos_view) / np.float32(c0 - c1)
            holes |= share > u[::-1, ::-1]
        np.copyto(z, np.float32(0.0), where=holes)
        return z

    def apply_colour(
        self,
        rgb: np.ndarray,
        t_s: float,
        K: CameraIntrinsics,
        pool: ThreadPoolExecutor | None = None,
    ) -> np.ndarray:
        """Exposure and white balance (auto exposure with lag, slow drift), vignetting, shot
        and read noise, JPEG-like compression (its chroma on ``pool`` when given)."""
        p = self.p
        vig = self._static(K).vig
        gains = self._advance(t_s, float(luma(rgb[::8, ::8]).mean()))
        # exposure and white balance: one table per channel; vignetting: a fixed 8-bit gain
        lut = np.clip(np.arange(256)[:, None] * gains[None, :] + 0.5, 0, 255).astype(np.uint8)
        out = cv2.LUT(np.ascontiguousarray(rgb), lut.reshape(256, 1, 3))
        out = cv2.multiply(out, vig, scale=1.0 / 255.0)
        if p.read_noise > 0 or p.shot_noise > 0:
            sigma = cv2.LUT(out, self._sigma_lut)
            n = self._noise.take(self._noise.normal, out.size).reshape(out.shape)
            out = cv2.add(out, cv2.multiply(sigma, n), dtype=cv2.CV_8U)
        return jpeg_like(out, p.jpeg_quality, pool)
