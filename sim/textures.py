"""Procedural, seeded, tileable textures and the mip-mapped atlas the renderer samples.

Every material is a square tile of ``TILE`` texels that repeats seamlessly; the scene maps it at a
fixed scale in world units (``texels_per_m``), so a 3 m face shows 3 m of concrete, not one image
stretched over it. Each tile carries ``LEVELS`` mip levels (box-filtered halvings) so that distant
surfaces do not alias into flickering noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

TILE = 1024
"""Texels per tile side at mip level 0 (a power of two)."""
LEVELS = 4
"""Mip levels per material (level l has TILE >> l texels per side)."""


@dataclass(frozen=True)
class Material:
    name: str
    texels_per_m: float
    """Texture scale in world units: level-0 texels per metre."""


MATERIALS: tuple[Material, ...] = (
    Material("concrete", 256.0),
    Material("concrete_low", 256.0),
    Material("soffit", 256.0),
    Material("asphalt", 256.0),
    Material("facade", 64.0),
    Material("foliage", 128.0),
    Material("bark", 256.0),
    Material("embankment", 128.0),
    Material("steel", 256.0),
    Material("sleeper", 256.0),
    Material("crate", 256.0),
    Material("painted", 256.0),
)
MATERIAL_INDEX = {m.name: i for i, m in enumerate(MATERIALS)}


def _noise(rng: np.random.Generator, cells: int, size: int = TILE) -> np.ndarray:
    """Tileable smooth value noise in [-1, 1]: a random ``cells``x``cells`` grid, cubic-upsampled."""
    grid = rng.uniform(-1.0, 1.0, (cells, cells)).astype(np.float32)
    if cells >= size:
        return grid[:size, :size]
    pad = 2
    big = np.pad(grid, pad, mode="wrap")
    scale = size // cells
    up = cv2.resize(
        big, (big.shape[1] * scale, big.shape[0] * scale), interpolation=cv2.INTER_CUBIC
    )
    o = pad * scale
    return up[o : o + size, o : o + size]


def _fbm(rng: np.random.Generator, octaves: tuple[int, ...], gain: float = 0.55) -> np.ndarray:
    out = np.zeros((TILE, TILE), np.float32)
    amp, total = 1.0, 0.0
    for cells in octaves:
        out += amp * _noise(rng, cells)
        total += amp
        amp *= gain
    return out / total


def _grain(rng: np.random.Generator, sigma: float = 0.8) -> np.ndarray:
    """Texel-scale grain, tileable (blur with wrap-around border)."""
    white = rng.normal(0.0, 1.0, (TILE, TILE)).astype(np.float32)
    g = cv2.GaussianBlur(np.pad(white, 8, mode="wrap"), (0, 0), sigma)[8:-8, 8:-8]
    return g / (g.std() + 1e-6)


def _dots(rng: np.random.Generator, n: int, rmin: float, rmax: float) -> np.ndarray:
    """Mask in [0, 1] of ``n`` small discs (bug holes, aggregate) placed with wrap-around."""
    m = np.zeros((TILE + 16, TILE + 16), np.float32)
    xy = rng.uniform(0, TILE, (n, 2))
    rs = rng.uniform(rmin, rmax, n)
    for (x, y), r in zip(xy, rs):
        cv2.circle(m, (int(x) + 8, int(y) + 8), max(1, int(round(r))), 1.0, -1, cv2.LINE_AA)
    m[8:16, :] += m[-8:, :]
    m[-16:-8, :] += m[:8, :]
    m[:, 8:16] += m[:, -8:]
    m[:, -16:-8] += m[:, :8]
    return np.clip(m[8:-8, 8:-8], 0, 1)


def _rgb(gray: np.ndarray, tint: tuple[float, float, float]) -> np.ndarray:
    return np.clip(gray[..., None] * np.array(tint, np.float32)[None, None, :], 0, 255)


def _concrete(rng: np.random.Generator, tpm: float, panel_m: float, low: bool) -> np.ndarray:
    """Cast concrete: grain, blotches, stains, bug holes, formwork panel seams and tie holes."""
    if low:
        g = 150.0 + 3.0 * _fbm(rng, (4, 8)) + 0.8 * _grain(rng, 1.5)
        return _rgb(g, (1.0, 0.99, 0.96))
    g = 148.0 + 16.0 * _fbm(rng, (4, 8, 16, 32, 64)) + 12.0 * _grain(rng, 0.7)
    # water stains: dark streaks running down (texture v = up), patchy
    streak = _noise(rng, 16)
    runs0 = np.clip(_noise(rng, 32) * 0.5 + 0.5, 0, 1) ** 3
    runs = cv2.blur(np.pad(runs0, ((64, 64), (0, 0)), mode="wrap"), (3, 97))[64:-64]
    g -= 40.0 * np.clip(streak, 0, 1) * runs
    # efflorescence: light patches
    g += 25.0 * np.clip(_fbm(rng, (8, 16, 32)) - 0.35, 0, 1)
    # formwork: panel tone, horizontal and vertical seams, tie holes
    panel = int(round(panel_m * tpm))
    n_p = max(1, TILE // panel)
    tone = rng.normal(0.0, 6.0, (n_p + 1, n_p + 1)).astype(np.float32)
    iy, ix = np.indices((TILE, TILE))
    g += tone[iy // panel % (n_p + 1), (ix // (panel // 2)) % (n_p + 1)]
    seam_h = (iy % panel) < 2
    seam_v = (ix % (panel // 2)) < 2
    g[seam_h] -= 28.0
    g[seam_v] -= 14.0
    ties = np.zeros((TILE, TILE), np.float32)
    step = panel // 2
    for y in range(step // 2, TILE, step):
        for x in range(step // 2, TILE, step):
            cv2.circle(ties, (x, y), 5, 1.0, -1, cv2.LINE_AA)
    g -= 55.0 * ties
    holes = _dots(rng, 4000, 1.0, 2.8)
    g -= 80.0 * holes
    return _rgb(g, (1.0, 0.985, 0.95))


def _asphalt(rng: np.random.Generator) -> np.ndarray:
    g = 92.0 + 10.0 * _fbm(rng, (4, 8, 16, 32)) + 7.0 * _grain(rng, 0.8)
    g += 28.0 * _dots(rng, 9000, 0.8, 2.2)  # light aggregate
    g -= 15.0 * _dots(rng, 3000, 1.0, 3.0)
    # gravel patches: lighter, coarser
    gravel = np.clip(_fbm(rng, (4, 8)) * 2.0, 0, 1)
    g = g * (1 - 0.35 * gravel) + gravel * 0.35 * (120 + 30 * _grain(rng, 1.2))
    return _rgb(g, (1.0, 0.98, 0.94))


def _facade(rng: np.random.Generator, tpm: float) -> np.ndarray:
    g = 175.0 + 10.0 * _fbm(rng, (8, 16, 64)) + 5.0 * _grain(rng, 0.8)
    img = _rgb(g, (1.0, 0.93, 0.84))
    floor = int(3.2 * tpm)  # 3.2 m storey
    bay = int(2.0 * tpm)
    for y0 in range(0, TILE, floor // 2):
        for x0 in range(0, TILE, bay // 2):
            y1, x1 = y0 + int(0.9 * tpm) // 2, x0 + int(0.35 * tpm) // 2
            shade = rng.uniform(105, 140)
            cv2.rectangle(
                img,
                (x1, y1),
                (x1 + int(1.2 * tpm) // 2, y1 + int(1.4 * tpm) // 2),
                (shade, shade * 1.05, shade * 1.15),
                -1,
            )
    return img


def _foliage(rng: np.random.Generator) -> np.ndarray:
    g = 0.5 + 0.5 * _fbm(rng, (8, 16, 32, 64, 128))
    leaves = _dots(rng, 12000, 1.0, 3.5)
    g = np.clip(0.7 * g + 0.25 * leaves * rng.uniform(0.3, 1.0), 0, 1.2)
    img = np.stack([40 + 50 * g, 70 + 90 * g, 30 + 35 * g], axis=-1)
    return np.clip(img, 0, 255)


def _plain(rng: np.random.Generator, base: float, amp: float, grain: float, tint) -> np.ndarray:
    g = base + amp * _fbm(rng, (4, 16, 64)) + grain * _grain(rng, 0.8)
    return _rgb(g, tint)


def _bark(rng: np.random.Generator) -> np.ndarray:
    g = 90.0 + 25.0 * _fbm(rng, (8, 32)) + 12.0 * _grain(rng, 0.8)
    lines = _noise(rng, 64)
    lines = cv2.resize(lines[:1, :], (TILE, TILE), interpolation=cv2.INTER_LINEAR)
    g -= 30.0 * np.clip(lines, 0, 1)
    return _rgb(g, (1.0, 0.8, 0.6))


def _sleeper(rng: np.random.Generator) -> np.ndarray:
    g = 120.0 + 20.0 * _fbm(rng, (4, 16, 64)) + 10.0 * _grain(rng, 0.8)
    return _rgb(g, (1.0, 0.85, 0.65))


def _crate(rng: np.random.Generator, tpm: float) -> np.ndarray:
    g = 150.0 + 12.0 * _fbm(rng, (8, 32)) + 8.0 * _grain(rng, 0.8)
    iy, ix = np.indices((TILE, TILE))
    board = int(0.15 * tpm)
    g[(iy % board) < 3] -= 50.0
    g[(ix % (4 * board)) < 6] -= 30.0
    return _rgb(g, (1.0, 0.8, 0.55))


def _build(name: str, rng: np.random.Generator, tpm: float) -> np.ndarray:
    if name == "concrete":
        return _concrete(rng, tpm, 1.2, low=False)
    if name == "concrete_low":
        return _concrete(rng, tpm, 1.2, low=True)
    if name == "soffit":
        return _concrete(rng, tpm, 2.4, low=False)
    if name == "asphalt":
        return _asphalt(rng)
    if name == "facade":
        return _facade(rng, tpm)
    if name == "foliage":
        return _foliage(rng)
    if name == "bark":
        return _bark(rng)
    if name == "embankment":
        return _plain(rng, 130.0, 30.0, 14.0, (1.0, 0.95, 0.85))
    if name == "steel":
        return _plain(rng, 120.0, 15.0, 6.0, (0.95, 0.95, 1.0))
    if name == "sleeper":
        return _sleeper(rng)
    if name == "crate":
        return _crate(rng, tpm)
    if name == "painted":
        return _plain(rng, 150.0, 12.0, 5.0, (1.2, 0.9, 0.25))
    raise KeyError(name)


@dataclass(frozen=True)
class TextureAtlas:
    """All materials' mip pyramids in one flat array, for one gather per frame."""

    texels: np.ndarray
    """(N,) uint32: RGBA bytes packed (view as uint8 to unpack)."""
    offsets: np.ndarray
    """(n_materials, LEVELS) int64: first texel of each material's level."""
    texels_per_m: np.ndarray
    """(n_materials,) float32."""


_CACHE: dict[int, TextureAtlas] = {}


def build_atlas(seed: int) -> TextureAtlas:
    """The atlas for a world seed (cached: building all materials takes about a second)."""
    if seed in _CACHE:
        return _CACHE[seed]
    if len(_CACHE) >= 4:  # each atlas is ~70 MB
        _CACHE.pop(next(iter(_CACHE)))
    chunks, offsets, pos = [], np.zeros((len(MATERIALS), LEVELS), np.int64), 0
    for mi, mat in enumerate(MATERIALS):
        rng = np.random.default_rng([seed, mi])
        img = np.clip(_build(mat.name, rng, mat.texels_per_m), 0, 255).astype(np.float32)
        for lvl in range(LEVELS):
            offsets[mi, lvl] = pos
            q = np.clip(np.round(img), 0, 255).astype(np.uint8)
            rgba = np.concatenate([q, np.full(q.shape[:2] + (1,), 255, np.uint8)], -1)
            chunks.append(rgba.reshape(-1, 4).view(np.uint32).ravel())
            pos += q.shape[0] * q.shape[1]
            img = cv2.resize(
                img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA
            )
    atlas = TextureAtlas(
        np.concatenate(chunks),
        offsets,
        np.array([m.texels_per_m for m in MATERIALS], np.float32),
    )
    _CACHE[seed] = atlas
    return atlas
