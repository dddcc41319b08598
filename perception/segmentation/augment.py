"""Photometric domain randomisation of rendered views (colour, lighting, exposure, noise, blur).

Geometry is left alone, so the label image of a view stays valid. Everything draws from the
``numpy.random.Generator`` it is given: the same seed gives the same image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class PhotometricParams:
    """Ranges of the random photometric changes (each drawn uniformly unless said otherwise)."""

    exposure_stops: float = 1.0
    """Global exposure change, +- this many stops (gain 2**x)."""
    gamma: tuple[float, float] = (0.7, 1.4)
    """Tone-curve exponent range."""
    contrast: tuple[float, float] = (0.7, 1.3)
    """Contrast gain around the image mean."""
    saturation: tuple[float, float] = (0.5, 1.4)
    """Saturation gain (0 = grey)."""
    channel_gain: float = 0.12
    """White-balance error: each channel's gain in 1 +- this."""
    gradient: float = 0.35
    """Strength of a linear lighting gradient across the image (0 = none)."""
    vignette: float = 0.3
    """Darkening at the corners, fraction of brightness (drawn in 0..this)."""
    noise_sigma: tuple[float, float] = (0.0, 8.0)
    """Gaussian sensor noise standard deviation, in 0..255 units."""
    blur_prob: float = 0.4
    """Probability of a Gaussian or motion blur."""
    blur_max_px: int = 5
    """Largest blur kernel, pixels at 640x480 (scaled with the image width)."""


def photometric(
    rgb: np.ndarray, rng: np.random.Generator, params: PhotometricParams | None = None
) -> np.ndarray:
    """A randomised copy of an (H, W, 3) uint8 RGB image."""
    p = params or PhotometricParams()
    h, w = rgb.shape[:2]
    img = rgb.astype(np.float32) / 255.0

    # white balance and exposure
    gains = 1.0 + rng.uniform(-p.channel_gain, p.channel_gain, size=3)
    img *= (gains * 2.0 ** rng.uniform(-p.exposure_stops, p.exposure_stops)).astype(np.float32)

    # lighting: linear gradient in a random direction and a vignette
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    xn, yn = (xx - w / 2) / (w / 2), (yy - h / 2) / (h / 2)
    ang = rng.uniform(0, 2 * np.pi)
    shade = 1.0 + rng.uniform(0, p.gradient) * (np.cos(ang) * xn + np.sin(ang) * yn) / 2
    shade *= 1.0 - rng.uniform(0, p.vignette) * np.clip((xn**2 + yn**2) / 2, 0, 1)
    img *= shade[..., None]

    # contrast and saturation
    mean = float(img.mean())
    img = (img - mean) * rng.uniform(*p.contrast) + mean
    grey = img.mean(axis=2, keepdims=True)
    img = grey + (img - grey) * rng.uniform(*p.saturation)

    # tone curve
    img = np.clip(img, 0.0, 1.0) ** rng.uniform(*p.gamma)

    out = img * 255.0
    # blur (defocus or motion), then noise (the sensor adds it after the optics)
    if rng.uniform() < p.blur_prob:
        k = max(3, int(round(p.blur_max_px * w / 640)) | 1)
        k = int(rng.integers(1, k // 2 + 1)) * 2 + 1
        if rng.uniform() < 0.5:
            out = cv2.GaussianBlur(out, (k, k), 0)
        else:
            line = np.zeros((k, k), np.float32)
            line[k // 2, :] = 1.0 / k
            rot = cv2.getRotationMatrix2D((k / 2 - 0.5, k / 2 - 0.5), rng.uniform(0, 180), 1.0)
            kernel = np.asarray(cv2.warpAffine(line, rot, (k, k)), np.float32)
            kernel /= max(float(kernel.sum()), 1e-6)
            out = cv2.filter2D(out, -1, kernel)
    sigma = rng.uniform(*p.noise_sigma)
    if sigma > 0:
        out = out + rng.normal(0.0, sigma, size=out.shape).astype(np.float32)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class CameraParams:
    """What a real camera adds on top of the photometric changes, drawn per training sample."""

    photometric_prob: float = 0.6
    """Probability of ``photometric`` (colour, exposure, light, blur, noise)."""
    jpeg_prob: float = 0.5
    """Probability of a JPEG round trip."""
    jpeg_quality: tuple[int, int] = (30, 95)
    """JPEG quality range (inclusive)."""


MILD = PhotometricParams(exposure_stops=0.6, noise_sigma=(0.0, 6.0), blur_prob=0.3)
"""Milder photometric ranges for images that already are real photographs or augmented renders."""


def jpeg(rgb: np.ndarray, quality: int) -> np.ndarray:
    """An (H, W, 3) uint8 RGB image after JPEG compression at ``quality`` (1..100) and decoding:
    the block and ringing artefacts of compressed camera streams."""
    ok, buf = cv2.imencode(
        ".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    )
    decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
    if decoded is None:
        raise ValueError("JPEG round trip failed")
    return np.ascontiguousarray(decoded[..., ::-1])


def camera(
    rgb: np.ndarray, rng: np.random.Generator, params: CameraParams | None = None
) -> np.ndarray:
    """Photometric changes (milder ranges) and JPEG compression, each with its probability."""
    p = params or CameraParams()
    out = rgb
    if rng.uniform() < p.photometric_prob:
        out = photometric(out, rng, MILD)
    if rng.uniform() < p.jpeg_prob:
        out = jpeg(out, int(rng.integers(p.jpeg_quality[0], p.jpeg_quality[1] + 1)))
    return out
