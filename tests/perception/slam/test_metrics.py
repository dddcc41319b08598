"""ATE / RPE of perception.slam.metrics: hand-computed cases, and agreement with evo's API."""

import numpy as np
import pytest

from perception.slam.geometry import so3_exp
from perception.slam.metrics import (
    associate,
    ate,
    camera_heading,
    heading_error_deg,
    rpe,
    umeyama_rigid,
)


def _pose(xyz, rotvec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = so3_exp(np.asarray(rotvec, dtype=float))
    T[:3, 3] = xyz
    return T


def _trajectory_pair(n: int = 120, seed: int = 0):
    """A wavy ground truth and a noisy estimate in another (rotated, shifted) frame, offset in time."""
    rng = np.random.default_rng(seed)
    t_gt = np.arange(n) / 30.0
    gt = np.array(
        [
            _pose([0.3 * t, np.sin(t), 0.1 * np.cos(2 * t)], [0.0, 0.0, 0.5 * np.sin(t)])
            for t in t_gt
        ]
    )
    A = _pose([1.0, -2.0, 0.5], [0.1, -0.2, 0.7])
    t_est = t_gt[::2] + 0.004
    est = np.array(
        [
            A @ _pose(T[:3, 3] + rng.normal(0, 0.01, 3), rng.normal(0, 0.01, 3)) @ _rot(T)
            for T in gt[::2]
        ]
    )
    return t_est, est, t_gt, gt


def _rot(T: np.ndarray) -> np.ndarray:
    R = np.eye(4)
    R[:3, :3] = T[:3, :3]
    return R


def test_associate_takes_the_nearest_stamp_within_the_window():
    ie, ig = associate(np.array([0.0, 0.1, 0.5]), np.array([0.095, 0.01, 0.2]), max_dt=0.02)
    assert ie.tolist() == [0, 1] and ig.tolist() == [1, 0]


def test_ate_hand_computed_constant_offset_without_and_with_alignment():
    t = np.arange(5, dtype=float)
    gt = np.array([_pose([i, 0.0, 0.0], [0, 0, 0]) for i in range(5)])
    est = gt.copy()
    est[:, 1, 3] += 0.03  # 3 cm sideways everywhere
    raw = ate(t, est, t, gt, align=False)
    assert raw.rmse == pytest.approx(0.03) and raw.max == pytest.approx(0.03) and raw.n == 5
    assert ate(t, est, t, gt).rmse == pytest.approx(0.0, abs=1e-12)


def test_umeyama_recovers_a_known_rigid_transform():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(50, 3))
    T = _pose([0.5, -1.0, 2.0], [0.3, -0.4, 1.2])
    dst = src @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(umeyama_rigid(src, dst), T, atol=1e-10)


def test_ate_and_rpe_agree_with_evo():
    from evo.core import metrics as evo_metrics
    from evo.core import sync
    from evo.core.trajectory import PoseTrajectory3D

    t_est, est, t_gt, gt = _trajectory_pair()
    ours_ate = ate(t_est, est, t_gt, gt, max_dt=0.02)
    ours_rpe = rpe(t_est, est, t_gt, gt, delta=1, max_dt=0.02)

    ref = PoseTrajectory3D(poses_se3=list(gt), timestamps=t_gt)
    cand = PoseTrajectory3D(poses_se3=list(est), timestamps=t_est)
    ref, cand = sync.associate_trajectories(ref, cand, max_diff=0.02)
    assert ref.num_poses == ours_ate.n == len(t_est)
    cand_aligned = PoseTrajectory3D(poses_se3=cand.poses_se3, timestamps=cand.timestamps)
    cand_aligned.align(ref, correct_scale=False)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, cand_aligned))
    evo_ape = ape.get_all_statistics()
    assert ours_ate.rmse == pytest.approx(evo_ape["rmse"], rel=1e-9)
    assert ours_ate.mean == pytest.approx(evo_ape["mean"], rel=1e-9)
    assert ours_ate.median == pytest.approx(evo_ape["median"], rel=1e-9)
    assert ours_ate.max == pytest.approx(evo_ape["max"], rel=1e-9)
    assert ours_ate.std == pytest.approx(evo_ape["std"], rel=1e-9)

    rpe_t = evo_metrics.RPE(evo_metrics.PoseRelation.translation_part, delta=1)
    rpe_t.process_data((ref, cand))
    rpe_r = evo_metrics.RPE(evo_metrics.PoseRelation.rotation_angle_rad, delta=1)
    rpe_r.process_data((ref, cand))
    assert ours_rpe.n == len(rpe_t.error)
    assert ours_rpe.trans_rmse == pytest.approx(
        rpe_t.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-9
    )
    assert ours_rpe.rot_rmse == pytest.approx(
        rpe_r.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-6
    )


def test_too_few_associations_is_an_error():
    t = np.array([0.0, 1.0])
    poses = np.array([np.eye(4), np.eye(4)])
    with pytest.raises(ValueError, match="3 associated"):
        ate(t, poses, t + 0.5, poses)


def test_camera_heading_is_the_floor_direction_of_the_optical_axis():
    # a forward-looking camera (z forward, y down) on a robot turned by yaw about the map's z
    R_base_cam = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    yaws = np.radians([0.0, 30.0, 179.0, -135.0])
    poses = np.array([_pose([1.0, 2.0, 0.2], [0.0, 0.0, a]) for a in yaws])
    poses[:, :3, :3] = poses[:, :3, :3] @ R_base_cam
    # pitched 10 deg down: the heading does not change
    pitched = poses @ _pose([0, 0, 0], [np.radians(10.0), 0.0, 0.0])
    assert np.allclose(camera_heading(poses), yaws)
    assert np.allclose(camera_heading(pitched), yaws)
    assert camera_heading(poses[1]) == pytest.approx(np.radians(30.0))
    # the error wraps: 179 deg against -179 deg is -2 deg, not 358
    a = _pose([0, 0, 0], [0.0, 0.0, np.radians(179.0)])
    b = _pose([0, 0, 0], [0.0, 0.0, np.radians(-179.0)])
    a[:3, :3] = a[:3, :3] @ R_base_cam
    b[:3, :3] = b[:3, :3] @ R_base_cam
    assert float(heading_error_deg(a, b)) == pytest.approx(-2.0)
    assert float(heading_error_deg(b, a)) == pytest.approx(2.0)
