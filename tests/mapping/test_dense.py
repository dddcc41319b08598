"""Depth-sampled column evidence (mapping.dense): voxels with stable ids that vote like map points."""

import numpy as np

from core.camera import CameraIntrinsics
from core.labels import Label
from mapping import ColumnMapper
from mapping.dense import DenseParams, DepthPoints, mix_ids, mix_points

K = CameraIntrinsics.from_hfov(320, 240, np.deg2rad(60.0))


def T_looking_along_x(x: float, y: float, z: float = 0.2) -> np.ndarray:
    """Camera optical frame at (x, y, z) looking along the map's +x (z forward, x right, y down)."""
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T[:3, 3] = [x, y, z]
    return T


def wall_view(distance_m: float, label: int = int(Label.COLUMN)):
    """Depth and labels of a flat face ``distance_m`` ahead, filling the whole view."""
    depth = np.full((K.height, K.width), distance_m, np.float32)
    labels = np.full((K.height, K.width), label, np.uint8)
    return depth, labels


def test_a_face_seen_twice_gives_the_same_voxels_at_its_true_position():
    dp = DepthPoints(DenseParams(stride_px=8, voxel_m=0.1))
    depth, labels = wall_view(1.5)
    ids1, lab1 = dp.observe(depth, labels, T_looking_along_x(0.0, 0.0), K)
    ids2, _ = dp.observe(depth, labels, T_looking_along_x(0.0, 0.0), K)
    assert len(ids1) > 50 and np.array_equal(ids1, ids2)  # stable ids, one vote per voxel
    assert np.all(lab1 == Label.COLUMN)
    ids, xyz = dp.points()
    assert np.array_equal(ids, np.arange(len(ids)))
    assert np.allclose(xyz[:, 0], 1.5, atol=1e-6)  # the mean of the samples lies on the face
    assert xyz[:, 2].min() >= 0.1  # the height band cuts the floor and below


def test_far_missing_and_non_finite_depth_give_nothing():
    dp = DepthPoints()
    for d in (0.0, 9.0, np.nan):
        depth, labels = wall_view(d)
        ids, lab = dp.observe(depth, labels, T_looking_along_x(0.0, 0.0), K)
        assert len(ids) == 0 and len(lab) == 0
    depth, labels = wall_view(1.0)
    bad_pose = np.full((4, 4), np.nan)
    assert len(dp.observe(depth, labels, bad_pose, K)[0]) == 0
    assert len(dp) == 0


def test_reset_drops_the_voxels_and_never_reuses_their_ids():
    dp = DepthPoints()
    depth, labels = wall_view(1.0)
    first, _ = dp.observe(depth, labels, T_looking_along_x(0.0, 0.0), K)
    dropped = dp.reset()
    assert np.array_equal(dropped, np.sort(first)) and len(dp) == 0
    again, _ = dp.observe(depth, labels, T_looking_along_x(0.0, 0.0), K)
    assert again.min() > first.max()
    assert np.array_equal(dp.points()[0], np.sort(again))


def test_voxels_move_with_the_keyframe_their_samples_were_placed_with():
    dp = DepthPoints(DenseParams(stride_px=8, voxel_m=0.1))
    depth, labels = wall_view(1.5)
    ids_a, _ = dp.observe(depth, labels, T_looking_along_x(0.0, 0.0), K, keyframe=3)
    ids_b, _ = dp.observe(depth, labels, T_looking_along_x(0.0, 2.0), K, keyframe=7)
    _, before = dp.points()
    # the correction moves keyframe 7 by 4 cm along y and turns it 1 degree about z; 3 stays
    a = np.radians(1.0)
    C = np.eye(4)
    C[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    C[:3, 3] = [0.0, 0.04, 0.0]
    assert dp.move({7: C, 12: np.eye(4)}) == len(ids_b)
    ids, after = dp.points()
    assert np.array_equal(ids, np.sort(np.concatenate([ids_a, ids_b])))  # ids survive the move
    assert np.allclose(after[ids_a], before[ids_a])
    assert np.allclose(after[ids_b], before[ids_b] @ C[:3, :3].T + C[:3, 3])
    # new samples of the moved face fall into the moved voxels, not new ones beside them
    T_new = C @ T_looking_along_x(0.0, 2.0)
    again, _ = dp.observe(depth, labels, T_new, K, keyframe=8)
    assert len(dp) == len(ids_a) + len(ids_b)
    assert np.isin(again, ids_b).mean() > 0.95
    assert dp.move({}) == 0


def test_mixed_ids_never_collide():
    a = mix_ids(np.array([0, 1, 2]), np.array([0, 1, 2]))
    assert len(np.unique(a)) == 6 and np.all(a[:3] % 2 == 0) and np.all(a[3:] % 2 == 1)
    # values follow their ids: an empty SLAM side (shape (0,)) stacks under (M, 3) positions
    ids, xyz = mix_points(np.zeros(0, np.int64), np.zeros(0), np.array([4, 5]), np.ones((2, 3)))
    assert ids.tolist() == [9, 11] and xyz.shape == (2, 3)
    ids, lab = mix_points(
        np.array([3]), np.array([4], np.uint8), np.array([0]), np.array([1], np.uint8)
    )
    assert ids.tolist() == [6, 1] and lab.tolist() == [4, 1] and lab.dtype == np.uint8


def test_a_plain_column_with_no_slam_points_is_mapped_from_depth_alone():
    """Four faces of a 1 m column seen from 1.5 m, depth only: the mapper finds one box."""
    dp = DepthPoints()
    mapper = ColumnMapper()
    cx, cy, half = 3.0, 1.0, 0.5
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    for step in range(40):
        ang = 2 * np.pi * step / 40
        cam = np.array([cx - 2.0 * np.cos(ang), cy - 2.0 * np.sin(ang), 0.3])
        fwd = np.array([np.cos(ang), np.sin(ang), 0.0])
        right = np.array([np.sin(ang), -np.cos(ang), 0.0])
        T = np.eye(4)
        T[:3, :3] = np.stack([right, [0.0, 0.0, -1.0], fwd], axis=1)
        T[:3, 3] = cam
        # ray-cast the square column (axis-aligned, 3 m tall) for every pixel
        d = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1)
        d = d.reshape(-1, 3) @ T[:3, :3].T
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (np.array([cx - half, cy - half, 0.0]) - cam) / d
            t2 = (np.array([cx + half, cy + half, 3.0]) - cam) / d
        tn = np.nanmax(np.minimum(t1, t2), axis=1)
        tf = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (tn <= tf) & (tn > 0)
        depth = np.where(hit, tn, 0.0).reshape(K.height, K.width).astype(np.float32)
        labels = np.where(hit, Label.COLUMN, Label.NONBRIDGE).reshape(depth.shape).astype(np.uint8)
        ids, lab = dp.observe(depth, labels, T, K)
        all_ids, xyz = dp.points()
        mapper.update(ids, lab, all_ids, xyz, viewpoint_xy=cam[:2])
    mapper.flush()
    cols = mapper.columns()
    assert len(cols) == 1
    box = cols[0].box
    assert np.hypot(box.center_xy[0] - cx, box.center_xy[1] - cy) < 0.03
    assert np.allclose(box.size, 1.0, atol=0.1)


def T_looking_along_y(x: float, y: float, z: float = 0.2) -> np.ndarray:
    """Camera optical frame at (x, y, z) looking along the map's +y (x right = map +x)."""
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    T[:3, 3] = [x, y, z]
    return T


def test_the_live_layer_remembers_what_left_the_view_until_the_camera_sees_through_it():
    """A face 1.5 m ahead, then the camera turns 90 degrees left (a wall 2 m along +y): the
    face is out of the view and stays in the live layer; turned back, the camera sees 3 m
    where the face was: the face is gone from the layer."""
    dp = DepthPoints(DenseParams(stride_px=8))
    dp.observe(*wall_view(1.5), T_looking_along_x(0.0, 0.0), K)
    face = dp.last_xyz.copy()
    assert len(face) > 50 and np.allclose(face[:, 0], 1.5)
    dp.observe(*wall_view(2.0), T_looking_along_y(0.0, 0.0), K)
    live = dp.last_xyz
    remembered = np.isclose(live[:, 0], 1.5) & (np.abs(live[:, 1]) < 0.9)
    assert remembered.sum() == len(face)  # every face sample, beside the wall now seen
    assert np.isclose(live[~remembered, 1], 2.0).all()
    dp.observe(*wall_view(3.0), T_looking_along_x(0.0, 0.0), K)
    live = dp.last_xyz
    # the face's spot is seen through; the wall at y = 2 m is beside the view now: kept
    assert not np.isclose(live[:, 0], 1.5).any()
    assert np.isclose(live[:, 0], 3.0).sum() > 50
    assert np.isclose(live[:, 1], 2.0).sum() > 50


def test_the_live_layer_keeps_what_something_nearer_hides_and_forgets_with_no_memory():
    dp = DepthPoints(DenseParams(stride_px=8))
    dp.observe(*wall_view(2.5), T_looking_along_x(0.0, 0.0), K)
    n = len(dp.last_xyz)
    dp.observe(*wall_view(1.0), T_looking_along_x(0.0, 0.0), K)  # a box in front of the face
    near = np.isclose(dp.last_xyz[:, 0], 1.0).sum()
    assert np.isclose(dp.last_xyz[:, 0], 2.5).sum() == n and len(dp.last_xyz) == n + near > n
    off = DepthPoints(DenseParams(stride_px=8, live_memory_frames=0))
    off.observe(*wall_view(2.5), T_looking_along_x(0.0, 0.0), K)
    off.observe(*wall_view(2.0), T_looking_along_y(0.0, 0.0), K)
    assert np.isclose(off.last_xyz[:, 1], 2.0).all()  # the current frame only
    dp.reset()
    dp.observe(*wall_view(2.0), T_looking_along_y(0.0, 0.0), K)
    assert np.isclose(dp.last_xyz[:, 1], 2.0).all()  # a reset forgets the memory


def test_the_live_layer_does_not_remember_the_structure_overhead():
    """A beam seen ahead (labelled beam), then the camera turns away: the beam's samples are
    not kept (it is no floor obstacle); a crate's would be."""
    dp = DepthPoints(DenseParams(stride_px=8))
    dp.observe(*wall_view(1.5, int(Label.BEAM)), T_looking_along_x(0.0, 0.0), K)
    assert len(dp.last_xyz) > 50 and (dp.last_labels == Label.BEAM).all()
    dp.observe(*wall_view(2.0), T_looking_along_y(0.0, 0.0), K)
    assert not np.isclose(dp.last_xyz[:, 0], 1.5).any()
    dp.observe(*wall_view(1.5, int(Label.NONBRIDGE)), T_looking_along_x(0.0, 0.0), K)
    dp.observe(*wall_view(2.0), T_looking_along_y(0.0, 0.0), K)
    kept = np.isclose(dp.last_xyz[:, 0], 1.5)
    assert kept.sum() > 50 and (dp.last_labels[kept] == Label.NONBRIDGE).all()
