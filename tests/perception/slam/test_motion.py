"""Keypoints and depths brought to the frame's timestamp (perception.slam.motion), and the
SLAM's reproducibility."""

from dataclasses import replace

import numpy as np

from core.camera import CameraIntrinsics, RgbdFrame, project
from perception.slam import Slam, SlamParams
from perception.slam.geometry import so3_exp
from perception.slam.motion import at_frame_time, rotate, row_time_s
from perception.slam.testing import T_world_cam_at, render

K = CameraIntrinsics.from_hfov(320, 240, np.deg2rad(60.0))
P = SlamParams()
YAW_RATE = 2.0
"""rad/s: a robot turning in place near its top rate, a hand-held Kinect's roll and pitch."""


def _turned(yaw: float) -> np.ndarray:
    return T_world_cam_at(-2.0, -0.3, yaw)


def _twist() -> np.ndarray:
    """(v, w) of the turning camera in its own frame: yaw about world z is about camera -y."""
    return np.r_[0.0, 0.0, 0.0, 0.0, -YAW_RATE, 0.0]


def _grid() -> np.ndarray:
    v, u = np.mgrid[12:228:9, 12:308:9]
    return np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)


def test_rotate_and_row_times():
    b = np.array([[0.0, 0.0, 1.0]])
    np.testing.assert_allclose(
        rotate(b, np.array([0.0, 0.3, 0.0])), (so3_exp(np.array([0, 0.3, 0])) @ b.T).T
    )
    np.testing.assert_allclose(
        row_time_s(np.array([0.0, 120.0, 240.0]), 240, 0.02), [-0.01, 0, 0.01]
    )


def test_depth_taken_20_ms_early_is_read_where_the_ray_was_then():
    """A camera turning at 2 rad/s, its depth image 20 ms older than the colour (2.3 degrees,
    11 px): depths read at the keypoints' own pixels are off by decimetres at the column's and the
    walls' edges; read along the ray at the depth image's instant they are the true ones."""
    t, dt = 0.0, -0.02
    colour = render(_turned(0.0), K, t)
    depth = render(_turned(YAW_RATE * dt), K, t)
    uv = _grid()
    n = len(uv)
    args = (uv, np.zeros(n, np.int64), np.zeros((n, 32), np.uint8), depth.depth_m, K, P)
    naive = at_frame_time(*args)
    fixed = at_frame_time(*args, twist=_twist(), depth_dt_s=dt)
    truth = colour.depth_m[uv[:, 1].astype(int), uv[:, 0].astype(int)]
    both = (naive.depth_m > 0) & (fixed.depth_m > 0)
    assert both.mean() > 0.8
    e_naive = np.abs(naive.depth_m - truth)[both]
    e_fixed = np.abs(fixed.depth_m - truth)[both]
    assert np.percentile(e_fixed, 95) < 0.01, np.percentile(e_fixed, 95)
    assert np.percentile(e_naive, 95) > 0.1, np.percentile(e_naive, 95)
    np.testing.assert_allclose(fixed.uv, uv, atol=1e-9)  # no rolling shutter: pixels stay


def test_rolling_shutter_rows_are_turned_back_to_the_frame_time():
    """Points seen by a rolling-shutter camera (30 ms readout) turning at 2 rad/s land where the
    camera at the frame's timestamp would see them."""
    readout = 0.03
    rng = np.random.default_rng(0)
    xyz_world = np.c_[
        rng.uniform(0.0, 2.0, 200), rng.uniform(-1.5, 0.9, 200), rng.uniform(0.1, 1.2, 200)
    ]
    T0 = _turned(0.0)
    uv_true, _ = project((xyz_world - T0[:3, 3]) @ T0[:3, :3], K)
    uv = uv_true.copy()
    for _ in range(20):  # each row is exposed at its own instant: a fixed point per point
        s = row_time_s(uv[:, 1], K.height, readout)
        out = []
        for p, si in zip(xyz_world, s):
            T = _turned(YAW_RATE * si)
            out.append(project(((p - T[:3, 3]) @ T[:3, :3])[None], K)[0][0])
        uv = np.array(out)
    assert np.abs(uv - uv_true).max() > 3.0  # what the shutter did
    n = len(uv)
    feats = at_frame_time(uv, np.zeros(n, np.int64), np.zeros((n, 32), np.uint8),
                          np.zeros((K.height, K.width), np.float32), K, P, twist=_twist(),
                          readout_s=readout)  # fmt: skip
    np.testing.assert_allclose(feats.uv, uv_true, atol=0.05)


def _rolling_shutter_view(speed: float, readout: float):
    """Keypoints of a rolling-shutter camera driving forward at ``speed`` m/s (camera 0.2 m
    up, a robot's): where each point appears (row v exposed at ``row_time_s``), where the
    camera at the stamp sees it, the stamp's depth image and the true depths."""
    T0 = T_world_cam_at(-2.0, -0.3, 0.0, z=0.2)
    frame = render(T0, K)
    uv_true = _grid()
    iu, iv = uv_true[:, 0].astype(int), uv_true[:, 1].astype(int)
    z_true = frame.depth_m[iv, iu].astype(np.float64)
    keep = z_true > 0.3
    uv_true, z_true = uv_true[keep], z_true[keep]
    xyz_cam = (
        np.c_[(uv_true - [K.cx, K.cy]) / [K.fx, K.fy], np.ones(len(uv_true))] * z_true[:, None]
    )
    xyz_world = xyz_cam @ T0[:3, :3].T + T0[:3, 3]
    uv = uv_true.copy()
    for _ in range(20):  # each row is exposed at its own instant: a fixed point per point
        s = row_time_s(uv[:, 1], K.height, readout)
        out = []
        for p, si in zip(xyz_world, s):
            T = T_world_cam_at(-2.0 + speed * si, -0.3, 0.0, z=0.2)
            out.append(project(((p - T[:3, 3]) @ T[:3, :3])[None], K)[0][0])
        uv = np.array(out)
    return uv, uv_true, frame.depth_m, z_true


def test_rolling_shutter_of_a_camera_driving_forward_is_undone_with_the_depth():
    """A robot driving forward under a 20 ms readout: the later rows below the centre see the
    floor from nearer, the earlier rows above see the room from farther, and both put their
    points lower in the image than the stamp's camera sees them (a pitch up, the same sign on
    every row). Turning the rays back alone leaves that; with the depth the translation is
    undone too, and the depth is the one at the stamp."""
    speed, readout = 0.5, 0.02
    uv, uv_true, depth, z_true = _rolling_shutter_view(speed, readout)
    n = len(uv)
    args = (uv, np.zeros(n, np.int64), np.zeros((n, 32), np.uint8), depth, K, P)
    twist = np.r_[0.0, 0.0, speed, 0.0, 0.0, 0.0]  # forward is the optical axis
    off = np.abs(uv[:, 1] - K.cy) > 40
    shift = (uv - uv_true)[off, 1]
    assert (shift > 0).mean() > 0.95 and shift.max() > 0.5  # what the shutter did: all down
    fixed = at_frame_time(*args, twist=twist, readout_s=readout)
    ok = fixed.depth_m > 0
    assert ok.mean() > 0.8
    err = np.abs(fixed.uv - uv_true)[ok]
    assert err.max() < 0.05, err.max()
    np.testing.assert_allclose(fixed.depth_m[ok], z_true[ok], rtol=2e-3, atol=1e-3)


def _offset_sequence(n: int = 15) -> list[RgbdFrame]:
    """A turn at 1.2 rad/s, 30 fps, each depth image 15 ms before its colour image."""
    out = []
    for i in range(n):
        t = i / 30.0
        c = render(T_world_cam_at(-2.0 + 0.1 * t, 0.0, 1.2 * t), K, t)
        d = render(T_world_cam_at(-2.0 + 0.1 * (t - 0.015), 0.0, 1.2 * (t - 0.015)), K, t)
        out.append(RgbdFrame(t, c.rgb, d.depth_m, K, None, t - 0.015))
    return out


def test_the_same_input_gives_the_same_trajectory():
    """Inline BA (what ``bridge-inspect slam`` and the benchmarks run) is reproducible, with the
    timing compensation and a rolling shutter on."""
    frames = _offset_sequence()
    params = SlamParams(ba_async=False, rolling_shutter_s=0.01)
    runs = []
    for _ in range(2):
        slam = Slam(K, params)
        for f in frames:
            slam.track(f)
        slam.finish()
        runs.append(slam.trajectory())
        slam.close()
    assert len(runs[0][0]) == len(frames)
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_without_a_depth_time_or_shutter_nothing_changes():
    frames = _offset_sequence(6)
    synced = [replace(f, depth_t=None) for f in frames]
    trajectories = []
    for params in (
        SlamParams(ba_async=False),
        SlamParams(ba_async=False, motion_compensation=False),
    ):
        slam = Slam(K, params)
        for f in synced:
            slam.track(f)
        trajectories.append(slam.trajectory()[1])
        slam.close()
    np.testing.assert_array_equal(trajectories[0], trajectories[1])


def test_central_twists_of_a_constant_turn_are_exact():
    from perception.slam.offline import central_twists

    twist = np.r_[0.1, 0.0, 0.2, 0.3, -1.5, 0.2]
    stamps = np.arange(6) / 30.0
    poses = []
    for t in stamps:
        T = np.eye(4)
        T[:3, :3] = so3_exp(twist[3:] * t)
        poses.append(T)  # a pure turn: the translation part is left out
    got = central_twists(stamps, np.array(poses), np.r_[stamps, 5.0])
    for w in got[:-1]:
        assert w is not None
        np.testing.assert_allclose(w[3:], twist[3:], atol=1e-9)
    assert got[-1] is None  # no pose near it


def test_the_slam_command_runs_a_second_pass_only_where_timing_matters(tmp_path):
    import json

    from executive.cli import main
    from executive.io import tum

    frames = _offset_sequence(8)
    with tum.TumWriter(tmp_path / "seq", K, with_labels=False) as w:
        for f in frames:
            w.write(f)
    stats = tmp_path / "s.json"
    out = str(tmp_path / "t.txt")
    assert main(["slam", str(tmp_path / "seq"), "--out", out, "--stats", str(stats)]) == 0
    assert json.loads(stats.read_text())["passes"] == 1  # same stamps: nothing to compensate
    depth_list = tmp_path / "seq" / "depth.txt"
    lines = [ln.split() for ln in depth_list.read_text().splitlines() if not ln.startswith("#")]
    depth_list.write_text("".join(f"{float(t) - 0.015:.6f} {p}\n" for t, p in lines))
    assert main(["slam", str(tmp_path / "seq"), "--out", out, "--stats", str(stats)]) == 0
    s = json.loads(stats.read_text())
    assert s["passes"] == 2 and s["tracked"] == 8
