"""Column evidence from the depth image itself, for surfaces where SLAM finds no corners.

SLAM map points exist only where ORB finds corners. On plain concrete (the low-texture worlds, and
much of any real column) it finds almost none: 54 keypoints on the columns of eight close views
of ``lowtexture_6`` against 7508 on ``viaduct_6``'s, and no column ever gets enough points to be
mapped. The depth camera still measures those faces. ``DepthPoints`` samples every frame's depth
on a pixel grid, places the samples in the map frame with the SLAM pose and bins them into voxels;
each voxel is a map point of its own (stable id, position = mean of its samples) that takes label
votes exactly like a SLAM point, so votes, instances and boxes need no special case.

When SLAM corrects its map (a loop closure, a compass fix) the voxels move with it (``move``):
each voxel remembers the keyframe the pose of its latest sample was tracked against, and takes
that keyframe's correction, as SLAM's own points move with the keyframe that made them. Where a
SLAM does not say what its correction did, ``reset`` drops them and the next frames rebuild them. Voxel ids come from their own counter
(never re-used, not even after a reset); ``mix_ids`` interleaves them with SLAM ids (SLAM id ``i``
becomes ``2 i``, voxel ``j`` becomes ``2 j + 1``) so the two never collide in one vote table.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from core.camera import CameraIntrinsics, backproject
from core.labels import Label

OVERHEAD_LABELS = np.array([Label.SLAB, Label.BEAM, Label.RAIL, Label.SLEEPER], np.uint8)
"""Labels of the structure above the robot: the live layer does not remember its samples."""


@dataclass(frozen=True)
class DenseParams:
    """Sampling of the depth image."""

    stride_px: int = 8
    """Grid spacing of the sampled pixels (at 320x240: 40 x 30 samples per frame)."""
    voxel_m: float = 0.1
    """Voxel side: samples closer than this merge into one point."""
    min_depth_m: float = 0.2
    max_depth_m: float = 4.0
    """Farther samples are skipped: noisier, and a far face is seen better later."""
    min_z_m: float = 0.1
    """Height band (map frame, floor at 0): the floor itself is no column evidence ..."""
    max_z_m: float = 6.0
    """... and neither is the deck far above."""
    max_points: int = 400_000
    """Voxels kept at most (a long mission's bound on memory); beyond it new voxels are dropped."""
    live_memory_frames: int = 100
    """The live obstacle layer (``DepthPoints.last_xyz``) keeps the samples of this many earlier
    live frames (10 s at the mission's 10 Hz) where the camera does not see now: a post the
    robot passed stays an obstacle while the robot turns towards it with the post beside the
    60-degree view (gen:103: the DWA arced into a 0.27 m post it had seen 4 s before). A sample
    whose spot the camera sees now (in the image, depth valid and not nearer than it: nothing
    in front) is dropped: the current frame says what is there; samples of the structure
    overhead (``OVERHEAD_LABELS``) are not kept. 0: the current frame only."""


class DepthPoints:
    """Voxels of sampled depth pixels in the map frame, with stable ids."""

    def __init__(self, params: DenseParams | None = None) -> None:
        self.params = params or DenseParams()
        self._index: dict[tuple[int, int, int], int] = {}
        self._sum = np.zeros((1024, 3))
        self._count = np.zeros(1024, dtype=np.int64)
        self._keyframe = np.full(1024, -1, dtype=np.int64)
        """SLAM keyframe the latest sample of each voxel was placed with (-1: unknown)."""
        self._n = 0
        self._base = 0
        """Id of the first voxel since the last reset."""
        self.last_xyz = np.zeros((0, 3))
        """(L, 3) map-frame positions of the last live frame's samples in the height band (what
        the camera sees now) and of the earlier live frames' samples out of its view now
        (``DenseParams.live_memory_frames``): the navigation grid's live obstacle layer."""
        self.last_labels = np.zeros(0, dtype=np.uint8)
        """(L,) the label of each ``last_xyz`` sample (its pixel's, in its frame)."""
        self._recent: tuple[np.ndarray, np.ndarray, np.ndarray]
        """The samples, their labels and their frame's number of the earlier live frames that
        the camera has not seen through since, oldest frame first (one array each, so that a
        live frame projects them all at once)."""
        self._frames = 0
        """Earlier live frames with samples so far (the numbers in ``_recent``)."""
        self._current: tuple[np.ndarray, np.ndarray]
        """The last live frame's own samples and labels."""
        self._forget_live()

    def __len__(self) -> int:
        return self._n

    def observe(
        self,
        depth_m: np.ndarray,
        labels: np.ndarray,
        T_map_cam: np.ndarray,
        K: CameraIntrinsics,
        keyframe: int = -1,
        live: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One frame: voxel ids (N,) it saw and one label each (the first sample's in the voxel).

        ``depth_m`` (H, W) metres (0 = none), ``labels`` (H, W) uint8 label ids, ``T_map_cam``
        (4, 4) the frame's camera pose, ``keyframe`` the SLAM keyframe that pose was tracked
        against (``TrackResult.keyframe``; what ``move`` follows); non-finite depth or pose gives
        nothing. ``live=False`` leaves ``last_xyz`` (the grid's live obstacle layer) as the last
        live frame set it: a frame tilted up at the structure overhead shows no obstacle of the
        floor the robot drives on, only where the structure is.
        """
        p = self.params
        depth = np.asarray(depth_m)
        empty = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.uint8)
        T = np.asarray(T_map_cam, dtype=np.float64)
        if depth.ndim != 2 or labels.shape[:2] != depth.shape or not np.all(np.isfinite(T)):
            if live:
                self._live(np.zeros((0, 3)), empty[1], None, T, K)
            return empty
        s = max(1, int(p.stride_px))
        v, u = np.mgrid[s // 2 : depth.shape[0] : s, s // 2 : depth.shape[1] : s]
        u, v = u.ravel(), v.ravel()
        z = depth[v, u].astype(np.float64)
        ok = np.isfinite(z) & (z >= p.min_depth_m) & (z <= p.max_depth_m)
        if not ok.any():
            if live:
                self._live(np.zeros((0, 3)), empty[1], depth, T, K)
            return empty
        u, v, z = u[ok], v[ok], z[ok]
        xyz = backproject(u, v, z, K) @ T[:3, :3].T + T[:3, 3]
        band = (xyz[:, 2] >= p.min_z_m) & (xyz[:, 2] <= p.max_z_m)
        xyz, u, v = xyz[band], u[band], v[band]
        if live:
            self._live(xyz, np.asarray(labels)[v, u].astype(np.uint8), depth, T, K)
        if len(xyz) == 0:
            return empty
        keys = np.floor(xyz / p.voxel_m).astype(np.int64)
        ids = np.fromiter(
            (self._id(k) for k in map(tuple, keys.tolist())), dtype=np.int64, count=len(keys)
        )
        known = ids >= 0
        ids, xyz, u, v = ids[known], xyz[known], u[known], v[known]
        np.add.at(self._sum, ids, xyz)
        np.add.at(self._count, ids, 1)
        self._keyframe[ids] = keyframe
        ids, first = np.unique(ids, return_index=True)
        return self._base + ids, np.asarray(labels)[v[first], u[first]].astype(np.uint8)

    def _live(
        self,
        xyz: np.ndarray,
        labels: np.ndarray,
        depth: np.ndarray | None,
        T: np.ndarray,
        K: CameraIntrinsics,
    ) -> None:
        """A live frame's samples ``xyz`` and their ``labels`` (its depth image ``depth``, None:
        unusable, camera pose ``T``): the earlier frames' samples lose those the camera sees
        through now, and ``last_xyz`` / ``last_labels`` become this frame's samples and what is
        left of the earlier ones."""
        keep = self.params.live_memory_frames
        pts, lab, frame = self._recent
        if keep <= 0:
            pts, lab, frame = pts[:0], lab[:0], frame[:0]
        else:
            cur_xyz, cur_lab = self._current
            if len(cur_xyz):
                self._frames += 1
                pts = np.concatenate([pts, cur_xyz])
                lab = np.concatenate([lab, cur_lab])
                frame = np.concatenate([frame, np.full(len(cur_xyz), self._frames, np.int64)])
            # the newest ``keep`` of the frames that still hold samples
            numbers = np.unique(frame)
            held = frame >= numbers[-keep] if len(numbers) > keep else np.ones(len(frame), bool)
            if len(pts) and depth is not None and np.all(np.isfinite(T)):
                held &= self._unseen(pts, depth, T, K)
            pts, lab, frame = pts[held], lab[held], frame[held]
        self._recent = (pts, lab, frame)
        # the structure overhead (a low beam or deck) is no floor obstacle to remember
        ground = ~np.isin(labels, OVERHEAD_LABELS)
        self._current = (xyz[ground], labels[ground])
        self.last_xyz = np.concatenate([xyz, pts]) if len(pts) else xyz
        self.last_labels = np.concatenate([labels, lab]) if len(pts) else labels

    def _forget_live(self) -> None:
        """No earlier live frame's samples, and no last frame, remembered."""
        self._recent = (np.zeros((0, 3)), np.zeros(0, dtype=np.uint8), np.zeros(0, np.int64))
        self._current = (np.zeros((0, 3)), np.zeros(0, dtype=np.uint8))

    def _unseen(
        self, xyz: np.ndarray, depth: np.ndarray, T: np.ndarray, K: CameraIntrinsics
    ) -> np.ndarray:
        """(N,) which samples ``xyz`` (map frame) the frame with ``depth`` from camera pose ``T``
        does not see: out of the image, nearer than the camera measures, or where its depth is
        not valid or ends in front of them (something nearer hides them)."""
        p = self.params
        cam = (xyz - T[:3, 3]) @ T[:3, :3]  # map -> camera frame (R^T (x - t))
        z = cam[:, 2]
        front = z > 1e-6
        u = np.full(len(xyz), -1.0)
        v = np.full(len(xyz), -1.0)
        u[front] = K.fx * cam[front, 0] / z[front] + K.cx
        v[front] = K.fy * cam[front, 1] / z[front] + K.cy
        h, w = depth.shape
        sx, sy = w / K.width, h / K.height  # the depth image may be sampled coarser than K
        ui = np.floor(u * sx).astype(np.int64)
        vi = np.floor(v * sy).astype(np.int64)
        inside = front & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        inside &= (z >= p.min_depth_m) & (z <= p.max_depth_m)
        seen = np.zeros(len(xyz), dtype=bool)
        d = depth[vi[inside], ui[inside]].astype(np.float64)
        # seen through: the depth there is valid and reaches the sample (within a voxel)
        seen[inside] = np.isfinite(d) & (d >= p.min_depth_m) & (d >= z[inside] - p.voxel_m)
        return ~seen

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Ids (M,) ascending and positions (M, 3) (mean of each voxel's samples)."""
        n = self._n
        ids = self._base + np.arange(n, dtype=np.int64)
        return ids, self._sum[:n] / np.maximum(self._count[:n], 1)[:, None]

    def move(self, corrections: Mapping[int, np.ndarray]) -> int:
        """Move the voxels with a SLAM map correction (``TrackResult.keyframe_corrections``:
        keyframe index -> (4, 4) transform applied to it); returns how many moved.

        A voxel takes its keyframe's transform (its samples are rigidly carried along); ids stay.
        The spatial index is rebuilt from the moved positions, so new samples fall into the moved
        voxels; where two moved voxels land in one cell the fuller one takes the new samples.
        """
        n = self._n
        if corrections:  # the live layer's memory lies in the map before the correction
            self._forget_live()
        if n == 0 or not corrections:
            return 0
        kf = self._keyframe[:n]
        top = max(max(corrections), int(kf.max())) + 1
        table = np.tile(np.eye(4), (top, 1, 1))
        listed = np.zeros(top, dtype=bool)
        for k, C in corrections.items():
            if k >= 0:
                table[k] = np.asarray(C, dtype=np.float64)
                listed[k] = True
        rows = np.flatnonzero((kf >= 0) & listed[np.maximum(kf, 0)])
        moved = len(rows)
        if moved:
            C = table[kf[rows]]
            s = np.einsum("nij,nj->ni", C[:, :3, :3], self._sum[rows])
            self._sum[rows] = s + self._count[rows, None] * C[:, :3, 3]
            mean = self._sum[:n] / np.maximum(self._count[:n], 1)[:, None]
            keys = np.floor(mean / self.params.voxel_m).astype(np.int64)
            order = np.argsort(self._count[:n], kind="stable")  # the fullest last: it wins
            self._index = dict(zip(map(tuple, keys[order].tolist()), order.tolist()))
        return moved

    def reset(self) -> np.ndarray:
        """Forget every voxel (after a SLAM loop closure moved the map under them); returns the
        ids that were in use, so that their votes can be dropped."""
        ids = self._base + np.arange(self._n, dtype=np.int64)
        # and the live layer's memory
        self._forget_live()
        self._index.clear()
        self._sum[:] = 0.0
        self._count[:] = 0
        self._keyframe[:] = -1
        self._base += self._n
        self._n = 0
        return ids

    def _id(self, key: tuple[int, int, int]) -> int:
        i = self._index.get(key)
        if i is not None:
            return i
        if self._n >= self.params.max_points:
            return -1
        i = self._n
        self._index[key] = i
        self._n += 1
        if i >= len(self._count):
            self._sum = np.concatenate([self._sum, np.zeros_like(self._sum)])
            self._count = np.concatenate([self._count, np.zeros_like(self._count)])
            self._keyframe = np.concatenate([self._keyframe, np.full_like(self._keyframe, -1)])
        return i


def mix_ids(slam_ids: np.ndarray, voxel_ids: np.ndarray) -> np.ndarray:
    """One id space for both kinds: SLAM id ``i`` -> ``2 i``, voxel id ``j`` -> ``2 j + 1``."""
    return np.concatenate(
        [2 * np.asarray(slam_ids, dtype=np.int64), 2 * np.asarray(voxel_ids, dtype=np.int64) + 1]
    )


def mix_points(
    slam_ids: np.ndarray, slam_values: np.ndarray, voxel_ids: np.ndarray, voxel_values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """SLAM points and voxels as one set: ids through ``mix_ids`` and their values (labels (N,)
    or positions (N, 3)) stacked in the same order."""
    voxel_values = np.asarray(voxel_values)
    slam_values = np.asarray(slam_values).reshape((-1,) + voxel_values.shape[1:])
    return mix_ids(slam_ids, voxel_ids), np.concatenate([slam_values, voxel_values])
