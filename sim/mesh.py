"""The scene as data: triangles with render attributes, collision primitives, ground light."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Primitive:
    """A static collision body: an upright box (size = extents) or cylinder (size = 2r, 2r, h)."""

    kind: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw_rad: float
    label: int


@dataclass
class SceneMesh:
    """Triangles of the whole scene with per-triangle render attributes."""

    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    triangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    labels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    materials: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    uv_axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 8), np.float32))
    """(T, 8): u = hit . [0:3] + [3], v = hit . [4:7] + [7] (metres on the face plane)."""
    corner_light: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    """(T, 3): light factor at each corner (1 = nominal), baked with sky and sun occlusion."""
    primitives: list[Primitive] = field(default_factory=list)
    ground: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    """(T,) True for the ground plane's triangles (the renderer intersects z = 0 analytically)."""
    ground_light: GroundLight | None = None


@dataclass(frozen=True)
class GroundLight:
    """Baked light on the ground plane z = 0: a grid, bilinear lookup, edge values beyond."""

    origin_xy: tuple[float, float]
    res_m: float
    light: np.ndarray
    """(H, W) float32; cell (i, j) centre at origin + (j, i) * res."""
