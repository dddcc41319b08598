"""Column instances: clustering of column points, and instance ids that survive re-clustering.

The paper clusters the column points with OPTICS (core distance 0.05 m, reachability 0.25 m).
scikit-learn's ``OPTICS`` has no core-distance parameter: a point's core distance is the distance
to its ``min_samples``-th neighbour. The two numbers are realised as follows:

- vertical distances are scaled by ``z_scale`` (columns are vertical, see the field);
- the points are voxel-downsampled at ``core_distance_m`` (0.05 m) first, so a point on a densely
  mapped surface has its neighbours at the core distance, and dense patches do not outweigh sparse
  ones; ``min_samples`` voxels within the reachability make a core point;
- ``OPTICS(min_samples, max_eps=reachability_m, cluster_method="dbscan", eps=reachability_m)``:
  clusters are the runs of the OPTICS ordering whose reachability distance is at most 0.25 m.
  ``max_eps`` equal to ``eps`` loses nothing (larger reachabilities are cut anyway) and bounds
  the neighbourhood queries.

That extraction is, by construction, DBSCAN(eps = 0.25 m, min_samples) on the core points
(scikit-learn documents the equivalence; ``tests/mapping/test_instances.py`` checks it), and DBSCAN is
an order of magnitude faster, so ``method="dbscan"`` is the default and ``method="optics"``
runs the paper's algorithm literally.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from sklearn.cluster import DBSCAN, OPTICS


@dataclass(frozen=True)
class InstanceParams:
    """Tuning of the column-point clustering."""

    core_distance_m: float = 0.05
    """Paper's OPTICS core distance; used as the voxel pitch of the downsampling."""
    reachability_m: float = 0.25
    """Paper's OPTICS reachability: points closer than this chain into one instance."""
    min_samples: int = 4
    """Voxels (the point itself included) within the reachability that make a core point."""
    z_scale: float = 0.25
    """Vertical distances count this much (columns are vertical). SLAM points on weakly
    textured faces are sparse: at 15 points/m^2 a face has about 3 neighbours within 0.25 m,
    below the ~4.5 that continuum percolation needs, and shatters into fragments; squeezing z
    by 4 gives 12, while points at clearly different heights stay apart."""
    min_cluster_voxels: int = 15
    """Smaller clusters are dropped as noise."""
    method: Literal["dbscan", "optics"] = "dbscan"
    """``optics`` runs scikit-learn's OPTICS; ``dbscan`` gives the same clusters faster."""
    min_overlap: float = 0.2
    """A new cluster inherits an old instance's id when at least this share of the old
    instance's points is in it."""


def voxel_downsample(xyz: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) voxel centroids and (N,) the voxel index of each input point."""
    if len(xyz) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    keys = np.floor(xyz / voxel_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, xyz)
    return sums / counts[:, None], inverse


def cluster_points(xyz: np.ndarray, params: InstanceParams | None = None) -> np.ndarray:
    """(N,) instance label of each point, -1 for noise; labels are 0..K-1, largest first.

    Non-finite points are noise.
    """
    p = params or InstanceParams()
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    labels = np.full(len(xyz), -1, dtype=np.int64)
    finite = np.all(np.isfinite(xyz), axis=1)
    if finite.sum() < p.min_samples:
        return labels
    scaled = xyz[finite] * np.array([1.0, 1.0, p.z_scale])
    vox, inverse = voxel_downsample(scaled, p.core_distance_m)
    if len(vox) < p.min_samples:
        return labels
    if p.method == "optics":
        model = OPTICS(
            min_samples=p.min_samples,
            max_eps=p.reachability_m,
            cluster_method="dbscan",
            eps=p.reachability_m,
        )
        vlab = model.fit(vox).labels_
    else:
        vlab = DBSCAN(eps=p.reachability_m, min_samples=p.min_samples).fit(vox).labels_
    vlab = _relabel_by_size(vlab, p.min_cluster_voxels)
    labels[finite] = vlab[inverse]
    return labels


def _relabel_by_size(labels: np.ndarray, min_size: int) -> np.ndarray:
    out = np.full(len(labels), -1, dtype=np.int64)
    ids, counts = np.unique(labels[labels >= 0], return_counts=True)
    order = np.argsort(-counts, kind="stable")
    k = 0
    for i in order:
        if counts[i] < min_size:
            continue
        out[labels == ids[i]] = k
        k += 1
    return out


class InstanceTracker:
    """Remembers which instance each column point belonged to, to carry ids across clusterings."""

    def __init__(self, params: InstanceParams | None = None) -> None:
        self.params = params or InstanceParams()
        self._point_ids = np.zeros(0, dtype=np.int64)
        self._instance = np.zeros(0, dtype=np.int64)

    def match(self, point_ids: np.ndarray, labels: np.ndarray) -> dict[int, int]:
        """{new cluster label: old instance id} by point-id overlap, one to one.

        Pairs are taken greedily by overlap count; a pair counts when the overlap is at least
        ``min_overlap`` of the old instance's points (so a big new cluster that swallowed two old
        instances keeps the id of the one it overlaps most, and the other id ends).
        """
        point_ids = np.asarray(point_ids, dtype=np.int64)
        labels = np.asarray(labels, dtype=np.int64)
        if len(self._point_ids) == 0 or len(point_ids) == 0:
            return {}
        slot = np.minimum(np.searchsorted(self._point_ids, point_ids), len(self._point_ids) - 1)
        hit = (self._point_ids[slot] == point_ids) & (labels >= 0)
        if not hit.any():
            return {}
        pairs = np.stack([labels[hit], self._instance[slot[hit]]], axis=1)
        uniq, overlap = np.unique(pairs, axis=0, return_counts=True)
        old_ids, old_sizes = np.unique(self._instance, return_counts=True)
        old_size = dict(zip(old_ids.tolist(), old_sizes.tolist()))
        result: dict[int, int] = {}
        taken: set[int] = set()
        for k in np.argsort(-overlap, kind="stable"):
            new, old = int(uniq[k, 0]), int(uniq[k, 1])
            if new in result or old in taken:
                continue
            if overlap[k] < self.params.min_overlap * old_size[old]:
                continue
            result[new] = old
            taken.add(old)
        return result

    def commit(self, point_ids: np.ndarray, instance_ids: np.ndarray) -> None:
        """Store the final instance id of each point (-1: none) for the next :meth:`match`."""
        point_ids = np.asarray(point_ids, dtype=np.int64)
        instance_ids = np.asarray(instance_ids, dtype=np.int64)
        keep = instance_ids >= 0
        order = np.argsort(point_ids[keep], kind="stable")
        self._point_ids = point_ids[keep][order]
        self._instance = instance_ids[keep][order]

    def instance_of(self, point_ids: np.ndarray) -> np.ndarray:
        """(N,) the stored instance of each point id, -1 where none."""
        point_ids = np.asarray(point_ids, dtype=np.int64)
        out = np.full(len(point_ids), -1, dtype=np.int64)
        if len(self._point_ids):
            slot = np.minimum(np.searchsorted(self._point_ids, point_ids), len(self._point_ids) - 1)
            hit = self._point_ids[slot] == point_ids
            out[hit] = self._instance[slot[hit]]
        return out
