"""SE(3) helpers, the robust pose refinement, ORB bucketing and depth lookup of perception.slam."""

import numpy as np
import pytest

from perception.slam.features import bucket, hamming, lookup_depth
from perception.slam.geometry import Camera, inv, pose_delta, refine_pose, se3_exp, so3_exp, so3_log
from perception.slam.types import SlamParams

CAM = Camera(500.0, 500.0, 320.0, 240.0, 0.5 * 500.0)


def test_so3_exp_of_a_quarter_turn_about_z_and_log_round_trip():
    R = so3_exp(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    for w in ([0.1, -0.2, 0.3], [0.0, 0.0, 1e-9], [np.pi - 1e-6, 0.0, 0.0]):
        np.testing.assert_allclose(so3_log(so3_exp(np.array(w))), w, atol=1e-6)


def test_so3_exp_and_log_equal_scipys_rotation_vectors():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.r_[rng.uniform(0.0, np.pi - 1e-3, 190), 10.0 ** -rng.uniform(5, 12, 10)]
    for w in axes * angles[:, None]:
        R = Rotation.from_rotvec(w).as_matrix()
        np.testing.assert_allclose(so3_exp(w), R, atol=1e-14)
        np.testing.assert_allclose(so3_log(R), w, atol=1e-9)


def test_pose_delta_hand_values():
    T = se3_exp(np.array([0.3, 0.4, 0.0, 0.0, 0.0, 0.2]))
    d_t, d_r = pose_delta(np.eye(4), T)
    assert d_t == pytest.approx(0.5) and d_r == pytest.approx(0.2)
    np.testing.assert_allclose(inv(T) @ T, np.eye(4), atol=1e-12)


def _scene(n=200, seed=0):
    rng = np.random.default_rng(seed)
    xyz = np.c_[rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(2, 6, n)]
    T_true = se3_exp(np.array([0.05, -0.02, 0.1, 0.02, -0.03, 0.01]))
    pc = xyz @ T_true[:3, :3].T + T_true[:3, 3]
    uv = np.c_[CAM.fx * pc[:, 0] / pc[:, 2] + CAM.cx, CAM.fy * pc[:, 1] / pc[:, 2] + CAM.cy]
    return xyz, T_true, uv, pc[:, 2].copy()


def test_refine_pose_recovers_the_pose_and_rejects_gross_outliers():
    xyz, T_true, uv, depth = _scene()
    uv_noisy = uv + np.random.default_rng(1).normal(0, 0.5, uv.shape)
    uv_noisy[:20] += 40.0  # 10 % wrong matches
    T, inl = refine_pose(
        np.eye(4), xyz, uv_noisy, depth, np.ones(len(xyz)), CAM, huber_px=2.45, chi2_gate=7.815
    )
    d_t, d_r = pose_delta(T_true, T)
    assert d_t < 2e-3 and d_r < np.deg2rad(0.05)
    assert not inl[:20].any() and inl[20:].mean() > 0.9


def test_refine_pose_without_depth_is_plain_reprojection():
    xyz, T_true, uv, _ = _scene(seed=2)
    T, inl = refine_pose(
        se3_exp(np.array([0.02, 0.0, -0.03, 0.0, 0.01, 0.0])) @ T_true,
        xyz,
        uv,
        np.zeros(len(xyz)),
        np.ones(len(xyz)),
        CAM,
        2.45,
        7.815,
    )
    assert pose_delta(T_true, T)[0] < 1e-6 and inl.all()


def test_a_pose_prior_yields_to_many_points_and_holds_against_few():
    xyz, T_true, uv, depth = _scene(seed=3)
    T_prior = se3_exp(np.array([0.03, 0.0, 0.0, 0.0, 0.02, 0.0])) @ T_true
    weak = (T_prior, np.eye(6) * 1e2)  # sigma 10 cm / 6 degrees: the 200 points win
    T, _ = refine_pose(T_prior, xyz, uv, depth, np.ones(len(xyz)), CAM, 2.45, 7.815, prior=weak)
    assert pose_delta(T_true, T)[0] < 1e-4
    # eight points against a prior a million times surer than a pixel: the prior holds
    few = slice(0, 8)
    strong = (T_prior, np.eye(6) * 1e12)
    T, _ = refine_pose(
        T_true, xyz[few], uv[few], depth[few], np.ones(8), CAM, 2.45, 7.815, prior=strong
    )
    d_t, d_r = pose_delta(T_prior, T)
    assert d_t < 1e-4 and d_r < 1e-4


def _refine_reference(T, xyz, uv, depth, sigma, cam, huber_px, chi2_gate, prior=None):
    """The pose refinement written point by point (rounds 3, iterations 6), the definition the
    vectorised ``refine_pose`` must reproduce."""
    n = len(xyz)
    inlier = np.ones(n, bool)
    has_d = depth > 0
    ur_meas = uv[:, 0] - cam.bf / np.where(has_d, depth, 1.0)
    for r in range(3):
        for _ in range(6):
            H, g = np.zeros((6, 6)), np.zeros(6)
            used = 0
            for i in np.flatnonzero(inlier):
                x, y, z = T[:3, :3] @ xyz[i] + T[:3, 3]
                if z <= 1e-3:
                    continue
                used += 1
                a, b, c = cam.fx / z, cam.fy / z, cam.bf / z**2
                Ju = np.array([a, 0, -a * x / z, -a * x * y / z, a * (z + x * x / z), -a * y])
                Jv = np.array([0, b, -b * y / z, -b * (z + y * y / z), b * x * y / z, b * x])
                Jr = Ju + np.array([0, 0, c, c * y, -c * x, 0])
                u, v = cam.fx * x / z + cam.cx, cam.fy * y / z + cam.cy
                e = np.array([u - uv[i, 0], v - uv[i, 1], u - cam.bf / z - ur_meas[i]])
                rows = [(Ju, e[0]), (Jv, e[1])] + ([(Jr, e[2])] if has_d[i] else [])
                w = 1.0 / sigma[i] ** 2
                chi = np.sqrt(sum(ee * ee for _, ee in rows) * w)
                wh = w * (1.0 if chi <= huber_px else huber_px / chi)
                for Jk, ek in rows:
                    H += wh * np.outer(Jk, Jk)
                    g += wh * Jk * ek
            if used < 6:
                return T, np.zeros(n, bool)
            if prior is not None:
                D = T @ inv(prior[0])
                H, g = H + prior[1], g + prior[1] @ np.r_[D[:3, 3], so3_log(D[:3, :3])]
            dx = -np.linalg.solve(H + 1e-9 * np.eye(6), g)
            T = se3_exp(dx) @ T
            if np.linalg.norm(dx) < 1e-6:
                break
        pc = xyz @ T[:3, :3].T + T[:3, 3]
        z = np.maximum(pc[:, 2], 1e-3)
        u, v = cam.fx * pc[:, 0] / z + cam.cx, cam.fy * pc[:, 1] / z + cam.cy
        e2 = (u - uv[:, 0]) ** 2 + (v - uv[:, 1]) ** 2
        e2 = e2 + np.where(has_d, (u - cam.bf / z - ur_meas) ** 2, 0.0)
        gate = np.where(has_d, chi2_gate, chi2_gate * 5.991 / 7.815)
        inlier = (e2 / sigma**2 < gate) & (pc[:, 2] > 1e-3)
        if r == 1:
            huber_px = 1e9
    return T, inlier


def test_refine_pose_computes_the_point_by_point_definition():
    xyz, T_true, uv, depth = _scene(n=120, seed=5)
    rng = np.random.default_rng(6)
    uv = uv + rng.normal(0, 0.7, uv.shape)
    uv[:10] += 25.0  # wrong matches
    depth[rng.random(len(depth)) < 0.3] = 0.0  # keypoints without depth
    xyz[10] = [0.0, 0.0, -1.0]  # a point behind the camera
    sigma = 1.2 ** rng.integers(0, 4, len(xyz)).astype(float)
    T0 = se3_exp(np.array([0.03, -0.01, 0.02, 0.01, 0.0, -0.01])) @ T_true
    prior = (T0, np.eye(6) * 50.0)
    for pr in (None, prior):
        T, inl = refine_pose(T0, xyz, uv, depth, sigma, CAM, 2.45, 7.815, prior=pr)
        T_ref, inl_ref = _refine_reference(T0, xyz, uv, depth, sigma, CAM, 2.45, 7.815, pr)
        np.testing.assert_allclose(T, T_ref, atol=1e-9)
        np.testing.assert_array_equal(inl, inl_ref)


def test_bucket_spreads_keypoints_over_the_grid():
    rng = np.random.default_rng(0)
    # 400 strong corners crowded into one 40 px cell, 20 weak ones elsewhere
    uv = np.r_[rng.uniform(0, 39, (400, 2)), rng.uniform(100, 600, (20, 2))]
    resp = np.r_[np.full(400, 10.0), np.full(20, 0.1)]
    keep = bucket(uv, resp, (480, 640), 40, 50)
    assert len(keep) == 50
    assert np.sum(keep >= 400) == 20  # every weak cell got its share before the crowded one


def test_lookup_depth_rejects_edges_range_and_holes():
    depth = np.full((20, 20), 2.0, np.float32)
    depth[:, 10:] = 4.0  # a depth edge between columns 9 and 10
    depth[15, 3] = 0.0  # a hole
    uv = np.array([[5.0, 5.0], [9.0, 5.0], [15.0, 5.0], [3.0, 14.0], [3.0, 3.0]])
    p = SlamParams(depth_max_m=3.0)
    np.testing.assert_allclose(lookup_depth(depth, uv, p), [2.0, 0.0, 0.0, 0.0, 2.0])


def test_hamming_counts_differing_bits():
    a = np.zeros((2, 32), np.uint8)
    b = a.copy()
    b[0, 0] = 0b1011
    b[1, :] = 255
    assert hamming(a, b).tolist() == [3, 256]


def test_hamming_on_words_equals_the_bit_by_bit_count_when_broadcasting():
    rng = np.random.default_rng(4)
    a = rng.integers(0, 256, (50, 1, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (50, 8, 32), dtype=np.uint8)
    bits = np.unpackbits(a, axis=-1) != np.unpackbits(b, axis=-1)
    np.testing.assert_array_equal(hamming(a, b), bits.sum(axis=-1))
    # a strided view (not contiguous) counts the same
    np.testing.assert_array_equal(hamming(a[::2], b[::2, ::2]), bits[::2, ::2].sum(axis=-1))


def test_fill_pass_finds_keypoints_on_weak_texture_beside_strong():
    from perception.slam.features import extract, make_fill_orb, make_orb

    rng = np.random.default_rng(0)
    gray = np.full((240, 320), 120, np.uint8)
    # left half: high-contrast blocks; right half: faint 2-px speckles (plain concrete)
    gray[:, :160] = np.kron(rng.integers(0, 255, (60, 40)), np.ones((4, 4)))[:, :160]
    speck = rng.random((240, 160)) < 0.02
    gray[:, 160:][speck] = 95
    depth = np.full(gray.shape, 2.0, np.float32)
    p_off = SlamParams(n_features=300, n_detect=400)
    p_on = SlamParams(n_features=300, n_detect=400, fill_fast_threshold=5)
    off = extract(make_orb(p_off), gray, depth, p_off)
    on = extract(make_orb(p_on), gray, depth, p_on, make_fill_orb(p_on))
    right_off = int(np.sum(off.uv[:, 0] > 170))
    right_on = int(np.sum(on.uv[:, 0] > 170))
    assert right_on >= right_off + 20, (right_off, right_on)
    assert np.all(on.depth_m[on.uv[:, 0] > 170] > 0)


def test_orthonormalize_projects_a_drifted_rotation_back_onto_so3():
    from perception.slam.geometry import orthonormalize, so3_exp

    T = np.eye(4)
    T[:3, :3] = so3_exp(np.array([0.1, -0.2, 0.3])) * 1.01  # a product that has picked up scale
    T[:3, 3] = (1.0, 2.0, 3.0)
    R = orthonormalize(T)[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    np.testing.assert_allclose(R, so3_exp(np.array([0.1, -0.2, 0.3])), atol=1e-12)
    np.testing.assert_allclose(orthonormalize(T)[:3, 3], (1.0, 2.0, 3.0))


@pytest.mark.parametrize("level", [1, 3, 5])
def test_keypoints_of_coarse_levels_land_where_the_resized_image_has_them(level: int) -> None:
    """A keypoint OpenCV finds on pyramid level L of an image is the level-0 keypoint of that
    image resized by 1.2^L; ``level_zero_uv`` must put it where the resize's pixel-centre
    convention says it is in the full image (OpenCV's own position is up to 1.3 px up-left)."""
    import cv2

    from perception.slam.features import level_zero_uv

    rng = np.random.default_rng(level)
    img = cv2.GaussianBlur(rng.integers(0, 256, (240, 320), dtype=np.uint8), (0, 0), 1.5)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)
    orb = cv2.ORB_create(
        nfeatures=3000, scaleFactor=1.2, nlevels=8, edgeThreshold=19, patchSize=19, fastThreshold=10
    )
    kps, _ = orb.detectAndCompute(img, None)
    at_level = [k for k in kps if k.octave == level]
    assert len(at_level) >= 20
    s = 1.2**level
    small = cv2.resize(img, (round(320 / s), round(240 / s)), interpolation=cv2.INTER_LINEAR)
    small_kps, _ = orb.detectAndCompute(small, None)
    ref = np.array([k.pt for k in small_kps if k.octave == 0])
    ref_full = np.stack(
        [
            (ref[:, 0] + 0.5) * 320 / small.shape[1] - 0.5,
            (ref[:, 1] + 0.5) * 240 / small.shape[0] - 0.5,
        ],
        axis=1,
    )
    raw = np.array([k.pt for k in at_level])
    fixed = level_zero_uv(raw, np.full(len(raw), level), (240, 320), 1.2)

    def offsets(uv: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(uv[:, None, :] - ref_full[None], axis=2)
        j = d.argmin(axis=1)
        near = d[np.arange(len(uv)), j] < 0.6 * s
        return uv[near] - ref_full[j[near]]

    assert np.abs(offsets(fixed)).max() < 1e-3  # exactly the resized image's keypoints
    # OpenCV's are off by 0.5 (s - 1) up-left, plus s - W / round(W / s) of the position
    assert np.abs(offsets(raw)).mean() > 0.05 * (s - 1)


def test_base_information_maps_to_the_camera_through_the_lever_arm():
    """A prior stated on the base's pose error weighs the camera's error as the same motion
    seen from the camera: the quadratic forms agree for any small camera perturbation (finite
    differences), and a pure turn of the base about its own axis costs nothing sideways."""
    from perception.slam.geometry import base_to_camera_information

    T_base_cam = np.array(  # optical axis forward, 4 cm ahead of and 20 cm above the base
        [[0.0, 0.0, 1.0, 0.04], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.2], [0, 0, 0, 1.0]]
    )
    rng = np.random.default_rng(3)
    T_map_base = se3_exp(rng.normal(size=6))
    T_cam_map = inv(T_map_base @ T_base_cam)

    def base_error(xi_cam: np.ndarray) -> np.ndarray:  # left perturbation of T_cam_map
        T_map_base2 = inv(se3_exp(xi_cam) @ T_cam_map) @ inv(T_base_cam)
        D = inv(T_map_base) @ T_map_base2
        return np.r_[D[:3, 3], so3_log(D[:3, :3])]

    J = np.stack([base_error(1e-6 * e) / 1e-6 for e in np.eye(6)], axis=1)
    info_base = np.diag([1.0, 1e4, 1e2, 1e3, 1e3, 10.0])  # stiff sideways, loose along
    info_cam = base_to_camera_information(info_base, T_base_cam)
    assert np.abs(info_cam - J.T @ info_base @ J).max() < 1e-3 * np.abs(info_cam).max()
    # the base turning 0.1 rad in place: the camera swings 4 mm sideways, and that is no error
    turn = np.zeros(6)
    turn[5] = 0.1
    xi_cam = np.linalg.solve(J, turn)
    assert abs(float(xi_cam @ info_cam @ xi_cam) - 0.1**2 * 10.0) < 1e-3


def test_keypoint_arrays_equal_the_keypoints_own_fields():
    import cv2

    from perception.slam.features import keypoint_arrays

    kps = [cv2.KeyPoint(10.25 + i, 3.5 * i, 19.0, 0.0, 1e-3 * i, i % 8) for i in range(40)]
    octave, uv, response = keypoint_arrays(kps)
    assert octave.dtype == np.int64 and uv.dtype == np.float64 and uv.shape == (40, 2)
    np.testing.assert_array_equal(octave, [k.octave for k in kps])
    np.testing.assert_array_equal(uv, [k.pt for k in kps])
    np.testing.assert_array_equal(response, [k.response for k in kps])
    empty = keypoint_arrays([])
    assert empty[0].shape == (0,) and empty[1].shape == (0, 2)
