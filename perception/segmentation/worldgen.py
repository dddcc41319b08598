"""Random bridge worlds for training data, as world-file mappings (the DESIGN.md contract).

``random_world_spec(seed)`` returns the mapping a ``sim/worlds/*.yaml`` file would hold: a deck of
random size, height and heading; one to three rows of columns (square, rectangular or wall-like
piers, optionally skewed), beams or none, rails or none, clutter boxes and posts, uniform or
textured concrete, and a texture seed. The simulator validates it like any world file. Pure
numpy: nothing here knows about the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

TEXTURE_SEED_BASE = 10_000
"""Texture seeds of generated worlds start here, far from the shipped worlds' seeds (0, 1, ...)."""


@dataclass(frozen=True)
class WorldGenParams:
    """Ranges of the generated bridges (metres, degrees)."""

    deck_length: tuple[float, float] = (10.0, 30.0)
    deck_width: tuple[float, float] = (4.5, 10.0)
    soffit: tuple[float, float] = (2.5, 6.0)
    thickness: tuple[float, float] = (0.5, 1.2)
    column_size: tuple[float, float] = (0.45, 1.7)
    max_columns_along: int = 5
    clutter_max: int = 10
    rails_prob: float = 0.7
    low_texture_prob: float = 0.3
    beams_prob: float = 0.65
    skew_prob: float = 0.3


def _r(x: float) -> float:
    return round(float(x), 3)


def random_world_spec(
    seed: int, params: WorldGenParams | None = None, attempt: int = 0
) -> dict[str, Any]:
    """A random world mapping; ``attempt`` re-draws a world the simulator rejected."""
    p = params or WorldGenParams()
    rng = np.random.default_rng([seed, attempt, 4242])
    L = rng.uniform(*p.deck_length)
    W = rng.uniform(*p.deck_width)
    soffit = rng.uniform(*p.soffit)
    yaw = rng.uniform(-math.pi, math.pi)
    cx, cy = rng.uniform(-5, 5, size=2)
    c, s = math.cos(yaw), math.sin(yaw)

    def world(lx: float, ly: float) -> tuple[float, float]:
        return cx + lx * c - ly * s, cy + lx * s + ly * c

    skew = math.radians(rng.uniform(-30, 30)) if rng.uniform() < p.skew_prob else 0.0
    n_rows = int(rng.choice([1, 2, 2, 3]))
    wall = n_rows == 1 and rng.uniform() < 0.4
    n_along = int(rng.integers(1, p.max_columns_along + 1))
    n_along = max(1, min(n_along, int(L // 4.0)))
    square = rng.uniform() < 0.5
    cw = rng.uniform(*p.column_size)
    cd = cw if square else rng.uniform(*p.column_size)
    if wall:
        cd = rng.uniform(0.4, 0.7) * W
        cw = rng.uniform(0.4, 1.0)
    # column centres in the deck frame
    margin_y = max(cw, cd) / 2 + 0.5
    rows = [0.0] if n_rows == 1 else list(np.linspace(-W / 2 + margin_y, W / 2 - margin_y, n_rows))
    if n_rows > 1 and rows[1] - rows[0] < max(cw, cd) + 1.0:
        rows = [0.0]
    margin_x = max(cw, cd) / 2 + 1.0
    along = (
        [0.0] if n_along == 1 else list(np.linspace(-L / 2 + margin_x, L / 2 - margin_x, n_along))
    )
    columns, beams = [], []
    k = 0
    jitter_yaw = rng.uniform() < 0.2
    for lx in along:
        for ly in rows:
            k += 1
            x, y = world(lx + (math.tan(skew) * ly if skew else 0.0), ly)
            cyaw = yaw + skew + (math.radians(rng.uniform(-12, 12)) if jitter_yaw else 0.0)
            columns.append(
                {
                    "id": f"C{k}",
                    "x": _r(x),
                    "y": _r(y),
                    "width": _r(cw),
                    "depth": _r(cd),
                    "yaw_deg": _r(math.degrees(cyaw)),
                }
            )
        if rng.uniform() < p.beams_prob:
            depth = rng.uniform(0.4, min(1.4, soffit - 1.0))
            bx, by = world(lx, 0.0)
            beams.append(
                {
                    "x": _r(bx),
                    "y": _r(by),
                    "length": _r(W),
                    "width": _r(rng.uniform(0.4, 1.0)),
                    "depth": _r(depth),
                    "yaw_deg": _r(math.degrees(yaw) + 90.0),
                }
            )
    # clutter on the floor, away from columns and the robot's start
    robot_l = (-L / 2 - 1.0, 0.0)
    keep_out = [
        ((lx + (math.tan(skew) * ly if skew else 0.0), ly), math.hypot(cw, cd) / 2 + 0.3)
        for lx in along
        for ly in rows
    ]
    keep_out.append((robot_l, 0.8))
    clutter = []
    for _ in range(int(rng.integers(0, p.clutter_max + 1))):
        lx, ly = rng.uniform(-L / 2 - 1.5, L / 2 + 1.5), rng.uniform(-W / 2 - 4.0, W / 2 + 4.0)
        post = rng.uniform() < 0.45
        size = (rng.uniform(0.3, 2.2), rng.uniform(0.3, 2.2), rng.uniform(0.3, 2.0))
        radius = rng.uniform(0.05, 0.35)
        reach = radius if post else math.hypot(size[0], size[1]) / 2
        if any(math.hypot(lx - ox, ly - oy) < r + reach + 0.1 for (ox, oy), r in keep_out):
            continue
        keep_out.append(((lx, ly), reach))
        x, y = world(lx, ly)
        if post:
            clutter.append(
                {
                    "type": "cylinder",
                    "x": _r(x),
                    "y": _r(y),
                    "radius": _r(radius),
                    "height": _r(rng.uniform(0.5, min(4.0, soffit - 0.2))),
                    "label": "nonstructural",
                }
            )
        else:
            clutter.append(
                {
                    "type": "box",
                    "x": _r(x),
                    "y": _r(y),
                    "size": [_r(v) for v in size],
                    "yaw_deg": _r(rng.uniform(-180, 180)),
                    "label": "nonbridge" if rng.uniform() < 0.8 else "nonstructural",
                }
            )
    rx, ry = world(*robot_l)
    return {
        "name": f"random-{seed:04d}",
        "seed": TEXTURE_SEED_BASE + seed,
        "low_texture": bool(rng.uniform() < p.low_texture_prob),
        "bridge": {
            "deck": {
                "x": _r(cx),
                "y": _r(cy),
                "length": _r(L),
                "width": _r(W),
                "thickness": _r(rng.uniform(*p.thickness)),
                "soffit": _r(soffit),
                "yaw_deg": _r(math.degrees(yaw)),
            },
            "beams": beams,
            "columns": columns,
            "rails": bool(rng.uniform() < p.rails_prob),
        },
        "clutter": clutter,
        "robot": {"model": "burger", "x": _r(rx), "y": _r(ry), "yaw_deg": _r(math.degrees(yaw))},
    }
