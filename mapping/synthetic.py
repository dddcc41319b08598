"""Synthetic column point clouds for tests and benchmarks (what a SLAM map of a column looks like).

Points are sampled on the side faces of vertical boxes that a viewpoint can see, with Gaussian
noise, a visible-height limit and optional outliers; nothing here is used by the mission.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mapping.boxes import FACE_NORMALS_LOCAL


@dataclass(frozen=True)
class TrueColumn:
    """A ground-truth column: footprint centre, [width along yaw, depth across], yaw, height."""

    x: float
    y: float
    width: float
    depth: float
    yaw_rad: float
    height: float = 4.0


def visible_faces(col: TrueColumn, viewpoints_xy: np.ndarray) -> list[int]:
    """Faces (0: +x 1: +y 2: -x 3: -y) whose outside some viewpoint (N, 2) lies on."""
    vps = np.asarray(viewpoints_xy, dtype=float).reshape(-1, 2)
    c, s = np.cos(col.yaw_rad), np.sin(col.yaw_rad)
    rot = np.array([[c, -s], [s, c]])
    local = (vps - [col.x, col.y]) @ rot
    half = np.array([col.width, col.depth]) / 2.0
    faces = []
    for f, n in enumerate(FACE_NORMALS_LOCAL):
        axis = f % 2
        if np.any(local @ n > half[axis]):
            faces.append(f)
    return faces


def sample_column(
    col: TrueColumn,
    faces: list[int],
    rng: np.random.Generator,
    density_per_m2: float = 150.0,
    noise_m: float = 0.01,
    z_visible_m: float = 2.5,
    face_fraction: float = 1.0,
) -> np.ndarray:
    """(N, 3) points on the given faces up to ``z_visible_m`` high, with isotropic noise.

    ``face_fraction`` < 1 keeps only that central share of each face's width (a partial view).
    """
    c, s = np.cos(col.yaw_rad), np.sin(col.yaw_rad)
    rot = np.array([[c, -s], [s, c]])
    half = np.array([col.width, col.depth]) / 2.0
    zt = min(z_visible_m, col.height)
    out = []
    for f in faces:
        axis = f % 2
        along = half[1 - axis] * face_fraction
        area = 2 * along * zt
        n = rng.poisson(density_per_m2 * area)
        t = rng.uniform(-along, along, n)
        local = np.zeros((n, 2))
        local[:, axis] = FACE_NORMALS_LOCAL[f][axis] * half[axis]
        local[:, 1 - axis] = t
        xy = local @ rot.T + [col.x, col.y]
        z = rng.uniform(0.0, zt, n)
        out.append(np.column_stack([xy, z]))
    pts = np.concatenate(out) if out else np.zeros((0, 3))
    return pts + rng.normal(0.0, noise_m, pts.shape)


def sample_outliers(
    n: int, rng: np.random.Generator, lo: tuple[float, float, float], hi: tuple[float, float, float]
) -> np.ndarray:
    """(n, 3) points uniform in the axis-aligned box ``lo``..``hi`` (clutter, bad depth)."""
    return rng.uniform(lo, hi, (n, 3))


@dataclass
class SyntheticSurvey:
    """A SLAM-like map of columns and background points, observed frame by frame.

    Map points are sampled once on the columns' faces (label column) and on the floor and
    clutter (other labels); each frame a robot on ``path_xy`` sees the points within
    ``range_m`` and the camera's field of view, on faces turned towards it, and each seen point
    gets its true label with probability ``label_accuracy``, a random wrong one otherwise.
    """

    columns: list[TrueColumn]
    path_xy: np.ndarray
    """(F, 2) robot positions; the camera looks along the path direction."""
    n_background: int = 40000
    column_density_per_m2: float = 120.0
    noise_m: float = 0.01
    label_accuracy: float = 0.9
    range_m: float = 4.0
    hfov_rad: float = float(np.deg2rad(60.0))
    z_visible_m: float = 2.5
    seed: int = 0
    look_at_columns: bool = True
    """The camera looks at the nearest column (an inspection survey); else along the path."""
    ids: np.ndarray = field(init=False)
    xyz: np.ndarray = field(init=False)
    labels: np.ndarray = field(init=False)
    normals_xy: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        rng = np.random.default_rng(self.seed)
        xyz, lab, nrm = [], [], []
        for col in self.columns:
            for f in range(4):
                p = sample_column(
                    col, [f], rng, self.column_density_per_m2, self.noise_m, self.z_visible_m
                )
                c, s = np.cos(col.yaw_rad), np.sin(col.yaw_rad)
                n = np.array([[c, -s], [s, c]]) @ FACE_NORMALS_LOCAL[f]
                xyz.append(p)
                lab.append(np.full(len(p), 4))
                nrm.append(np.tile(n, (len(p), 1)))
        lo = self.path_xy.min(axis=0) - 3.0
        hi = self.path_xy.max(axis=0) + 3.0
        floor = np.column_stack(
            [rng.uniform(lo, hi, (self.n_background, 2)), rng.normal(0, 0.01, self.n_background)]
        )
        keep = np.ones(len(floor), dtype=bool)
        for col in self.columns:
            d = np.abs(floor[:, :2] - [col.x, col.y]).max(axis=1)
            keep &= d > max(col.width, col.depth)
        floor = floor[keep]
        xyz.append(floor)
        lab.append(np.full(len(floor), 1))
        nrm.append(np.full((len(floor), 2), np.nan))
        self.xyz = np.concatenate(xyz)
        self.labels = np.concatenate(lab).astype(np.uint8)
        self.normals_xy = np.concatenate(nrm)
        self.ids = np.arange(len(self.xyz), dtype=np.int64)
        self._rng = np.random.default_rng(self.seed + 1)

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids, labels, camera xy) of frame ``i``: what SLAM and the segmenter report."""
        pos = self.path_xy[i]
        nxt = self.path_xy[min(i + 1, len(self.path_xy) - 1)]
        prv = self.path_xy[max(i - 1, 0)]
        if self.look_at_columns:
            centers = np.array([[c.x, c.y] for c in self.columns])
            near = centers[np.argmin(np.linalg.norm(centers - pos, axis=1))]
            head = np.arctan2(*(near - pos)[::-1])
        else:
            head = np.arctan2(*(nxt - prv)[::-1])
        d = self.xyz[:, :2] - pos
        dist = np.hypot(d[:, 0], d[:, 1])
        bearing = np.abs((np.arctan2(d[:, 1], d[:, 0]) - head + np.pi) % (2 * np.pi) - np.pi)
        facing = ~(np.einsum("ij,ij->i", np.nan_to_num(self.normals_xy), d) > 0)
        seen = (dist < self.range_m) & (bearing < self.hfov_rad / 2) & facing
        seen &= self._rng.random(len(seen)) < 0.3  # SLAM matches a share of the points per frame
        ids = self.ids[seen]
        labels = self.labels[seen].copy()
        wrong = self._rng.random(len(ids)) > self.label_accuracy
        labels[wrong] = self._rng.integers(1, 9, wrong.sum())
        return ids, labels, pos
