"""Camera model, TurtleBot3 specs and TUM I/O round trips."""

import numpy as np
import pytest

from core.camera import CameraIntrinsics, backproject, project
from executive.io import tum
from robots.spec import TurtleBot3Spec


def test_intrinsics_from_hfov_matches_hand_value():
    K = CameraIntrinsics.from_hfov(640, 480, np.deg2rad(60.0))
    # f = 320 / tan(30 deg) = 554.256
    assert K.fx == pytest.approx(554.2562584, abs=1e-6)
    assert (K.cx, K.cy) == (319.5, 239.5)


def test_project_backproject_round_trip():
    K = CameraIntrinsics.from_hfov(640, 480, np.deg2rad(60.0))
    u, v, z = (
        np.array([0.0, 100.0, 639.0]),
        np.array([0.0, 240.0, 479.0]),
        np.array([1.0, 2.5, 9.0]),
    )
    uv, front = project(backproject(u, v, z, K), K)
    np.testing.assert_allclose(uv, np.stack([u, v], 1), atol=1e-9)
    assert front.all()


def test_camera_mount_points_optical_axis_forward():
    T = TurtleBot3Spec.burger().camera.T_base_cam()
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-12)  # optical z = base x
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)  # optical y = down
    assert T[2, 3] == pytest.approx(0.20)


def test_specs_match_robotis_values():
    b, w = TurtleBot3Spec.burger(), TurtleBot3Spec.by_name("waffle_pi")
    assert (b.wheel_separation_m, b.max_linear_mps, b.max_angular_radps) == (0.160, 0.22, 2.84)
    assert (w.wheel_separation_m, w.max_linear_mps, w.max_angular_radps) == (0.287, 0.26, 1.82)
    with pytest.raises(ValueError, match="unknown TurtleBot3 model"):
        TurtleBot3Spec.by_name("roomba")


def test_quaternion_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = -q if q[3] < 0 else q
        np.testing.assert_allclose(tum.rot_to_quat(tum.quat_to_rot(*q)), q, atol=1e-9)


def test_tum_writer_reader_round_trip(tmp_path):
    from core.camera import RgbdFrame

    K = CameraIntrinsics.from_hfov(64, 48, np.deg2rad(60.0))
    rng = np.random.default_rng(1)
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 0.2]
    with tum.TumWriter(tmp_path, K) as w:
        for i in range(3):
            rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
            depth = rng.uniform(0.5, 5.0, (48, 64)).astype(np.float32)
            labels = rng.integers(0, 9, (48, 64), dtype=np.uint8)
            w.write(RgbdFrame(i / 30, rgb, depth, K, labels), T)
    frames = list(tum.iter_frames(tmp_path))
    assert len(frames) == 3
    assert frames[2].rgb.dtype == np.uint8 and frames[2].gt_labels is not None
    np.testing.assert_allclose(frames[2].depth_m, depth, atol=1.0 / 5000)
    np.testing.assert_array_equal(frames[2].gt_labels, labels)
    stamps, poses = tum.read_trajectory(tmp_path / "groundtruth.txt")
    assert len(stamps) == 3
    np.testing.assert_allclose(poses[1], T, atol=1e-6)


def test_tum_missing_rgb_txt_names_file(tmp_path):
    with pytest.raises(tum.DatasetError, match="rgb.txt"):
        tum.list_folder(tmp_path)


def test_tum_size_mismatch_is_reported(tmp_path):
    import cv2

    (tmp_path / "rgb").mkdir()
    (tmp_path / "depth").mkdir()
    cv2.imwrite(str(tmp_path / "rgb/0.png"), np.zeros((48, 64, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "depth/0.png"), np.zeros((40, 64), np.uint16))
    (tmp_path / "rgb.txt").write_text("0.0 rgb/0.png\n")
    (tmp_path / "depth.txt").write_text("0.0 depth/0.png\n")
    K = CameraIntrinsics.from_hfov(64, 48, 1.0)
    with pytest.raises(tum.DatasetError, match="differs"):
        next(tum.iter_frames(tmp_path, K))
