"""Local BA's wheel-odometry edges between consecutive keyframes (``SlamParams.ba_odometry``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from perception.slam import Slam, SlamParams, bundle
from perception.slam.features import Features
from perception.slam.geometry import inv
from perception.slam.mapstore import Keyframe
from robots.port import Pose2D
from robots.spec import CameraMount


def _keyframe(index: int, T_map_cam: np.ndarray, odom: Pose2D, frame_no: int) -> Keyframe:
    empty = Features(
        np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros((0, 32), np.uint8), np.zeros(0)
    )
    return Keyframe(index, 0.1 * frame_no, T_map_cam, empty, np.zeros(0, np.int64), odom=odom, frame_no=frame_no)  # fmt: skip


def test_odometry_edge_pulls_the_loose_keyframe_sideways_and_in_yaw_not_along():
    """Two keyframes 15 cm apart that share no point: BA alone leaves the second where tracking
    put it; the odometry edge (the robot cannot slide sideways, its gyro turn is good to 0.01
    degrees, how far it went only to centimetres) takes its 2 cm sideways and 0.5 degree error
    down to 1 mm and 0.004 degrees and leaves 1.5 of the 2 cm along the way, which the odometry
    knows no better."""
    K = CameraIntrinsics.from_hfov(320, 240, math.radians(60))
    Tbc = CameraMount().T_base_cam()
    params = SlamParams(
        odom_sigma_rad=0.0002, odom_sigma_yaw_turn=0.006, odom_sigma_sideways_m=0.001
    )
    slam = Slam(K, params, T_base_cam=Tbc)
    try:
        o0, o1 = Pose2D(0.0, 0.0, 0.3), Pose2D(0.15 * math.cos(0.3), 0.15 * math.sin(0.3), 0.3)
        T0, T1 = o0.T() @ Tbc, o1.T() @ Tbc  # the truth, map = odometry frame here
        off = Pose2D(0.02, 0.02, math.radians(0.5))  # along, sideways, yaw in the base frame
        T1_tracked = o1.T() @ off.T() @ Tbc
        frames = [_keyframe(0, T0, o0, 0), _keyframe(1, T1_tracked, o1, 5)]
        pairs, motion, info = slam._odometry_edges(frames)
        assert pairs is not None and pairs.tolist() == [[0, 1]]
        np.testing.assert_allclose(motion[0], inv(T0) @ T1, atol=1e-12)

        def solve(with_odometry: bool) -> np.ndarray:
            problem = bundle.BaProblem(
                kf_index=np.array([0, 1]), poses=np.array([T0, T1_tracked]),
                fixed=np.array([True, False]), point_ids=np.zeros(0, np.int64),
                xyz=np.zeros((0, 3)), obs_kf=np.zeros(0, np.int64), obs_pt=np.zeros(0, np.int64),
                obs_uv=np.zeros((0, 2)), obs_ur=np.zeros(0), obs_sigma=np.zeros(0),
                cam=(K.fx, K.fy, K.cx, K.cy, 0.5 * K.fx), iterations=20,
                odom_pairs=pairs if with_odometry else None,
                odom_motion=motion if with_odometry else None,
                odom_information=info if with_odometry else None,
            )  # fmt: skip
            T = bundle.solve(problem).poses[1]
            E = inv(o1.T()) @ T @ inv(Tbc)  # the base's error in its own frame
            return np.array([E[0, 3], E[1, 3], math.degrees(math.atan2(E[1, 0], E[0, 0]))])

        along, side, yaw = solve(False)
        assert along == pytest.approx(0.02, abs=1e-4) and side == pytest.approx(0.02, abs=1e-4)
        assert yaw == pytest.approx(0.5, abs=1e-3)
        along, side, yaw = solve(True)
        assert abs(side) < 0.002 and abs(yaw) < 0.03, (side, yaw)
        assert along > 0.015, along  # 1 cm tracking prior against a 1.8 cm odometry sigma
    finally:
        slam.close()


def test_no_odometry_edges_without_odometry_or_when_switched_off():
    K = CameraIntrinsics.from_hfov(320, 240, math.radians(60))
    Tbc = CameraMount().T_base_cam()
    o = Pose2D(0.0, 0.0, 0.0)
    frames = [_keyframe(0, Tbc, o, 0), _keyframe(1, Tbc, None, 3), _keyframe(3, Tbc, o, 9)]
    for params in (SlamParams(), SlamParams(ba_odometry=False)):
        slam = Slam(K, params, T_base_cam=Tbc)
        try:
            # keyframe 1 has no odometry and 3 does not follow 1: nothing to link
            assert slam._odometry_edges(frames) == (None, None, None)
        finally:
            slam.close()
