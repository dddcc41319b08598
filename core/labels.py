"""Tokaido bridge-component class ids (the segmentation models' output)."""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class Label(IntEnum):
    UNLABELED = 0
    NONBRIDGE = 1
    SLAB = 2
    BEAM = 3
    COLUMN = 4
    NONSTRUCTURAL = 5
    RAIL = 6
    SLEEPER = 7
    OTHER = 8


NUM_CLASSES = 9
"""Number of ids, unlabeled included."""

LABEL_NAMES: tuple[str, ...] = tuple(label.name.lower() for label in Label)

LABEL_COLORS = np.array(
    [
        [0, 0, 0],
        [70, 130, 180],
        [220, 220, 0],
        [255, 128, 0],
        [220, 20, 60],
        [0, 200, 100],
        [160, 32, 240],
        [139, 90, 43],
        [128, 128, 128],
    ],
    dtype=np.uint8,
)
"""(9, 3) RGB colour per id, for overlays and label PNG previews."""


def label_by_name(name: str) -> Label:
    """Label from its lower-case Tokaido class name (``column``, ``nonbridge`` ...)."""
    try:
        return Label[name.upper()]
    except KeyError:
        raise ValueError(
            f"unknown label {name!r} (expected one of {', '.join(LABEL_NAMES)})"
        ) from None


def colorize(labels: np.ndarray) -> np.ndarray:
    """(H, W) ids to an (H, W, 3) uint8 RGB preview."""
    return LABEL_COLORS[np.clip(labels, 0, NUM_CLASSES - 1)]
