"""The world's true geometry as oriented boxes, for the live view (sim only).

Reads a ``sim.world.World`` by attribute (deck, beams, columns, clutter), so it needs no pybullet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.labels import Label


@dataclass(frozen=True)
class TruthBox:
    """One solid of the true scene, in the world frame."""

    name: str
    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    yaw_rad: float
    label: int
    """Tokaido id, for the colour."""


def _yaw(obj: Any) -> float:
    if getattr(obj, "yaw_rad", None) is not None:
        return float(obj.yaw_rad)
    return math.radians(float(getattr(obj, "yaw_deg", 0.0) or 0.0))


def _get(obj: Any, key: str, default: Any = None) -> Any:
    if isinstance(obj, dict):
        return obj.get(key, default)
    return getattr(obj, key, default)


def world_truth_boxes(world: Any) -> list[TruthBox]:
    """Deck, beams, columns and clutter of ``world`` as boxes (cylinders as their bounding box)."""
    out: list[TruthBox] = []
    deck = _get(world, "deck")
    soffit = float(_get(deck, "soffit", 4.0)) if deck is not None else 4.0
    if deck is not None:
        th = float(_get(deck, "thickness", 0.5))
        out.append(
            TruthBox(
                "deck",
                (float(_get(deck, "x")), float(_get(deck, "y")), soffit + th / 2),
                (float(_get(deck, "length")) / 2, float(_get(deck, "width")) / 2, th / 2),
                _yaw(deck),
                int(Label.SLAB),
            )
        )
    for i, beam in enumerate(_get(world, "beams", None) or []):
        depth = float(_get(beam, "depth"))
        out.append(
            TruthBox(
                f"beam_{i}",
                (float(_get(beam, "x")), float(_get(beam, "y")), soffit - depth / 2),
                (float(_get(beam, "length")) / 2, float(_get(beam, "width")) / 2, depth / 2),
                _yaw(beam),
                int(Label.BEAM),
            )
        )
    for col in _get(world, "columns", None) or []:
        h = float(_get(col, "height", None) or soffit)
        out.append(
            TruthBox(
                str(_get(col, "id")),
                (float(_get(col, "x")), float(_get(col, "y")), h / 2),
                (float(_get(col, "width")) / 2, float(_get(col, "depth")) / 2, h / 2),
                _yaw(col),
                int(Label.COLUMN),
            )
        )
    for i, item in enumerate(_get(world, "clutter", None) or []):
        out.append(_clutter_box(i, item))
    return out


def _clutter_box(i: int, item: Any) -> TruthBox:
    label = _get(item, "label", int(Label.NONBRIDGE))
    if isinstance(label, str):
        label = Label[label.upper()] if label.upper() in Label.__members__ else Label.NONBRIDGE
    size = _get(item, "size", None)
    if size is not None:
        sx, sy, sz = (float(v) for v in np.asarray(size, dtype=float).ravel()[:3])
    else:  # cylinder given by radius and height
        r, sz = float(_get(item, "radius")), float(_get(item, "height"))
        sx = sy = 2 * r
    return TruthBox(
        f"clutter_{i}",
        (float(_get(item, "x")), float(_get(item, "y")), sz / 2),
        (sx / 2, sy / 2, sz / 2),
        _yaw(item),
        int(label),
    )
