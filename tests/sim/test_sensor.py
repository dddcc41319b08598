"""The realistic sensor (sim/sensor.py): each effect measured against its hand-computed size,
the lens model against core.camera's undistortion, determinism, the off switch and the config."""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from core.camera import CameraIntrinsics, undistort_pixels
from core.labels import Label
from robots.port import Pose2D
from robots.spec import TurtleBot3Spec
from sim.robot import OdometryNoise, SimParams, SimRobot
from sim.sensor import (
    CameraMotion,
    SensorModel,
    SensorParams,
    blur_vector_px,
    edge_mask,
    jpeg_like,
    occlusion_mask,
    stereo_depth,
    vignetting_map,
)
from sim.world import parse_world

WALL = """\
name: wall
seed: 0
bridge:
  deck: {x: 0.0, y: 0.0, length: 20.0, width: 10.0, soffit: 4.0}
  columns:
    - {id: W, x: 3.0, y: 0.0, width: 1.0, depth: 4.0}
robot: {model: burger, x: 0.0, y: 1.0, yaw_deg: 0}
camera: {width: 320, height: 240, hfov_deg: 60, rate_hz: 10}
"""
P = SensorParams()
K = CameraIntrinsics.from_hfov(640, 480, math.radians(60))
FR1 = (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
"""TUM fr1's Kinect lens (its calibration page): a strong real distortion."""
BARREL = (-0.25, 0.0, 0.0, 0.0, 0.0)
"""A wide lens' barrel distortion: 4 % at the edge of a 60 deg image."""


@pytest.fixture(scope="module")
def wall_world():
    return parse_world(WALL, "wall.yaml")


def _noise(shape, seed=0):
    return np.random.default_rng(seed).standard_normal(shape, dtype=np.float32)


# --- depth ---------------------------------------------------------------------------------------


def test_depth_noise_grows_with_z_squared() -> None:
    shape = (200, 200)
    std = {}
    for z in (1.0, 2.0, 3.0):
        d = stereo_depth(np.full(shape, z, np.float32), P, _noise(shape))
        assert (d > 0).all()
        std[z] = float(d.std())
    # the white paper's formula: z^2 x subpixel / (f B) (3.6 mm at 1 m with 0.08 px, f 447 px)
    assert std[2.0] == pytest.approx(float(P.depth_sigma_m(2.0)), rel=0.1)
    assert std[3.0] / std[1.0] == pytest.approx(9.0, rel=0.15)
    assert float(P.depth_sigma_m(2.0)) / 2.0 < 0.02  # under the datasheet's 2 % at 2 m


def test_depth_comes_in_disparity_steps() -> None:
    """Without noise a depth ramp takes only the depths of whole 1/32 px disparity steps."""
    p = dataclasses.replace(P, depth_unit_m=0.0)
    z = np.linspace(3.0, 3.5, 1000, dtype=np.float32)[None, :]
    out = stereo_depth(z, p, None)
    fb = p.depth_focal_px * p.baseline_m
    steps = fb / out.astype(np.float64) / p.disparity_step_px
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)
    # at 3.25 m one step is z^2 step / (f B) = 14.8 mm: a few dozen levels over 0.5 m
    assert 25 <= len(np.unique(out)) <= 40


def test_no_depth_under_the_minimum_range() -> None:
    z = np.array([[0.1, 0.2, 0.27, 0.29, 0.5, 9.9, 10.5]], np.float32)
    out = stereo_depth(z, P, None)
    assert (out[0, :3] == 0).all() and (out[0, 3:6] > 0).all() and out[0, 6] == 0


def test_occlusion_shadow_left_of_a_near_object() -> None:
    """A 1 m board in front of a 4 m wall: the right imager cannot see the wall for
    f B (1/1 - 1/4) px left of the board's left edge."""
    z = np.full((10, 400), 4.0, np.float32)
    z[:, 200:300] = 1.0
    m = occlusion_mask(z, K.fx, P.baseline_m)
    shadow = K.fx * P.baseline_m * (1 / 1.0 - 1 / 4.0)  # 20.8 px
    row = np.flatnonzero(m[5])
    assert row.max() == 199 and len(row) == pytest.approx(shadow, abs=1.0)
    assert not m[:, 200:].any()  # nothing right of the edge, nothing on the board


def test_occlusion_mask_is_its_definition_on_random_depth() -> None:
    """Against the definition pixel by pixel: u is hidden when some u' > u on its row has a
    disparity larger by more than u' - u (+ half a pixel), i.e. fB/z' - u' > fB/z - u + 0.5."""
    rng = np.random.default_rng(5)
    z = rng.uniform(0.3, 6.0, (6, 90)).astype(np.float32)
    z[rng.random(z.shape) < 0.1] = 0.0  # invalid pixels
    m = occlusion_mask(z, K.fx, P.baseline_m)
    fb = np.float32(K.fx * P.baseline_m)
    h = np.where(z > 0, fb / np.where(z > 0, z, 1), 0).astype(np.float32)
    h -= np.arange(z.shape[1], dtype=np.float32)
    want = np.zeros_like(m)
    for v, u in np.ndindex(*z.shape):
        want[v, u] = z[v, u] > 0 and bool((h[v, u + 1 :] > h[v, u] + np.float32(0.5)).any())
    assert m.any() and np.array_equal(m, want)


def test_holes_along_a_depth_step() -> None:
    z = np.full((40, 40), 2.0, np.float32)
    z[:, 20:] = 2.5
    m = edge_mask(z, P.edge_jump, P.edge_holes_px)
    cols = np.flatnonzero(m.any(axis=0))
    assert cols.min() >= 17 and cols.max() <= 22 and m[:, 19:21].all()
    assert not edge_mask(np.full((40, 40), 2.0, np.float32), P.edge_jump, 2).any()


def test_dark_and_grazing_surfaces_lose_depth() -> None:
    model = SensorModel(dataclasses.replace(P, edge_holes_px=0), K, seed=0)
    z = np.full((480, 640), 2.0, np.float32)
    rgb = np.full((480, 640, 3), 128, np.uint8)
    rgb[:, :100] = 0  # black
    cos = np.ones((480, 640), np.float32)
    cos[:, 500:] = math.cos(math.radians(89.0))  # beyond grazing_deg[1]
    cos[:, 400:450] = math.cos(math.radians(85.0))  # halfway through the fade
    out = model.depth(z, rgb, cos)
    assert (out[:, :100] == 0).all() and (out[:, 500:] == 0).all()
    assert (out[:, 150:350] > 0).all()
    half = (out[:, 400:450] == 0).mean()
    assert 0.35 < half < 0.65


# --- lens ----------------------------------------------------------------------------------------


def _edge_columns(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row where the column is seen: the left boundary of its pixels (u - 0.5), and v."""
    col = labels == Label.COLUMN
    rows = np.flatnonzero(col.sum(axis=1) > 20)
    u = np.array([np.flatnonzero(col[r])[0] for r in rows], np.float64) - 0.5
    return u, rows.astype(np.float64)


def test_a_straight_edge_renders_curved_and_undistorts_straight(wall_world) -> None:
    """The column's vertical edge, 1 m left of the optical axis at 2.5 m: a straight line in a
    pinhole image; through the lens it bends, and undistorting its pixels with the camera model
    the frame publishes makes it straight again."""
    spec = dataclasses.replace(TurtleBot3Spec.burger(), camera_distortion=BARREL)
    opts = SimParams(odometry=OdometryNoise.none())
    robot = SimRobot(wall_world, spec=spec, options=opts)
    clean = SimRobot(wall_world, spec=spec, options=dataclasses.replace(opts, sensor_realism=False))
    try:
        f = robot.get_frame()
        assert f is not None and f.intrinsics.distortion == BARREL
        assert not clean.intrinsics.distorted
        u_pin, _ = _edge_columns(clean.get_frame().gt_labels)
        assert np.ptp(u_pin) <= 1.0  # pinhole: straight (integer boundaries)
        u, v = _edge_columns(f.gt_labels)
        assert np.ptp(u) >= 3.0  # distorted: bowed by several pixels
        und = undistort_pixels(np.stack([u, v], -1), f.intrinsics)
        assert np.ptp(und[:, 0]) <= 1.2
        assert np.median(und[:, 0]) == pytest.approx(np.median(u_pin), abs=1.0)
    finally:
        robot.close()
        clean.close()


def test_the_robot_publishes_its_spec_distortion(wall_world) -> None:
    r = SimRobot(wall_world, width=64, height=48)
    try:
        assert r.intrinsics.distortion == TurtleBot3Spec.burger().camera_distortion
        assert r.get_frame().intrinsics.distortion == r.intrinsics.distortion
    finally:
        r.close()


def test_camera_info_carries_the_distortion() -> None:
    pytest.importorskip("sensor_msgs")
    from robots.ros2.convert import camera_info_to_intrinsics, intrinsics_to_camera_info, s_to_stamp

    Kd = dataclasses.replace(K, distortion=FR1)
    info = intrinsics_to_camera_info(Kd, s_to_stamp(1.0), "camera_color_optical_frame")
    assert list(info.d) == list(FR1)
    assert camera_info_to_intrinsics(info) == Kd


# --- motion --------------------------------------------------------------------------------------


def _stripes(h=120, w=200) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    img[:, w // 2 :] = 200
    return img


def _ramp_width(row: np.ndarray) -> int:
    """Pixels strictly between the two levels of a blurred step."""
    return int(((row > 5) & (row < 195)).sum())


def test_blur_length_is_proportional_to_the_turn_rate() -> None:
    p = dataclasses.replace(P, rolling_shutter_s=0.0)
    k = K.scaled(200, 120)
    widths = []
    for w in (1.0, 2.0):
        motion = CameraMotion(angular_radps=(0.0, -w, 0.0))  # yawing left, level camera
        du, dv = blur_vector_px(motion, k, p.exposure_s, 2.0)
        assert du == pytest.approx(k.fx * w * p.exposure_s) and dv == pytest.approx(0.0)
        out, _ = SensorModel(p, k).geometric(_stripes(), None, motion, 2.0)
        widths.append(_ramp_width(out[60, :, 0].astype(int)))
    # 0.8 and 1.6 px x fx 173: blur ramps of ~1.4 and ~2.8 px
    assert widths[1] == pytest.approx(2 * widths[0], abs=1)
    assert widths[1] >= 2
    still, _ = SensorModel(p, k).geometric(_stripes(), None, CameraMotion(), 2.0)
    assert _ramp_width(still[60, :, 0].astype(int)) == 0


def test_rolling_shutter_shifts_rows_by_the_motion_during_readout() -> None:
    """Yawing at 1 rad/s with a 20 ms readout, the top and bottom rows see the scene
    fx x 1 rad/s x 20 ms apart (3.5 px at fx 173)."""
    p = dataclasses.replace(P, exposure_s=0.0)
    k = K.scaled(200, 120)
    img = _stripes()
    labels = (img[..., 0] > 100).astype(np.uint8)
    motion = CameraMotion(angular_radps=(0.0, -1.0, 0.0))
    out, lab = SensorModel(p, k).geometric(img, labels, motion, 2.0)

    def edge(row):
        r = out[row, :, 0].astype(np.float64) / 200.0  # subpixel edge: the step's area
        return len(r) - r.sum()

    shift = edge(119) - edge(0)
    expected = k.fx * 1.0 * p.rolling_shutter_s * (112 / 120)  # rows 0 and 119 on the 8 px grid
    assert shift == pytest.approx(expected, rel=0.15)
    assert edge(60) == pytest.approx(100.0, abs=0.6)  # the middle row is the frame's instant
    assert lab is not None and np.flatnonzero(lab[119])[0] > np.flatnonzero(lab[0])[0]


def test_the_robot_turning_blurs_its_frames(wall_world) -> None:
    opts = SimParams(odometry=OdometryNoise.none())
    r = SimRobot(wall_world, options=opts)
    try:
        m = r._camera_motion(0.0, 1.5, 0.0, 0.0)
        assert m.angular_radps == pytest.approx((0.0, -1.5, 0.0))
        # the camera is 4 cm ahead of the turning axis: it slides left (-x) at w x 0.04 m/s
        assert m.linear_mps == pytest.approx((-0.06, 0.0, 0.0))
        r.get_frame()
        r.drive(0.0, 1.5)
        r.step(0.5)  # up to speed
        f = r.get_frame()
        assert f is not None
        still = SimRobot(wall_world, options=opts)
        still.teleport(r.ground_truth_pose())
        g = still.get_frame()
        still.close()

        # less high-frequency energy in the moving frame (blur of fx w t = 2 px at 320 px)
        def sharp(x):
            return float(np.abs(np.diff(x.astype(np.float32), axis=1)).mean())

        assert sharp(f.rgb) < 0.9 * sharp(g.rgb)
    finally:
        r.close()


# --- colour --------------------------------------------------------------------------------------


def test_vignetting_darkens_the_corners() -> None:
    v = vignetting_map(K, 0.2)
    assert v[240, 320] == pytest.approx(1.0, abs=1e-3)
    assert v[0, 0] == pytest.approx(0.8, abs=1e-3) and v[479, 639] == pytest.approx(0.8, abs=2e-3)


def test_jpeg_like_loses_what_jpeg_loses() -> None:
    rng = np.random.default_rng(3)
    img = cv2.GaussianBlur((rng.random((240, 320, 3)) * 255).astype(np.uint8), (5, 5), 1.5)
    ours = jpeg_like(img, 90)
    _, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90]
    )
    real = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)

    def err(a):
        return float(np.sqrt(((a.astype(float) - img) ** 2).mean()))

    assert err(ours) > 0.5  # not a copy
    assert err(ours) == pytest.approx(err(real), rel=0.35)
    assert err(jpeg_like(img, 50)) > err(ours)  # lower quality, more loss
    assert jpeg_like(img, 0) is img
    with ThreadPoolExecutor(1) as pool:  # the chroma on another thread: the same numbers
        assert np.array_equal(jpeg_like(img, 90, pool), ours)


def test_auto_exposure_follows_a_dark_scene_with_lag() -> None:
    p = dataclasses.replace(P, exposure_drift_sigma=0.0, white_balance_sigma=0.0, jpeg_quality=0)
    p = dataclasses.replace(p, read_noise=0.0, shot_noise=0.0, vignetting=0.0)
    k = K.scaled(80, 60)
    m = SensorModel(p, k)
    bright = np.full((60, 80, 3), 128, np.uint8)
    dark = np.full((60, 80, 3), 80, np.uint8)
    assert m.apply_colour(bright, 0.0, k).mean() == pytest.approx(128, abs=1)
    first = m.apply_colour(dark, 0.1, k).mean()  # 0.2 of the way to full gain after 0.1 s
    later = m.apply_colour(dark, 3.0, k).mean()  # settled: 80 x min(128 / 80, 1.4)
    assert 80 < first < 100 and later == pytest.approx(112, abs=1.5)


def test_white_balance_drifts_slowly() -> None:
    k = K.scaled(80, 60)
    p = dataclasses.replace(P, jpeg_quality=0, read_noise=0.0, shot_noise=0.0, vignetting=0.0)
    m = SensorModel(p, k, seed=4)
    grey = np.full((60, 80, 3), 128, np.uint8)
    ratios = []
    for i in range(300):  # 30 s at 10 Hz
        out = m.apply_colour(grey, 0.1 * i, k).reshape(-1, 3).mean(axis=0)
        ratios.append(out[0] / out[2])
    r = np.array(ratios)
    assert np.abs(np.diff(r)).max() < 0.02  # slow: under 2 % per frame
    assert r.std() > 0.005  # but it does drift


# --- the robot's frames ----------------------------------------------------------------------------


def test_same_seed_same_frames_other_seed_others(wall_world) -> None:
    def frames(seed):
        r = SimRobot(wall_world, seed=seed, width=64, height=48)
        out = []
        r.drive(0.1, 0.5)
        for _ in range(3):
            r.step(0.1)
            f = r.get_frame()
            out.append((f.rgb.copy(), f.depth_m.copy()))
        r.close()
        return out

    a, b, c = frames(1), frames(1), frames(2)
    for (ra, da), (rb, db) in zip(a, b):
        assert np.array_equal(ra, rb) and np.array_equal(da, db)
    assert any(not np.array_equal(ra, rc) for (ra, _), (rc, _) in zip(a, c))


def test_off_switch_gives_the_clean_frame(wall_world) -> None:
    off = SimParams(odometry=OdometryNoise.none(), sensor_realism=False)
    r = SimRobot(wall_world, options=off)
    on = SimRobot(wall_world, options=SimParams(odometry=OdometryNoise.none()))
    try:
        f = r.get_frame()
        T = r.last_frame_T_world_cam()
        assert r._renderer is not None
        rgb, depth, labels = r._renderer.render(T)
        assert np.array_equal(f.rgb, rgb) and np.array_equal(f.depth_m, depth)
        assert np.array_equal(f.gt_labels, labels) and not f.intrinsics.distorted
        g = on.get_frame()
        assert not np.array_equal(g.rgb, f.rgb) and not np.array_equal(g.depth_m, f.depth_m)
    finally:
        r.close()
        on.close()


def test_the_switch_is_a_configuration_key() -> None:
    from executive import config

    cfg = config.apply(config.MissionConfig(), config.parse_set(["robot.sim.sensor_realism=false"]))
    assert cfg.robot.sim.sensor_realism is False
    assert config.MissionConfig().robot.sim.sensor_realism is True
    cfg = config.apply(
        config.MissionConfig(), config.parse_set(["robot.sim.sensor.subpixel_rms_px=0.05"])
    )
    assert cfg.robot.sim.sensor.subpixel_rms_px == 0.05
    with pytest.raises(config.ConfigError, match="jpeg_quality"):
        config.apply(
            config.MissionConfig(), config.parse_set(["robot.sim.sensor.jpeg_quality=500"])
        )


def test_inspection_capture_goes_through_the_colour_sensor(wall_world) -> None:
    spec = dataclasses.replace(
        TurtleBot3Spec.burger(),
        inspection_camera=dataclasses.replace(
            TurtleBot3Spec.burger().inspection_camera, width=192, height=108
        ),
    )
    on = SimRobot(wall_world, spec=spec)
    off = SimRobot(wall_world, spec=spec, options=SimParams(sensor_realism=False))
    try:
        a, Ka = on.capture_image()
        b, Kb = off.capture_image()
        assert a.shape == b.shape == (108, 192, 3) and Ka == Kb and not Ka.distorted
        diff = np.abs(a.astype(int) - b.astype(int))
        assert diff.mean() > 1.0  # exposure, noise, vignetting, compression
        assert np.corrcoef(a.ravel(), b.ravel())[0, 1] > 0.9  # the same picture
    finally:
        on.close()
        off.close()


def test_pose_without_a_still_frame(wall_world) -> None:
    """render() of a pose (benchmarks, tools) goes through the sensor as a still camera."""
    r = SimRobot(wall_world, width=64, height=48)
    try:
        rgb, depth, _ = r.render(Pose2D(0.0, 1.0, 0.0))
        assert rgb.shape == (48, 64, 3) and (depth[depth > 0] >= P.min_range_m).all()
    finally:
        r.close()
