"""The map: points with stable ids, and keyframes with their observations and covisibility.

A point's id is its row in the arrays and is never reused, so ids stay valid for the mission's
label votes for as long as the point lives; culled points are only flagged dead.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from core.geometry import Pose2D
from perception.slam.features import Features


@dataclass(eq=False)
class Keyframe:
    """A frame kept in the map: its pose (refined by BA), keypoints and which points they see."""

    index: int
    t: float
    T_map_cam: np.ndarray
    """(4, 4), updated in place by local bundle adjustment."""
    feats: Features
    point_ids: np.ndarray
    """(N,) int64 map point id seen by each keypoint, -1 where none."""
    covis: Counter = field(default_factory=Counter)
    """Keyframe index -> number of map points both observe."""
    odom: Pose2D | None = None
    """Wheel odometry's pose when the keyframe was taken (None without odometry)."""
    frame_no: int = 0
    """Frames passed to ``track`` up to it (the odometry's sigmas grow with the frames between)."""


class MapPoints:
    """Growable column store of map points."""

    def __init__(self, capacity: int = 4096) -> None:
        self.n = 0
        self.xyz = np.zeros((capacity, 3))
        self.desc = np.zeros((capacity, 32), np.uint8)
        self.view_dir = np.zeros((capacity, 3))
        """Unit vector from the point to the camera that created it."""
        self.ref_dist = np.zeros(capacity)
        """Distance of the creating camera (metres)."""
        self.ref_octave = np.zeros(capacity, np.int64)
        self.n_obs = np.zeros(capacity, np.int64)
        """Keyframes observing the point."""
        self.n_visible = np.zeros(capacity, np.int64)
        """Tracked frames whose frustum contained it."""
        self.n_found = np.zeros(capacity, np.int64)
        """Tracked frames where it was an inlier."""
        self.first_kf = np.zeros(capacity, np.int64)
        self.alive = np.zeros(capacity, bool)

    def _grow(self, need: int) -> None:
        cap = len(self.alive)
        if need <= cap:
            return
        new = max(need, 2 * cap)
        for name in (
            "xyz",
            "desc",
            "view_dir",
            "ref_dist",
            "ref_octave",
            "n_obs",
            "n_visible",
            "n_found",
            "first_kf",
            "alive",
        ):
            old = getattr(self, name)
            arr = np.zeros((new,) + old.shape[1:], old.dtype)
            arr[:cap] = old
            setattr(self, name, arr)

    def add(
        self,
        xyz: np.ndarray,
        desc: np.ndarray,
        cam_center: np.ndarray,
        octave: np.ndarray,
        kf_index: int,
    ) -> np.ndarray:
        """Append points (N, 3) seen from ``cam_center``; returns their new ids (N,)."""
        k = len(xyz)
        ids = np.arange(self.n, self.n + k, dtype=np.int64)
        self._grow(self.n + k)
        d = cam_center[None, :] - xyz
        dist = np.linalg.norm(d, axis=1)
        s = slice(self.n, self.n + k)
        self.xyz[s] = xyz
        self.desc[s] = desc
        self.view_dir[s] = d / np.maximum(dist, 1e-9)[:, None]
        self.ref_dist[s] = dist
        self.ref_octave[s] = octave
        self.n_obs[s] = 1
        self.n_visible[s] = 1
        self.n_found[s] = 1
        self.first_kf[s] = kf_index
        self.alive[s] = True
        self.n += k
        return ids

    def alive_ids(self) -> np.ndarray:
        return np.flatnonzero(self.alive[: self.n]).astype(np.int64)

    def cull(self, min_visible: int, min_found_ratio: float) -> np.ndarray:
        """Flag points dead that were rarely found where they should have been; returns their ids."""
        n = self.n
        bad = (
            self.alive[:n]
            & (self.n_visible[:n] >= min_visible)
            & (self.n_found[:n] < min_found_ratio * self.n_visible[:n])
        )
        ids = np.flatnonzero(bad).astype(np.int64)
        self.alive[ids] = False
        return ids


class KeyframeStore:
    """Keyframes in insertion order, with covisibility counts kept up to date."""

    def __init__(self) -> None:
        self.frames: list[Keyframe] = []

    def __len__(self) -> int:
        return len(self.frames)

    def add(self, kf: Keyframe, recent: int = 40) -> None:
        """Insert and update covisibility with the ``recent`` latest keyframes."""
        mine = np.unique(kf.point_ids[kf.point_ids >= 0])
        for other in self.frames[-recent:]:
            theirs = other.point_ids[other.point_ids >= 0]
            shared = int(np.isin(theirs, mine, assume_unique=False).sum())
            if shared:
                kf.covis[other.index] = shared
                other.covis[kf.index] = shared
        self.frames.append(kf)

    def local_window(self, kf: Keyframe, size: int) -> list[Keyframe]:
        """``kf`` and its most covisible keyframes, ``size`` in all."""
        best = [i for i, _ in kf.covis.most_common(size - 1)]
        return [kf] + [self.frames[i] for i in best]

    def nearest(self, T_map_cam: np.ndarray, count: int) -> list[Keyframe]:
        """Keyframes whose camera is closest to the pose (position, plus 0.5 m per radian of view)."""
        if not self.frames:
            return []
        c = T_map_cam[:3, 3]
        z = T_map_cam[:3, 2]
        pos = np.array([f.T_map_cam[:3, 3] for f in self.frames])
        axes = np.array([f.T_map_cam[:3, 2] for f in self.frames])
        ang = np.arccos(np.clip(axes @ z, -1.0, 1.0))
        score = np.linalg.norm(pos - c, axis=1) + 0.5 * ang
        return [self.frames[i] for i in np.argsort(score)[:count]]
