"""SimRobot: camera geometry (hand-computed depths), labels, motion limits, odometry, collisions,
frame timing, determinism and obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.labels import Label
from robots.port import Pose2D
from sim.robot import OdometryNoise, SimParams, SimRobot
from sim.world import load_world, parse_world, true_face_goals

EXACT = SimParams(odometry=OdometryNoise.none(), sensor_realism=False)
"""Exact geometry: no odometry noise, the clean render (the realistic sensor has its own tests)."""


def test_depth_and_labels_against_geometry(wall_world) -> None:
    r = SimRobot(wall_world, options=EXACT)
    try:
        f = r.get_frame()
        assert f is not None and f.t == 0.0
        K = f.intrinsics
        assert (K.width, K.height) == (64, 48)
        assert K.fx == pytest.approx(32 / math.tan(math.radians(30)))
        # the column face at x = 2.5 is square to the optical axis; the camera sits at x = 0.04
        np.testing.assert_allclose(f.depth_m[20, :], 2.46, atol=1e-4)
        assert np.all(f.gt_labels[:20, :] == Label.COLUMN)
        # bottom row sees the floor: depth = h * fy / (v - cy) with h = 0.2
        expected = 0.2 * K.fy / (47 - K.cy)
        np.testing.assert_allclose(f.depth_m[47, :], expected, atol=1e-4)
        assert np.all(f.gt_labels[47, :] == Label.NONBRIDGE)
        # facing away: the top row meets the soffit (z = 4) at t = 3.8 / ((cy - 0) / fy)
        rgb, depth, labels = r.render(Pose2D(0.0, 0.0, math.pi))
        assert labels[0, 32] == Label.SLAB
        assert depth[0, 32] == pytest.approx(3.8 / (K.cy / K.fy), abs=1e-3)
        # beyond 10 m the depth is invalid (0) but the colour is still drawn
        assert np.any((depth == 0) & (labels == Label.NONBRIDGE))
        assert rgb.dtype == np.uint8 and rgb.shape == (48, 64, 3)
        r.close()
    finally:
        r.close()


def test_faces_differ_in_light() -> None:
    world = load_world("viaduct_2")
    r = SimRobot(world, width=64, height=48)
    try:
        means = []
        for g in true_face_goals(world, 1.5)[:4]:  # the four faces of C1
            rgb, _, labels = r.render(Pose2D(g.x, g.y, g.yaw))
            assert (labels == Label.COLUMN).mean() > 0.3
            means.append(rgb[labels == Label.COLUMN].mean())
        assert max(means) > 1.15 * min(means)
        assert 50 < min(means) and max(means) < 200  # exposed for the shade under the deck
    finally:
        r.close()


def test_camera_pose_is_spec_mount(wall_world) -> None:
    r = SimRobot(wall_world)
    try:
        T = r.T_world_cam()
        np.testing.assert_allclose(T[:3, 3], [0.04, 0.0, 0.20])
        np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-12)  # optical z = forward
        assert r.start_pose_world == Pose2D(0.0, 0.0, 0.0)
    finally:
        r.close()


def test_straight_drive_with_accel_limit_and_exact_odometry(wall_world) -> None:
    r = SimRobot(wall_world, options=EXACT)
    try:
        r.teleport(Pose2D(0.0, -4.0, math.pi))  # open floor behind the start
        r.drive(1.0, 0.0)  # clipped to 0.22 m/s
        r.step(5.0)
        p = r.ground_truth_pose()
        ramp = 0.22 / 2.5  # seconds to reach top speed
        expected = 0.22 * 5.0 - 0.22 * ramp / 2
        assert -p.x == pytest.approx(expected, abs=1e-3)
        assert p.y == pytest.approx(-4.0, abs=1e-9)
        odo = r.get_odometry()
        assert odo.t == pytest.approx(5.0)
        assert odo.pose.x == pytest.approx(expected, abs=1e-3)  # odom frame starts at identity
        assert odo.v_mps == pytest.approx(0.22, abs=1e-6)
        assert r.velocity == pytest.approx((0.22, 0.0))
    finally:
        r.close()


def test_turn_in_place(wall_world) -> None:
    r = SimRobot(wall_world, options=EXACT)
    try:
        r.drive(0.0, 1.0)
        r.step(1.0)
        ramp = 1.0 / 3.2
        assert r.ground_truth_pose().yaw == pytest.approx(1.0 - ramp / 2, abs=3e-3)
        assert r.ground_truth_pose().x == pytest.approx(0.0, abs=1e-9)
        assert r.get_odometry().w_radps == pytest.approx(1.0)
    finally:
        r.close()


@pytest.mark.parametrize(
    "bad", [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0), (0.0, -math.inf)]
)
def test_a_non_finite_command_stops_the_robot_and_the_pose_stays_finite(wall_world, bad) -> None:
    # a speed_mps="nan" port reached drive(): the pose became nan for good, the renderer crashed
    r = SimRobot(wall_world, options=EXACT)
    try:
        r.teleport(Pose2D(0.0, -4.0, math.pi))
        r.drive(0.2, 0.5)
        r.step(1.0)
        before = r.ground_truth_pose()
        r.drive(*bad)
        r.step(1.0)  # decelerates within the accel limits (0.08 s linear, 0.16 s angular)
        p = r.ground_truth_pose()
        assert all(math.isfinite(v) for v in (p.x, p.y, p.yaw))
        assert r.velocity == (0.0, 0.0)
        assert math.hypot(p.x - before.x, p.y - before.y) < 0.2 * 0.08 + 1e-6
        odo = r.get_odometry()
        assert all(math.isfinite(v) for v in (*odo.pose.as_list(), odo.v_mps, odo.w_radps))
        r.step(0.5)
        assert r.ground_truth_pose() == p
        f = r.get_frame()
        assert f is not None and np.isfinite(f.depth_m).all()
        r.drive(0.1, 0.0)  # a finite command afterwards drives again
        r.step(1.0)
        assert r.ground_truth_pose() != p
    finally:
        r.close()


def test_a_faulty_robot_passes_a_nan_command_on_as_a_stop(wall_world) -> None:
    from sim.faults import FaultyRobot, parse_faults

    inner = SimRobot(wall_world, options=EXACT)
    r = FaultyRobot(inner, parse_faults("slip=0.1"))
    try:
        r.drive(math.nan, 0.3)
        r.step(1.0)
        p = r.ground_truth_pose()
        assert p == Pose2D(0.0, 0.0, 0.0) and r.get_odometry().pose == Pose2D(0.0, 0.0, 0.0)
    finally:
        r.close()


def test_noisy_odometry_drifts_but_truth_is_deterministic(wall_world) -> None:
    def run(seed: int):
        r = SimRobot(wall_world, seed=seed)
        r.teleport(Pose2D(0.0, -4.0, math.pi))
        r.drive(0.2, 0.1)
        r.step(6.0)
        out = (r.ground_truth_pose(), r.get_odometry().pose)
        r.close()
        return out

    (t1, o1), (t2, o2), (t3, o3) = run(1), run(1), run(2)
    assert t1 == t2 and o1 == o2
    assert o1 != o3 and t1 != t3
    assert abs(o1.x - o3.x) < 0.05  # a few centimetres, not metres


def test_collision_blocks_and_counts_onsets(wall_world) -> None:
    r = SimRobot(wall_world, options=EXACT)
    try:
        r.drive(0.22, 0.0)
        r.step(15.0)  # 3.3 m of wheel travel, the face is 2.5 m ahead
        p = r.ground_truth_pose()
        assert p.x == pytest.approx(2.5 - 0.10, abs=0.01)  # stopped at the face minus radius
        assert r.collisions() == 1  # pushing on keeps one contact
        assert r.get_odometry().pose.x > 3.0  # the wheels kept turning
        r.drive(-0.22, 0.0)
        r.step(1.0)
        assert r.ground_truth_pose().x < 2.3
        r.drive(0.22, 0.0)
        r.step(3.0)
        assert r.collisions() == 2
    finally:
        r.close()


def test_each_contact_onset_is_an_event_naming_the_body(wall_world) -> None:
    """Driving into the column, backing off, then into an obstacle: one event per onset, each
    with its time, body, stopping pose, command and the contact point on the body."""
    r = SimRobot(wall_world, options=EXACT)
    try:
        r.drive(0.22, 0.0)
        r.step(15.0)
        events = r.collision_events()
        assert len(events) == r.collisions() == 1  # pushing on is the same contact
        ev = events[0]
        # 2.4 m to the contact at full speed after the 0.22 m/s ramp (2.5 m/s^2): ~10.95 s
        assert ev.t_s == pytest.approx(2.4 / 0.22 + 0.22 / 2.5 / 2, abs=0.02)
        assert ev.body == "column W"
        assert ev.pose.x == pytest.approx(2.4, abs=0.005) and abs(ev.pose.y) < 1e-9
        assert ev.cmd == (0.22, 0.0) and ev.velocity[0] == pytest.approx(0.22)
        assert ev.contact_xy[0] == pytest.approx(2.5, abs=1e-3)
        assert 0.0 < ev.depth_m < 0.22 / 240 + 1e-3  # at most one sub-step's travel
        r.drive(-0.22, 0.0)
        r.step(1.0)
        r.add_obstacle("box", 1.0, 1.0, (0.4, 0.4, 1.0))
        r.teleport(Pose2D(1.0, 0.5, math.pi / 2))
        r.drive(0.1, 0.0)
        r.step(4.0)  # 0.2 m to the box
        assert r.collisions() == 2
        (ev2,) = r.collision_events(since=1)
        assert ev2.body == "obstacle 0" and ev2.contact_xy[1] == pytest.approx(0.8, abs=1e-3)
        assert ev2.pose.y == pytest.approx(0.8 - 0.10, abs=0.005)
        assert ev2.t_s > ev.t_s + 1.0
    finally:
        r.close()


def test_collision_events_name_clutter_by_its_index() -> None:
    world = parse_world(
        """\
name: posts
seed: 0
bridge:
  deck: {x: 0.0, y: 0.0, length: 20.0, width: 10.0, soffit: 4.0}
  columns:
    - {id: C7, x: 6.0, y: 0.0, width: 1.0, depth: 1.0}
clutter:
  - {type: box, x: 2.0, y: 3.0, size: [0.5, 0.5, 1.0], label: nonbridge}
  - {type: cylinder, x: 1.0, y: 0.0, radius: 0.27, height: 1.7, label: nonstructural}
robot: {model: waffle_pi, x: 0.0, y: 0.0, yaw_deg: 0}
camera: {width: 64, height: 48, hfov_deg: 60, rate_hz: 10}
""",
        "posts.yaml",
    )
    r = SimRobot(world, options=EXACT)
    try:
        r.drive(0.2, 0.0)
        r.step(6.0)
        (ev,) = r.collision_events()
        assert ev.body == "clutter 1 (cylinder, nonstructural)"
        # the Waffle Pi's 0.15 m footprint cylinder stops 0.15 m short of the post's 0.27 m
        assert ev.pose.x == pytest.approx(1.0 - 0.27 - 0.15, abs=0.005)
        assert ev.contact_xy == pytest.approx((0.73, 0.0), abs=1e-3)
    finally:
        r.close()


def test_frames_arrive_at_rate_on_the_sim_clock(wall_world) -> None:
    r = SimRobot(wall_world)
    try:
        assert r.get_frame() is not None  # t = 0
        assert r.get_frame() is None
        r.step(0.05)
        assert r.get_frame() is None  # 10 Hz: next frame at 0.1 s
        r.step(0.05)
        f = r.get_frame()
        assert f is not None and f.t == pytest.approx(0.1)
        r.step(0.35)  # frames at 0.2, 0.3, 0.4 are due: only the newest is returned
        f = r.get_frame()
        assert f is not None and f.t == pytest.approx(0.4)
        assert r.get_frame() is None
    finally:
        r.close()


def test_frames_are_deterministic(wall_world) -> None:
    frames = []
    for _ in range(2):
        r = SimRobot(wall_world, seed=5, options=SimParams(depth_noise_per_m2=0.002))
        r.drive(0.1, 0.3)
        r.step(0.5)
        frames.append(r.get_frame())
        r.close()
    a, b = frames
    assert a is not None and b is not None
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth_m, b.depth_m)
    assert np.array_equal(a.gt_labels, b.gt_labels)


def test_obstacles_render_collide_and_move(wall_world) -> None:
    r = SimRobot(wall_world, options=EXACT)
    try:
        oid = r.add_obstacle("box", 1.0, 0.0, (0.4, 2.0, 1.0), 0.0, int(Label.NONSTRUCTURAL))
        _, depth, labels = r.render(r.ground_truth_pose())
        assert labels[20, 32] == Label.NONSTRUCTURAL
        assert depth[20, 32] == pytest.approx(0.8 - 0.04, abs=1e-4)
        v, t, lab = r.scene_mesh()
        assert t.max() < len(v) and len(lab) == len(t) and (lab == Label.NONSTRUCTURAL).sum() == 12
        r.move_obstacle(oid, 1.5, 0.0)
        _, depth, _ = r.render(r.ground_truth_pose())
        assert depth[20, 32] == pytest.approx(1.3 - 0.04, abs=1e-4)
        r.drive(0.22, 0.0)
        r.step(10.0)
        assert r.ground_truth_pose().x == pytest.approx(1.3 - 0.1, abs=0.01)
        assert r.collisions() == 1
        r.remove_obstacle(oid)
        _, depth, labels = r.render(Pose2D(0.0, 0.0, 0.0))
        assert labels[20, 32] == Label.COLUMN and depth[20, 32] == pytest.approx(2.46, abs=1e-4)
        with pytest.raises(ValueError, match="unknown obstacle id"):
            r.move_obstacle(oid, 0.0, 0.0)
    finally:
        r.close()


def test_resolution_override_keeps_aspect(wall_world) -> None:
    r = SimRobot(wall_world, width=32)
    try:
        assert (r.intrinsics.width, r.intrinsics.height) == (32, 24)
        f = r.get_frame()
        assert f is not None and f.rgb.shape == (24, 32, 3) and f.depth_m.dtype == np.float32
    finally:
        r.close()


def test_waffle_pi_limits(wall_world) -> None:
    from robots.spec import TurtleBot3Spec

    r = SimRobot(wall_world, spec=TurtleBot3Spec.waffle_pi(), options=EXACT)
    try:
        r.drive(0.0, 5.0)
        r.step(2.0)
        assert r.velocity[1] == pytest.approx(1.82)
    finally:
        r.close()


def test_odometry_heading_from_the_imu_drifts_less_than_from_the_wheels(wall_world) -> None:
    """As on a TurtleBot3 (turtlebot3_node's ``odometry.use_imu``), the odometry turns with the
    gyro: after 4 m and eight quarter turns its heading is 0.3-4.1 degrees off (the gyro's 0.3 %
    scale error), the wheels' difference 3.6-11.5 (radius errors of 0.1 %, encoder noise); on
    straight legs and stops only the gyro's bias and noise show (0.02-0.19 degrees over 38 s).
    A bad source is one clear error."""

    def heading_error_deg(seed: int, heading: str, turns: bool = True) -> float:
        r = SimRobot(wall_world, seed=seed, options=SimParams(odometry=OdometryNoise(heading=heading)))  # fmt: skip
        try:
            r.teleport(Pose2D(-6.0, -4.0, 0.0))
            for _ in range(8):
                r.drive(0.2, 0.0)
                r.step(2.5)
                r.drive(0.0, 0.8 if turns else 0.0)
                r.step(2.2)
            t, o = r.ground_truth_pose(), r.get_odometry().pose
        finally:
            r.close()
        # the odometry frame starts at identity, the truth at yaw 0
        return abs(math.degrees((o.yaw - t.yaw + math.pi) % (2 * math.pi) - math.pi))

    imu = [heading_error_deg(s, "imu") for s in range(6)]
    wheels = [heading_error_deg(s, "wheels") for s in range(6)]
    assert np.median(imu) < 0.4 * np.median(wheels), (imu, wheels)
    still = [heading_error_deg(s, "imu", turns=False) for s in range(6)]
    assert max(still) < 0.5, still  # straight legs and stops: bias and noise, no turn to scale
    with pytest.raises(ValueError, match="heading"):
        OdometryNoise(heading="compass")


def test_no_pybullet_banner_on_a_commands_output():
    """A bad-input error is one line: PyBullet's build-time banner must not come with it."""
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "executive.cli", "run", "--world", "no_such_world"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert "pybullet" not in r.stdout + r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    made = subprocess.run(
        [
            sys.executable,
            "-c",
            "from sim.robot import SimRobot; from sim.world import load_world;"
            "SimRobot(load_world('viaduct_2'), width=64, height=48); print('made')",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert made.stdout == "made\n" and "pybullet" not in made.stderr


# --- tilt head and inspection stream ---------------------------------------------------------
TILTED = SimParams(odometry=OdometryNoise.none(), tilt_head=True, sensor_realism=False)


def test_the_tilt_head_moves_at_its_speed_limit_within_its_limits(wall_world) -> None:
    fixed = SimRobot(wall_world, options=EXACT)
    r = SimRobot(wall_world, options=TILTED)
    try:
        assert fixed.spec.tilt_head is None and fixed.tilt_rad() == 0.0
        with pytest.raises(ValueError, match="no camera tilt head"):
            fixed.set_tilt(0.1)
        head = r.spec.tilt_head
        assert head is not None and head.max_speed_radps == 1.0
        with pytest.raises(ValueError, match="limits"):
            r.set_tilt(math.radians(61.0))
        with pytest.raises(ValueError, match="limits"):
            r.set_tilt(math.radians(-11.0))
        r.set_tilt(0.5)
        r.step(0.25)  # 60 sub-steps of 1/240 s at 1 rad/s
        assert r.tilt_rad() == pytest.approx(0.25, abs=1e-9)
        r.step(0.5)  # arrives at 0.5 and stays
        assert r.tilt_rad() == pytest.approx(0.5, abs=1e-12)
        r.set_tilt(0.0)
        r.step(0.1)
        assert r.tilt_rad() == pytest.approx(0.4, abs=1e-9)
    finally:
        r.close()
        fixed.close()


def test_frames_are_rendered_at_the_tilt_they_were_taken_at(wall_world) -> None:
    from mapping.coverage import camera_pose_on_floor

    tilt = math.radians(30.0)
    r = SimRobot(wall_world, options=TILTED)
    try:
        r.set_tilt(tilt)
        r.step(1.0)
        f = r.get_frame()
        assert f is not None and r.last_frame_tilt_rad() == pytest.approx(tilt)
        K = f.intrinsics
        # the column face x = 2.5 lies 2.46 m ahead of the camera; a ray of row v, turned up by
        # the tilt, meets it at depth 2.46 / (cos t + (v - cy) / fy * sin t)
        for v in (5, 20, 40):
            expected = 2.46 / (math.cos(tilt) + (v - K.cy) / K.fy * math.sin(tilt))
            np.testing.assert_allclose(f.depth_m[v, :], expected, atol=2e-4)
        # the pose the frame is recorded with is the mount's at that tilt, as the coverage model
        # and the captures compute it
        T = r.last_frame_T_world_cam()
        np.testing.assert_allclose(T, camera_pose_on_floor(0, 0, 0, r.T_base_cam, tilt), atol=1e-12)
        np.testing.assert_allclose(T, r.T_base_cam_at(tilt), atol=1e-12)
    finally:
        r.close()


def test_a_capture_is_one_render_at_the_inspection_cameras_resolution(
    wall_world, monkeypatch
) -> None:
    from sim.render import RaycastRenderer

    sizes: list[tuple[int, int]] = []
    real = RaycastRenderer.render

    def counted(self, T):
        sizes.append((self.K.width, self.K.height))
        return real(self, T)

    monkeypatch.setattr(RaycastRenderer, "render", counted)
    r = SimRobot(wall_world, options=TILTED)
    try:
        r.set_tilt(0.2)
        r.step(0.5)
        assert r.get_frame() is not None and sizes == [(64, 48)]
        rgb, K = r.capture_image()
        assert sizes == [(64, 48), (1920, 1080)]  # one cast, at full resolution
        assert rgb.shape == (1080, 1920, 3) and rgb.dtype == np.uint8
        assert (K.width, K.height, K.cx, K.cy) == (1920, 1080, 959.5, 539.5)
        assert K.fx == pytest.approx(960 / math.tan(math.radians(34.5)))
        assert r.capture_intrinsics() == K
        # against the 64x48 frames of 60 deg: 30x the pixels, a focal length scaled by the FOVs
        f = r.intrinsics.fx
        assert K.fx / f == pytest.approx(
            30 * math.tan(math.radians(30)) / math.tan(math.radians(34.5))
        )
        np.testing.assert_allclose(r.last_capture_T_world_cam(), r.T_world_cam(), atol=1e-12)
        # perception keeps its own frame size
        r.step(0.2)
        assert r.get_frame().rgb.shape == (48, 64, 3)
    finally:
        r.close()
