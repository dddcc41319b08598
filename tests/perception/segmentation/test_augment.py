"""Photometric domain randomisation: seeded, shape-preserving, and actually changing the image."""

from __future__ import annotations

import numpy as np

from perception.segmentation.augment import PhotometricParams, photometric


def image() -> np.ndarray:
    rng = np.random.default_rng(0)
    img = np.full((60, 80, 3), 128, np.uint8)
    img[:, 40:] = (200, 60, 60)
    return np.clip(img + rng.integers(-10, 10, img.shape), 0, 255).astype(np.uint8)


def test_same_seed_same_image_other_seed_other_image() -> None:
    a = photometric(image(), np.random.default_rng(3))
    b = photometric(image(), np.random.default_rng(3))
    c = photometric(image(), np.random.default_rng(4))
    assert a.shape == (60, 80, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_identity_parameters_leave_the_image_nearly_alone() -> None:
    still = PhotometricParams(
        exposure_stops=0.0,
        gamma=(1.0, 1.0),
        contrast=(1.0, 1.0),
        saturation=(1.0, 1.0),
        channel_gain=0.0,
        gradient=0.0,
        vignette=0.0,
        noise_sigma=(0.0, 0.0),
        blur_prob=0.0,
    )
    out = photometric(image(), np.random.default_rng(0), still)
    assert np.abs(out.astype(int) - image().astype(int)).max() <= 1


def test_exposure_only_scales_brightness() -> None:
    brighter = PhotometricParams(
        exposure_stops=1.0,
        gamma=(1.0, 1.0),
        contrast=(1.0, 1.0),
        saturation=(1.0, 1.0),
        channel_gain=0.0,
        gradient=0.0,
        vignette=0.0,
        noise_sigma=(0.0, 0.0),
        blur_prob=0.0,
    )
    img = np.full((4, 4, 3), 64, np.uint8)
    out = photometric(img, np.random.default_rng(1), brighter)
    # the draw after the three (zero-width) channel gains is the exposure
    replay = np.random.default_rng(1)
    replay.uniform(size=3)
    gain = 2.0 ** replay.uniform(-1.0, 1.0)
    assert np.all(np.abs(out.astype(float) - min(255.0, 64 * gain)) <= 1.0)
