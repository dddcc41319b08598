"""The SLAM tracker on rendered scenes (perception.slam.testing) and on the real TUM pair."""

import numpy as np
import pytest

from core.camera import CameraIntrinsics, RgbdFrame
from perception.slam import Slam, SlamParams, TrackingState
from perception.slam.geometry import inv, pose_delta
from perception.slam.metrics import ate
from perception.slam.testing import T_world_cam_at, render, true_surface_distance
from robots.port import Pose2D
from robots.spec import TurtleBot3Spec

K = CameraIntrinsics.from_hfov(320, 240, np.deg2rad(60.0))
FPS = 15.0
INLINE = SlamParams(ba_async=False)


def robot_path(i: int) -> tuple[float, float, float]:
    """A gentle S-curve through the room: (x, y, yaw) at frame i."""
    s = i / FPS
    return -2.5 + 0.25 * s, -0.5 + 0.3 * np.sin(s), 0.6 * np.sin(1.2 * s)


@pytest.fixture(scope="module")
def sequence() -> tuple[list[RgbdFrame], np.ndarray]:
    poses = np.array([T_world_cam_at(*robot_path(i)) for i in range(30)])
    return [render(T, K, i / FPS) for i, T in enumerate(poses)], poses


@pytest.fixture(scope="module")
def run(sequence):
    frames, _ = sequence
    slam = Slam(K, INLINE)
    results = [slam.track(f) for f in frames]
    yield slam, results
    slam.close()


def test_tracks_every_frame_with_millimetre_ate(sequence, run):
    _, poses = sequence
    slam, results = run
    assert all(r.state is TrackingState.OK for r in results)
    stamps, est = slam.trajectory()
    assert len(stamps) == len(poses)
    res = ate(stamps, est, np.arange(len(poses)) / FPS, poses)
    assert res.rmse < 0.01, res
    assert slam.stats["ba_runs"] >= 1
    assert len(slam.keyframes) >= 2


def test_first_pose_is_the_map_origin_and_results_are_consistent(run):
    _, results = run
    np.testing.assert_allclose(results[0].T_map_cam, np.eye(4))
    r = results[10]
    assert r.point_ids.dtype == np.int64 and r.pixels.dtype == np.float32
    assert len(r.point_ids) == len(r.pixels) == len(r.xyz) == r.n_inliers > 50
    assert len(np.unique(r.point_ids)) == len(r.point_ids)
    # every observed point projects back onto its pixel (within the refinement's noise)
    T_cam_map = inv(r.T_map_cam)
    pc = r.xyz @ T_cam_map[:3, :3].T + T_cam_map[:3, 3]
    u = K.fx * pc[:, 0] / pc[:, 2] + K.cx
    v = K.fy * pc[:, 1] / pc[:, 2] + K.cy
    err = np.hypot(u - r.pixels[:, 0], v - r.pixels[:, 1])
    assert np.median(err) < 1.0


def test_map_point_ids_persist_and_points_lie_on_the_surfaces(sequence, run):
    _, poses = sequence
    slam, results = run
    first = set(results[0].point_ids.tolist())
    # the same physical points keep their ids frames later
    assert len(first & set(results[8].point_ids.tolist())) > 100
    ids, xyz = slam.map_points()
    assert len(ids) == len(np.unique(ids)) > 500
    world = xyz @ poses[0][:3, :3].T + poses[0][:3, 3]
    dist = true_surface_distance(world)
    assert np.mean(dist) < 0.02 and np.mean(dist < 0.05) > 0.95
    culled = slam.pop_culled_ids()
    assert not set(culled.tolist()) & set(ids.tolist())
    assert len(slam.pop_culled_ids()) == 0


def test_one_tight_pass_after_the_wheels_prediction_tracks_as_the_two_passes():
    """With wheel odometry, the tight window alone from the prediction gives the poses of the
    two passes (the search window's, then the tight one from its pose) within a millimetre."""
    T_base_cam = TurtleBot3Spec.burger().camera.T_base_cam()
    poses = [Pose2D(*robot_path(i)) for i in range(30)]
    frames = [render(p.T() @ T_base_cam, K, i / FPS) for i, p in enumerate(poses)]
    runs = {}
    for shift in (2.0, None):
        slam = Slam(K, SlamParams(ba_async=False, tight_pass_max_shift_px=shift), T_base_cam)
        runs[shift] = [slam.track(f, p) for f, p in zip(frames, poses)], dict(slam.stats)
        slam.close()
    (one, one_stats), (two, two_stats) = runs[2.0], runs[None]
    assert one_stats["tight_passes"] >= 20 and two_stats["tight_passes"] == 0
    assert all(r.state is TrackingState.OK for r in one + two)
    for a, b in zip(one, two):
        d_t, d_r = pose_delta(a.T_map_cam, b.T_map_cam)
        assert d_t < 1e-3 and d_r < np.radians(0.05)
        assert abs(a.n_inliers - b.n_inliers) <= 0.05 * b.n_inliers


def test_blackout_reports_lost_then_recovers(sequence):
    frames, _ = sequence
    slam = Slam(K, INLINE)
    for f in frames[:10]:
        assert slam.track(f).state is TrackingState.OK
    black = np.zeros_like(frames[0].rgb)
    zero = np.zeros_like(frames[0].depth_m)
    for i in range(5):
        r = slam.track(RgbdFrame(frames[9].t + 0.01 * (i + 1), black, zero, K))
        assert r.state is TrackingState.LOST and r.T_map_cam is None and r.n_inliers == 0
    # data returns 10 frames later along the path: relocalised at once against the keyframes
    states = [slam.track(f).state for f in frames[20:24]]
    assert states[0] is TrackingState.OK, states
    assert slam.stats["relocalised"] >= 1
    slam.close()


def test_a_foreign_view_is_lost_not_a_wrong_pose(sequence):
    frames, _ = sequence
    slam = Slam(K, INLINE)
    for f in frames[:5]:
        slam.track(f)
    rng = np.random.default_rng(3)
    noise = rng.integers(0, 255, frames[0].rgb.shape, dtype=np.uint8)
    depth = rng.uniform(0.5, 4.0, frames[0].depth_m.shape).astype(np.float32)
    r = slam.track(RgbdFrame(frames[4].t + 0.05, noise, depth, K))
    assert r.state is TrackingState.LOST and r.T_map_cam is None


def test_no_depth_means_initialising_and_bad_frames_raise(sequence):
    frames, _ = sequence
    slam = Slam(K, INLINE)
    r = slam.track(RgbdFrame(0.0, frames[0].rgb, np.zeros_like(frames[0].depth_m), K))
    assert r.state is TrackingState.INITIALISING and r.T_map_cam is None
    assert slam.track(frames[1]).state is TrackingState.OK
    with pytest.raises(ValueError, match="not after"):
        slam.track(frames[1])
    small = RgbdFrame(5.0, frames[2].rgb[:100], frames[2].depth_m[:100], K)
    with pytest.raises(ValueError, match="differ"):
        slam.track(small)


def test_base_frame_origin_and_odometry_through_a_fast_turn():
    """With T_base_cam the map is the robot's start; odometry predicts a 2.84 rad/s turn at 10 Hz."""
    T_base_cam = TurtleBot3Spec.burger().camera.T_base_cam()
    start = Pose2D(-1.0, 0.2, 0.0)
    slam = Slam(K, INLINE, T_base_cam=T_base_cam)
    yaw_rate, dt = 2.84, 0.1
    states = []
    for i in range(7):
        pose = Pose2D(start.x, start.y, yaw_rate * dt * i)  # 16 degrees per frame, 1 rad in all
        T_world_cam = pose.T() @ T_base_cam
        odom = Pose2D(0.0, 0.0, pose.yaw)  # odometry frame = start pose
        r = slam.track(render(T_world_cam, K, i * dt), odom)
        states.append(r.state)
        if r.state is TrackingState.OK:
            T_true = np.linalg.inv(start.T()) @ T_world_cam
            dtr, drot = pose_delta(T_true, r.T_map_cam)
            assert dtr < 0.03 and drot < np.deg2rad(1.0), (i, dtr, drot)
    assert all(s is TrackingState.OK for s in states), states
    slam.close()


def test_lost_with_odometry_reanchors_after_a_second():
    """Camera dark for 1.5 s while the robot turns round: odometry carries the pose across."""
    T_base_cam = TurtleBot3Spec.burger().camera.T_base_cam()
    slam = Slam(K, INLINE, T_base_cam=T_base_cam)
    black = np.zeros((K.height, K.width, 3), np.uint8)
    zero = np.zeros((K.height, K.width), np.float32)
    t = 0.0
    for i in range(3):
        pose = Pose2D(-2.0 + 0.02 * i, 0.0, 0.0)
        assert slam.track(render(pose.T() @ T_base_cam, K, t), pose).state is TrackingState.OK
        t += 0.1
    for i in range(15):
        pose = Pose2D(-1.96, 0.0, np.pi * (i + 1) / 15)
        assert slam.track(RgbdFrame(t, black, zero, K), pose).state is TrackingState.LOST
        t += 0.1
    pose = Pose2D(-1.96, 0.0, np.pi)  # facing the unmapped half of the room
    r = slam.track(render(pose.T() @ T_base_cam, K, t), pose)
    assert r.state is TrackingState.OK and slam.stats["reanchored"] == 1
    T_true = np.linalg.inv(Pose2D(-2.0, 0.0, 0.0).T()) @ pose.T() @ T_base_cam
    assert pose_delta(T_true, r.T_map_cam)[0] < 0.01  # last tracked pose + exact odometry
    slam.close()


def test_real_tum_pair_relative_pose_within_8_mm_and_half_a_degree(real_data):
    from executive.io import tum

    pair = real_data("tum_fr1_xyz_pair")
    frames = list(tum.iter_frames(pair))
    gt_t, gt = tum.read_trajectory(pair / "groundtruth.txt")
    slam = Slam(frames[0].intrinsics, INLINE)
    results = [slam.track(f) for f in frames]
    assert [r.state for r in results] == [TrackingState.OK] * 2
    rel_est = inv(results[0].T_map_cam) @ results[1].T_map_cam
    d_t, d_r = pose_delta(inv(gt[0]) @ gt[1], rel_est)
    assert d_t < 0.008 and np.degrees(d_r) < 0.5, (d_t, np.degrees(d_r))
    slam.close()


def test_background_bundle_adjustment_is_applied(sequence):
    frames, poses = sequence
    slam = Slam(K, SlamParams(ba_async=True))
    try:
        for f in frames:
            assert slam.track(f).state is TrackingState.OK
        slam.finish()
        assert slam.stats["ba_runs"] >= 1 and not slam._ba.failed
        stamps, est = slam.trajectory()
        assert ate(stamps, est, np.arange(len(poses)) / FPS, poses).rmse < 0.01
    finally:
        slam.close()
    assert slam._ba._proc is None


def test_poses_stay_rigid_through_many_bundle_adjustments(sequence):
    """Regression: the BA correction ``new @ inv(old)`` once tripled a rotation's deviation from
    SO(3) per keyframe (inv transposes), until tracking jumped by centimetres after a BA."""
    frames, _ = sequence
    slam = Slam(K, SlamParams(ba_async=False, kf_min_frames=1, kf_translation_m=0.02))
    try:
        results = [slam.track(f) for f in frames]
        assert slam.stats["ba_runs"] >= 10

        def off_so3(T: np.ndarray) -> float:
            return float(np.abs(T[:3, :3] @ T[:3, :3].T - np.eye(3)).max())

        assert max(off_so3(kf.T_map_cam) for kf in slam.keyframes.frames) < 1e-12
        assert max(off_so3(r.T_map_cam) for r in results if r.T_map_cam is not None) < 1e-12
        assert slam.stats["ba_rejected"] == 0
    finally:
        slam.close()


def test_projection_matching_with_no_passing_candidate_returns_empty():
    """A predicted point whose only nearby keypoint fails the descriptor gate matches nothing."""
    from perception.slam.features import Features
    from perception.slam.mapstore import MapPoints
    from perception.slam.matching import Frustum, match_projection
    from perception.slam.types import SlamParams

    points = MapPoints()
    ids = points.add(
        np.array([[0.0, 0.0, 2.0]]),
        np.zeros((1, 32), np.uint8),
        np.zeros(3),
        np.array([0]),
        0,
    )
    feats = Features(
        uv=np.array([[100.0, 100.0]]),
        octave=np.array([0]),
        desc=np.full((1, 32), 255, np.uint8),  # 256 bits away from the point's descriptor
        depth_m=np.array([2.0]),
    )
    fr = Frustum(
        ids=np.asarray(ids).reshape(-1),
        uv=np.array([[100.5, 100.0]]),
        z=np.array([2.0]),
        octave=np.array([0]),
    )
    kp, pid = match_projection(fr, feats, points, SlamParams(), radius_px=5.0)
    assert kp.shape == (0,) and pid.shape == (0,)


def test_planar_prior_holds_camera_height_and_tilt_on_the_floor():
    """viaduct_6's survey driven live (320x240, 10 Hz, wheel odometry) for 90 s: the camera stays
    within 1 cm of its height and 0.3 degrees of its pitch. Without the planar prior the same drive
    ends 1.8 cm low and 0.65 degrees tilted, and 300 s of it 15 cm and 1.8 degrees
    (``benchmarks/slam.py --part mission``). The clean render (no realistic sensor): the prior's
    hold is what is measured here; with the D435 depth model and a 20 ms rolling shutter the
    same drive's height error reaches 1.1 cm."""
    from sim.robot import SimParams, SimRobot
    from sim.survey import PathFollower, auto_survey_path
    from sim.world import load_world

    world = load_world("viaduct_6")
    clean = SimParams(sensor_realism=False)
    robot = SimRobot(world, seed=1, width=320, height=240, options=clean)
    follower = PathFollower(auto_survey_path(world, 1.0))
    slam = Slam(robot.intrinsics, SlamParams(ba_async=False), T_base_cam=robot.T_base_cam)
    assert slam.params.planar_prior
    dz, dpitch = [], []
    try:
        while robot.now() < 90.0:
            frame = robot.get_frame()
            if frame is not None:
                r = slam.track(frame, robot.get_odometry().pose)
                assert r.state is TrackingState.OK
                Tw = robot.last_frame_T_world_cam()
                dz.append(r.T_map_cam[2, 3] - Tw[2, 3])
                pitch = np.arcsin(np.clip([r.T_map_cam[2, 2], Tw[2, 2]], -1.0, 1.0))
                dpitch.append(np.degrees(pitch[0] - pitch[1]))
            robot.drive(*follower.command(robot.ground_truth_pose()))
            robot.step(0.1)
    finally:
        slam.close()
        robot.close()
    assert len(dz) >= 850
    assert np.abs(dz).max() < 0.01, np.abs(dz).max()
    assert np.abs(dpitch).max() < 0.3, np.abs(dpitch).max()
