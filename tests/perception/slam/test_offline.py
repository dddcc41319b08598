"""The offline steps (perception.slam.offline): each frame solved again against the final map."""

import numpy as np

from core.camera import CameraIntrinsics
from perception.slam import Slam, SlamParams
from perception.slam.geometry import inv, pose_delta, se3_exp
from perception.slam.offline import refine_trajectory
from perception.slam.testing import T_world_cam_at, render

K = CameraIntrinsics.from_hfov(320, 240, np.deg2rad(60.0))


def _tracked(n: int = 10) -> tuple[Slam, list, np.ndarray, np.ndarray, np.ndarray]:
    """A slow drive and turn through the room, tracked with inline BA; the true poses in the
    map frame (the first camera's)."""
    truth = [T_world_cam_at(-2.0 + 0.04 * i, 0.1 * np.sin(0.3 * i), 0.05 * i) for i in range(n)]
    frames = [render(T, K, i / 10.0) for i, T in enumerate(truth)]
    slam = Slam(K, SlamParams(ba_async=False))
    for f in frames:
        slam.track(f)
    slam.finish()
    stamps, poses = slam.trajectory()
    true_map = np.array([inv(truth[0]) @ T for T in truth])
    return slam, frames, stamps, poses, true_map


def test_a_frame_off_its_pose_is_solved_back_onto_the_final_map():
    """A non-keyframe pose knocked 2 cm and 1 degree off comes back to the truth as closely as the
    map allows, to where the solve from its tracked pose goes; the keyframes' poses stay as BA
    left them, the map is untouched, and the same input gives the same poses."""
    slam, frames, stamps, poses, true_map = _tracked()
    assert len(stamps) == len(frames)
    kf_t = {round(kf.t, 6) for kf in slam.keyframes.frames}
    others = [i for i, t in enumerate(stamps) if round(t, 6) not in kf_t]
    assert others, "the drive must have frames that are not keyframes"
    i = others[len(others) // 2]
    bad = poses.copy()
    bad[i] = bad[i] @ se3_exp(np.r_[0.02, -0.01, 0.01, 0.0, np.deg2rad(1.0), 0.0])
    assert pose_delta(true_map[i], bad[i])[0] > 0.015
    ids, xyz = slam.map_points()

    out, n = refine_trajectory(slam, frames, stamps, bad)

    assert n == len(others)
    # back to the map's own accuracy (millimetres on this 320x240 render) ...
    d_t, d_r = pose_delta(true_map[i], out[i])
    assert d_t < 0.005 and np.degrees(d_r) < 0.15, (d_t, np.degrees(d_r))
    # ... and where the solve from the tracked pose lands: the map decides, not the start
    good, _ = refine_trajectory(slam, frames, stamps, poses)
    d_t, d_r = pose_delta(good[i], out[i])
    assert d_t < 2e-4 and np.degrees(d_r) < 0.01, (d_t, np.degrees(d_r))
    for k in range(len(stamps)):
        if k not in others:
            np.testing.assert_array_equal(out[k], bad[k])
    ids2, xyz2 = slam.map_points()
    np.testing.assert_array_equal(ids, ids2)
    np.testing.assert_array_equal(xyz, xyz2)
    again, _ = refine_trajectory(slam, frames, stamps, bad)
    np.testing.assert_array_equal(out, again)
    slam.close()


def test_a_frame_the_map_cannot_hold_keeps_its_tracked_pose():
    """A black frame (no keypoints) is not solved: its tracked pose stands."""
    slam, frames, stamps, poses, _ = _tracked(6)
    kf_t = {round(kf.t, 6) for kf in slam.keyframes.frames}
    others = [i for i, t in enumerate(stamps) if round(t, 6) not in kf_t]
    i = others[0]
    dark = list(frames)
    f = frames[i]
    dark[i] = type(f)(f.t, np.zeros_like(f.rgb), f.depth_m, K)
    out, n = refine_trajectory(slam, dark, stamps, poses)
    np.testing.assert_array_equal(out[i], poses[i])
    assert n == len(others) - 1
    slam.close()
