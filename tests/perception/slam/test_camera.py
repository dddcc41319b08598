"""The camera model with lens distortion (core.camera) and the SLAM that uses it."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from core.camera import (
    CameraIntrinsics,
    backproject,
    distort_pixels,
    project,
    undistort_pixels,
)
from perception.slam import Slam, SlamParams
from perception.slam.geometry import inv, pose_delta
from perception.slam.testing import T_world_cam_at, render

FR1 = (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
"""The TUM fr1 (Kinect v1) colour camera's plumb-bob coefficients."""
K_FR1 = CameraIntrinsics(517.3, 516.5, 318.6, 255.3, 640, 480, 5000.0, FR1)
K = CameraIntrinsics.from_hfov(320, 240, np.deg2rad(60.0))


def test_default_is_a_pinhole_and_four_coefficients_mean_k3_zero():
    assert not K.distorted and K.distortion == (0.0,) * 5 and K.pinhole() is K
    K4 = replace(K, distortion=(0.1, 0.0, 0.0, 0.0))
    assert K4.distortion == (0.1, 0.0, 0.0, 0.0, 0.0) and K4.distorted
    assert not K4.pinhole().distorted and K4.pinhole().fx == K.fx
    assert K4.scaled(640, 480).distortion == K4.distortion  # normalised coordinates: size-free
    with pytest.raises(ValueError, match="k1 k2 p1 p2"):
        CameraIntrinsics(1, 1, 0, 0, 2, 2, 5000.0, (0.1, 0.2))  # type: ignore[arg-type]


def test_distortion_matches_opencv_and_undistortion_inverts_it_at_the_corners():
    u, v = np.meshgrid(np.linspace(0, 639, 17), np.linspace(0, 479, 13))
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    und = undistort_pixels(uv, K_FR1)
    # the fr1 camera moves its corners by ~16 px: ignoring it is not a rounding matter
    assert np.abs(und - uv).max() > 15.0
    np.testing.assert_allclose(distort_pixels(und, K_FR1), uv, atol=1e-6)
    x = np.c_[(und - [K_FR1.cx, K_FR1.cy]) / [K_FR1.fx, K_FR1.fy], np.ones(len(und))]
    cv_uv = cv2.projectPoints(x, np.zeros(3), np.zeros(3), K_FR1.K(), np.array(FR1))[0]
    np.testing.assert_allclose(cv_uv.reshape(-1, 2), uv, atol=1e-6)
    # back-projection takes the image pixel; projection gives it back
    z = np.linspace(0.5, 4.0, len(uv))
    xyz = backproject(uv[:, 0], uv[:, 1], z, K_FR1)
    np.testing.assert_allclose(xyz[:, 2], z)
    back, front = project(xyz, K_FR1)
    assert front.all()
    np.testing.assert_allclose(back, uv, atol=1e-6)
    # without distortion nothing moves
    np.testing.assert_array_equal(undistort_pixels(uv, K), uv)


def test_slam_with_the_distortion_tracks_a_distorted_camera_better_than_without():
    """A distorted 320x240 camera (fr1's coefficients) through an S-curve, tracking alone (no
    BA): with the model, rotation stays within 0.25 degrees of the truth every frame; treating
    the image as a pinhole's bends the geometry (0.4 degrees)."""
    Kd = replace(K, distortion=FR1)
    poses = [T_world_cam_at(-2.5 + 0.25 * s, -0.5 + 0.3 * np.sin(s), 0.6 * np.sin(1.2 * s))
             for s in np.arange(12) / 30.0]  # fmt: skip
    frames = [render(T, Kd, i / 30.0) for i, T in enumerate(poses)]
    worst = {}
    for name, cam in (("model", Kd), ("pinhole", Kd.pinhole())):
        slam = Slam(cam, SlamParams(ba_async=False, ba_window=0))
        res = [slam.track(replace(f, intrinsics=cam)) for f in frames]
        slam.close()
        err = [pose_delta(inv(poses[0]) @ T, r.T_map_cam) for T, r in zip(poses, res)]
        worst[name] = (max(e[0] for e in err), np.degrees(max(e[1] for e in err)))
    assert worst["model"][1] < 0.25, worst
    assert worst["pinhole"][1] > 1.5 * worst["model"][1], worst
    assert worst["model"][0] < worst["pinhole"][0], worst


def test_track_result_pixels_are_image_pixels_of_a_distorted_camera():
    """The mission reads labels at TrackResult.pixels: they must be where the points are in the
    (distorted) image, not their undistorted pinhole positions."""
    Kd = replace(K, distortion=FR1)
    T0 = T_world_cam_at(-2.5, -0.5, 0.0)
    slam = Slam(Kd, SlamParams(ba_async=False))
    r = slam.track(render(T0, Kd, 0.0))
    slam.close()
    uv, _ = project(r.xyz, Kd)  # the map frame is this camera's
    np.testing.assert_allclose(r.pixels, uv, atol=1e-3)
    assert np.abs(undistort_pixels(r.pixels, Kd) - r.pixels).max() > 1.0


def test_dense_mapping_places_depth_pixels_of_a_distorted_camera_on_the_surfaces():
    """mapping.dense back-projects sampled depth pixels with the same camera model: with fr1's
    distortion its voxels sit on the room's surfaces; the pinhole model puts the image's edges
    centimetres off them."""
    from mapping.dense import DenseParams, DepthPoints
    from perception.slam.testing import true_surface_distance

    Kd = replace(K, distortion=FR1)
    T = T_world_cam_at(-2.5, -0.5, 0.3)
    f = render(T, Kd)
    labels = np.zeros(f.depth_m.shape, np.uint8)
    far = {}
    for name, cam in (("model", Kd), ("pinhole", Kd.pinhole())):
        dense = DepthPoints(DenseParams(stride_px=4, voxel_m=0.001, min_z_m=-1.0, max_depth_m=20.0))
        dense.observe(f.depth_m, labels, T, cam)
        far[name] = float(true_surface_distance(dense.last_xyz).max())
    assert far["model"] < 0.002 and far["pinhole"] > 0.02, far


def test_ros_camera_info_distortion_becomes_the_camera_model():
    pytest.importorskip("sensor_msgs.msg")
    from sensor_msgs.msg import CameraInfo

    from robots.ros2.convert import ImageEncodingError, camera_info_to_intrinsics

    info = CameraInfo()
    info.width, info.height = K_FR1.width, K_FR1.height
    info.k = [K_FR1.fx, 0.0, K_FR1.cx, 0.0, K_FR1.fy, K_FR1.cy, 0.0, 0.0, 1.0]
    info.distortion_model = "plumb_bob"
    info.d = list(FR1)
    assert camera_info_to_intrinsics(info, 5000.0) == K_FR1
    info.d = []  # a rectified stream often sends no coefficients at all
    assert not camera_info_to_intrinsics(info, 5000.0).distorted
    info.distortion_model, info.d = "rational_polynomial", [0.1] * 8
    with pytest.raises(ImageEncodingError, match="only plumb_bob"):
        camera_info_to_intrinsics(info)
