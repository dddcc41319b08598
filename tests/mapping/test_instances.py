"""Column instances: clustering, OPTICS equivalence, voxels and stable ids."""

import numpy as np
from sklearn.metrics import adjusted_rand_score

from mapping.instances import InstanceParams, InstanceTracker, cluster_points, voxel_downsample
from mapping.synthetic import TrueColumn, sample_column


def _two_columns(rng, gap=2.0):
    a = sample_column(TrueColumn(0.0, 0.0, 1.0, 1.0, 0.0), [0, 1, 2, 3], rng, 60.0)
    b = sample_column(TrueColumn(1.0 + gap, 0.0, 1.0, 1.0, 0.3), [0, 1, 2, 3], rng, 40.0)
    return a, b


def test_voxel_downsample_hand_computed():
    xyz = np.array([[0.01, 0.01, 0.0], [0.03, 0.03, 0.0], [0.2, 0.0, 0.0]])
    vox, inv = voxel_downsample(xyz, 0.05)
    assert len(vox) == 2
    np.testing.assert_array_equal(inv[0], inv[1])
    np.testing.assert_allclose(vox[inv[0]], [0.02, 0.02, 0.0])


def test_two_columns_are_two_instances_largest_first():
    rng = np.random.default_rng(0)
    a, b = _two_columns(rng)
    labels = cluster_points(np.concatenate([b, a]))
    assert set(labels) <= {-1, 0, 1}
    # a is sampled denser, so it has more voxels: label 0. A few sparse points are noise.
    assert np.mean(labels[len(b) :] == 0) > 0.97 and np.mean(labels[: len(b)] == 1) > 0.97


def test_reachability_links_points_closer_than_a_quarter_metre():
    rng = np.random.default_rng(1)
    a, b = _two_columns(rng, gap=0.2)  # footprints 0.2 m apart: one instance at 0.25 m
    assert len(set(cluster_points(np.concatenate([a, b])))) == 1
    a, b = _two_columns(rng, gap=0.4)
    assert len(set(cluster_points(np.concatenate([a, b])))) == 2


def test_optics_extraction_equals_dbscan():
    """OPTICS(max_eps=eps=0.25, cluster_method='dbscan') gives DBSCAN's clusters; only border
    points (reachable, not core) may differ, as scikit-learn documents."""
    rng = np.random.default_rng(2)
    a = sample_column(TrueColumn(0.0, 0.0, 1.0, 1.0, 0.0), [0, 1], rng, 60.0, z_visible_m=1.5)
    b = sample_column(TrueColumn(3.0, 0.0, 0.8, 0.8, 0.3), [1, 2], rng, 60.0, z_visible_m=1.5)
    noise = rng.uniform([-3, -3, 0], [6, 3, 3], (40, 3))
    pts = np.concatenate([a, b, noise])
    d = cluster_points(pts, InstanceParams(method="dbscan"))
    o = cluster_points(pts, InstanceParams(method="optics"))
    both = (d >= 0) & (o >= 0)
    assert adjusted_rand_score(d[both], o[both]) == 1.0
    assert np.mean(d == o) > 0.95
    assert d.max() == 1


def test_isolated_noise_and_nan_are_unlabelled():
    rng = np.random.default_rng(3)
    a, _ = _two_columns(rng)
    pts = np.concatenate([a, [[20.0, 20.0, 1.0], [np.nan, 0.0, 0.0]]])
    labels = cluster_points(pts)
    assert labels[-1] == -1 and labels[-2] == -1 and np.mean(labels[:-2] == 0) > 0.97
    assert np.all(cluster_points(np.zeros((0, 3))) == -1)
    assert np.all(cluster_points(np.full((3, 3), np.nan)) == -1)


def test_tracker_keeps_ids_across_reclustering():
    tracker = InstanceTracker()
    ids = np.arange(10)
    tracker.commit(ids, np.array([5] * 5 + [8] * 5))
    # Next clustering: labels swapped, points 10..13 added to the second, point 0 gone.
    new_ids = np.arange(1, 14)
    labels = np.array([1] * 4 + [0] * 9)
    assert tracker.match(new_ids, labels) == {1: 5, 0: 8}
    np.testing.assert_array_equal(tracker.instance_of(np.array([0, 7, 99])), [5, 8, -1])


def test_tracker_merge_keeps_the_bigger_overlap():
    tracker = InstanceTracker()
    tracker.commit(np.arange(10), np.array([1] * 7 + [2] * 3))
    # Both old instances fall into one new cluster: it keeps id 1, id 2 ends.
    assert tracker.match(np.arange(10), np.zeros(10, dtype=int)) == {0: 1}
    assert tracker.match(np.arange(100, 110), np.zeros(10, dtype=int)) == {}


def test_sparse_faces_stay_one_instance_thanks_to_the_vertical_prior():
    # 15 points/m^2 (a weakly textured column in a SLAM map): isotropic 0.25 m reachability
    # shatters the faces into fragments; squeezing z by 4 keeps the column whole.
    rng = np.random.default_rng(7)
    pts = sample_column(TrueColumn(0.0, 0.0, 1.0, 1.0, 0.0), [0, 1, 2, 3], rng, 15.0)
    whole = cluster_points(pts)
    assert np.mean(whole == 0) > 0.9 and whole.max() == 0
    iso = cluster_points(pts, InstanceParams(z_scale=1.0))
    assert np.mean(iso == 0) < 0.5
