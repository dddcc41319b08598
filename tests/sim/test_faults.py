"""sim.faults: the spec parser and FaultyRobot, with hand-checked numbers."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics, RgbdFrame
from robots.port import Odometry, Pose2D, Robot
from robots.spec import TurtleBot3Spec
from sim.faults import (
    FaultSpec,
    FaultSpecError,
    FaultyRobot,
    Kidnap,
    Window,
    add_depth_noise,
    motion_blur,
    parse_faults,
    punch_holes,
    resolve_faults,
    wrap_with_faults,
)


class ExactRobot(Robot):
    """Unicycle with perfect odometry and a 30 Hz camera of constant depth (no simulator)."""

    def __init__(self, depth_m: float = 2.0, width: int = 64, height: int = 48) -> None:
        self.spec = TurtleBot3Spec.burger()
        self.intrinsics = CameraIntrinsics.from_hfov(width, height, math.radians(60.0))
        self.t, self.pose, self.cmd, self.k = 0.0, Pose2D(0.0, 0.0, 0.0), (0.0, 0.0), 0
        self.depth_m = depth_m
        self.extra_attribute = "passes through"

    def now(self) -> float:
        return self.t

    def step(self, dt_s: float) -> None:
        v, w = self.cmd
        p = self.pose
        self.pose = Pose2D(
            p.x + v * dt_s * math.cos(p.yaw + 0.5 * w * dt_s),
            p.y + v * dt_s * math.sin(p.yaw + 0.5 * w * dt_s),
            p.yaw + w * dt_s,
        )
        self.t += dt_s

    def get_frame(self) -> RgbdFrame | None:
        if self.t + 1e-9 < self.k / 30.0:
            return None
        t = self.k / 30.0
        self.k += 1
        K = self.intrinsics
        rgb = np.zeros((K.height, K.width, 3), np.uint8)
        return RgbdFrame(t, rgb, np.full((K.height, K.width), self.depth_m, np.float32), K)

    def get_odometry(self) -> Odometry:
        return Odometry(self.t, self.pose, *self.cmd)

    def drive(self, v_mps: float, w_radps: float) -> None:
        self.cmd = (v_mps, w_radps)

    def ground_truth_pose(self) -> Pose2D:
        return self.pose


# --- the spec ----------------------------------------------------------------------------------


def test_the_full_spec_string_parses() -> None:
    spec = parse_faults(
        "drop=0.2,blackout=30:1.0,depth_noise=0.01,blur=5,slip=0.1,drift=0.02,"
        "kidnap=60:1.0,walker=1,holes=0.05,low_texture=1"
    )
    assert spec == FaultSpec(
        drop=0.2,
        blackout=Window(30.0, 1.0),
        depth_noise=0.01,
        depth_holes=0.05,
        blur=5.0,
        slip=0.1,
        drift=0.02,
        kidnap=Kidnap(60.0, 1.0),
        walker=1,
        low_texture=True,
    )
    assert parse_faults(spec.describe()) == spec  # canonical string parses back
    assert parse_faults("walker=2:7.5").walker_start_s == 7.5
    assert parse_faults("walker=2:7.5").describe() == "walker=2:7.5"
    assert not parse_faults("").active and not parse_faults("none").active
    assert parse_faults(" drop = 0.5 , ").drop == 0.5


def test_world_mapping_and_cli_override() -> None:
    class World:
        path = "viaduct_2.yaml"
        faults = {"drop": 0.1, "blackout": [5, 2], "kidnap": {"at": 9, "distance": 0.5}}

    spec = resolve_faults(World(), "drop=0.3,slip=0.05")
    assert spec.drop == 0.3 and spec.slip == 0.05  # the command line wins
    assert spec.blackout == Window(5.0, 2.0) and spec.kidnap == Kidnap(9.0, 0.5)
    assert resolve_faults(None, None) == FaultSpec()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("dorp=0.2", r"--faults: 'dorp': unknown fault \(expected one of blackout, blur"),
        ("drop=1.5", r"^--faults: drop=1.5: expected a share in \[0, 1\)$"),
        ("drop=abc", r"drop=abc: expected a share in \[0, 1\)$"),
        ("blackout=30", r"blackout=30: expected START:DURATION"),
        ("kidnap=10:0", r"kidnap=10:0: expected DISTANCE in \(0, 50\] m$"),
        ("walker=1.5", r"walker=1.5: expected a whole number of walkers in \[0, 20\]$"),
        ("drop", r"'drop': expected key=value"),
        ("blur=-1", r"blur=-1: expected a number in \[0, 100\] px$"),
        # not finite, or beyond what any robot or camera does: the key and its range
        ("drift=nan", r"^--faults: drift=nan: expected a number in \[-0.5, 0.5\] rad/m$"),
        ("drop=nan", r"drop=nan: expected a share in \[0, 1\)$"),
        ("holes=inf", r"holes=inf: expected a share in \[0, 1\)$"),
        ("slip=-0.1", r"slip=-0.1: expected a share in \[0, 1\)$"),
        ("noise=inf", r"noise=inf: expected a number in \[0, 0.1\] m/m²$"),
        ("noise=0.5", r"noise=0.5: expected a number in \[0, 0.1\] m/m²$"),
        ("blur=1e308", r"blur=1e308: expected a number in \[0, 100\] px$"),
        ("drift=-3", r"drift=-3: expected a number in \[-0.5, 0.5\] rad/m$"),
        ("blackout=nan:1", r"blackout=nan:1: expected START in \[0, 86400\] s$"),
        ("blackout=5:-inf", r"blackout=5:-inf: expected DURATION in \(0, 86400\] s$"),
        ("kidnap=inf:1", r"kidnap=inf:1: expected AT in \[0, 86400\] s$"),
        ("kidnap=10:1e9", r"kidnap=10:1e9: expected DISTANCE in \(0, 50\] m$"),
        ("walker=nan", r"walker=nan: expected a whole number of walkers in \[0, 20\]$"),
        ("walker=21", r"walker=21: expected a whole number of walkers in \[0, 20\]$"),
        ("walker=1:inf", r"walker=1:inf: expected START in \[0, 86400\] s$"),
    ],
)
def test_bad_specs_are_one_line_errors_naming_the_culprit(text: str, message: str) -> None:
    with pytest.raises(FaultSpecError, match=message) as err:
        parse_faults(text)
    assert "\n" not in str(err.value)


def test_the_edges_of_each_range_are_accepted() -> None:
    spec = parse_faults(
        "drop=0,holes=0.999,slip=0,noise=0.1,blur=100,drift=-0.5,blackout=0:86400,"
        "kidnap=86400:50,walker=20:0"
    )
    assert spec.depth_noise == 0.1 and spec.blur == 100.0 and spec.drift == -0.5
    assert spec.blackout == Window(0.0, 86400.0) and spec.kidnap == Kidnap(86400.0, 50.0)
    assert spec.walker == 20 and spec.walker_start_s == 0.0


def test_a_mapping_with_non_finite_or_huge_values_is_refused_in_a_short_line() -> None:
    with pytest.raises(FaultSpecError, match=r"^w.yaml: faults: kidnap=.*expected DISTANCE"):
        parse_faults({"kidnap": {"at": 1.0, "distance": math.nan}}, "w.yaml: faults")
    # a structure of 9**8 leaves that shares its lists (what YAML aliases build): quoting it
    # whole took 351 MB; the message quotes 80 characters of it
    bomb: list = ["x"] * 9
    for _ in range(8):
        bomb = [bomb] * 9
    for key in ("drop", "noise", "blackout", "kidnap", "walker", "low_texture"):
        with pytest.raises(FaultSpecError) as err:
            parse_faults({key: bomb}, "w.yaml: faults")
        assert str(err.value).startswith(f"w.yaml: faults: {key}=[[[")
        assert len(str(err.value)) < 200 and "\n" not in str(err.value)
    with pytest.raises(FaultSpecError) as err:
        parse_faults({"x" * 10_000: 1}, "w.yaml: faults")
    assert "unknown fault" in str(err.value) and len(str(err.value)) < 250


def test_the_run_help_example_is_a_spec_that_parses() -> None:
    import re

    from executive.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    faults = next(a for a in sub.choices["run"]._actions if "--faults" in a.option_strings)
    example = re.search(r"e\.g\. '([^']+)'", faults.help or "")
    assert example is not None, faults.help
    assert parse_faults(example.group(1)).active


def test_world_errors_name_the_file() -> None:
    class World:
        path = "w.yaml"
        faults = {"blackout": {"start": 1}}

    with pytest.raises(FaultSpecError, match=r"^w.yaml: faults: blackout: expected keys start"):
        resolve_faults(World(), None)


# --- camera faults -----------------------------------------------------------------------------


def _run_frames(robot: FaultyRobot, seconds: float) -> list[RgbdFrame]:
    out = []
    for _ in range(int(round(seconds * 30))):
        robot.step(1.0 / 30.0)
        f = robot.get_frame()
        if f is not None:
            out.append(f)
    return out


def test_blackout_removes_exactly_the_frames_in_its_window() -> None:
    robot = FaultyRobot(ExactRobot(), parse_faults("blackout=1.0:0.5"))
    frames = _run_frames(robot, 2.0)
    # frames at k/30 s for k = 1..60; [1.0, 1.5) holds k = 30..44: 15 frames
    assert robot.counts["frames_blacked_out"] == 15
    assert len(frames) == 45
    assert not any(1.0 <= f.t < 1.5 for f in frames)


def test_drop_share_is_seeded_and_close_to_the_spec() -> None:
    a = FaultyRobot(ExactRobot(), parse_faults("drop=0.2"), seed=3)
    b = FaultyRobot(ExactRobot(), parse_faults("drop=0.2"), seed=3)
    fa, fb = _run_frames(a, 20.0), _run_frames(b, 20.0)
    assert [f.t for f in fa] == [f.t for f in fb]  # same seed, same losses
    # 600 frames, p = 0.2: mean 120, sd 9.8
    assert 90 <= a.counts["frames_dropped"] <= 150
    assert a.counts["frames_in"] == 600 and len(fa) == 600 - a.counts["frames_dropped"]


def test_depth_noise_sigma_grows_with_depth_squared() -> None:
    depth = np.full((200, 200), 2.0, np.float32)
    depth[:10] = 0.0
    noisy = add_depth_noise(depth, 0.01, np.random.default_rng(0))
    assert np.all(noisy[:10] == 0.0)  # holes stay holes
    valid = noisy[10:]
    assert valid.mean() == pytest.approx(2.0, abs=0.002)
    assert valid.std() == pytest.approx(0.01 * 2.0**2, rel=0.03)  # 4 cm at 2 m


def test_holes_are_blocks_covering_the_share() -> None:
    depth = np.ones((480, 640), np.float32)
    holed = punch_holes(depth, 0.25, np.random.default_rng(1))
    assert (holed == 0).mean() == pytest.approx(0.25, abs=0.02)  # 4800 blocks
    blocks = (holed == 0).reshape(60, 8, 80, 8)
    assert np.all(blocks.all(axis=(1, 3)) == blocks.any(axis=(1, 3)))  # whole 8x8 blocks


def test_motion_blur_of_an_edge_is_a_ramp() -> None:
    rgb = np.zeros((3, 12, 3), np.uint8)
    rgb[:, 6:] = 255
    row = motion_blur(rgb, 5)[1, :, 0].tolist()
    assert row == [0, 0, 0, 0, 51, 102, 153, 204, 255, 255, 255, 255]
    assert motion_blur(rgb, 1) is rgb


def test_blur_scales_with_speed_and_frames_are_altered() -> None:
    inner = ExactRobot()
    robot = FaultyRobot(inner, parse_faults("blur=10,noise=0.001"))
    assert robot.blur_length_px() == 0
    robot.drive(0.11, 0.0)  # half the Burger's 0.22 m/s
    assert robot.blur_length_px() == 5
    robot.drive(0.0, 2.84)
    assert robot.blur_length_px() == 10
    frames = _run_frames(robot, 0.5)
    assert robot.counts["frames_altered"] == len(frames) == 15


# --- odometry faults ---------------------------------------------------------------------------


def test_slip_moves_the_robot_less_than_odometry_says() -> None:
    inner = ExactRobot()
    robot = FaultyRobot(inner, parse_faults("slip=0.25"))
    robot.drive(0.2, 0.0)
    for _ in range(100):
        robot.step(0.01)
    assert inner.pose.x == pytest.approx(0.15)  # 1 s at 0.2 * 0.75
    odom = robot.get_odometry()
    assert odom.pose.x == pytest.approx(0.20)  # the wheels turned for 0.2 m
    assert odom.v_mps == pytest.approx(0.2)


def test_drift_bends_odometry_by_its_rate_per_metre() -> None:
    inner = ExactRobot()
    robot = FaultyRobot(inner, parse_faults("drift=0.02"))
    robot.drive(0.2, 0.0)
    for _ in range(500):
        robot.step(0.01)
    assert inner.pose.x == pytest.approx(1.0) and inner.pose.y == 0.0
    odom = robot.get_odometry().pose
    assert odom.yaw == pytest.approx(0.02)  # 0.02 rad over 1 m
    # an arc of curvature 0.02 /m over 1 m: y = (1 - cos 0.02) / 0.02 = 0.0099997
    assert odom.y == pytest.approx(0.0099997, abs=1e-6)
    assert odom.x == pytest.approx(math.sin(0.02) / 0.02, abs=1e-6)


def test_no_fault_means_no_wrapper_and_extras_pass_through() -> None:
    inner = ExactRobot()
    assert wrap_with_faults(inner, FaultSpec()) is inner
    wrapped = wrap_with_faults(inner, parse_faults("drop=0.1"))
    assert isinstance(wrapped, FaultyRobot)
    assert wrapped.extra_attribute == "passes through"
    assert wrapped.spec is inner.spec and wrapped.intrinsics is inner.intrinsics


# --- world faults on the simulator -------------------------------------------------------------


@pytest.fixture(scope="module")
def sim_robot_cls() -> type:
    sim_robot = pytest.importorskip("sim.robot")
    return sim_robot.SimRobot


def test_kidnap_carries_the_robot_to_a_free_spot_unseen_by_odometry(sim_robot_cls: type) -> None:
    from sim.robot import OdometryNoise, SimParams

    inner = sim_robot_cls("viaduct_2", seed=0, width=80, height=60,
                          options=SimParams(odometry=OdometryNoise.none()))  # fmt: skip
    robot = FaultyRobot(inner, parse_faults("kidnap=0.5:1.0"), seed=4)
    try:
        before = None
        for _ in range(20):
            if robot.now() < 0.5:
                before = robot.ground_truth_pose()
            robot.step(0.05)
        after = robot.ground_truth_pose()
        assert before is not None and robot.counts["kidnaps"] == 1
        assert math.hypot(after.x - before.x, after.y - before.y) == pytest.approx(1.0, abs=1e-6)
        assert robot.get_odometry().pose.as_list() == pytest.approx([0.0, 0.0, 0.0])
        assert robot.collisions() == 0
        robot.drive(0.1, 0.0)
        for _ in range(20):
            robot.step(0.05)
        assert robot.collisions() == 0  # the destination is free
    finally:
        robot.close()


def test_make_sim_robot_applies_world_and_cli_faults(sim_robot_cls: type) -> None:
    from sim.faults import make_sim_robot

    robot, world = make_sim_robot(
        "viaduct_2", "drop=0.5,low_texture=1", seed=2, width=80, height=60
    )
    try:
        assert isinstance(robot, FaultyRobot) and world.low_texture
        assert robot.fault_spec.drop == 0.5 and robot.intrinsics.width == 80
        assert robot.start_pose_world.x == pytest.approx(-1.5)  # SimRobot extras pass through
    finally:
        robot.close()
    plain, _ = make_sim_robot("viaduct_2", None, width=80, height=60)
    try:
        assert isinstance(plain, sim_robot_cls)
    finally:
        plain.close()


def test_walker_crosses_ahead_and_never_closes_in_on_the_robot(sim_robot_cls: type) -> None:
    from sim.faults import WALKER_CLEARANCE_M, WALKER_RADIUS_M

    inner = sim_robot_cls("viaduct_2", seed=0, width=80, height=60)
    robot = FaultyRobot(inner, parse_faults("walker=1:3.0"), seed=1)
    n_tri = len(inner.scene_mesh()[1])
    keep_out = robot.spec.footprint_radius_m + WALKER_RADIUS_M + WALKER_CLEARANCE_M
    closest = math.inf
    saw_obstacle = False
    last = (math.nan, math.nan)
    try:
        robot.drive(0.22, 0.0)  # towards the walker's line, 2 m ahead of where it was at 3 s
        for _ in range(int(30 / 0.05)):
            robot.step(0.05)
            gt = robot.ground_truth_pose()
            for x, y in robot.walker_positions():
                saw_obstacle = True
                if (x, y) != last:  # where the walker stepped, it kept its distance
                    closest = min(closest, math.hypot(x - gt.x, y - gt.y))
                last = (x, y)
            if robot.walker_positions():
                assert len(inner.scene_mesh()[1]) > n_tri  # the camera sees the walker
            if robot.now() > 14.0:
                robot.drive(-0.2 if gt.x > -0.6 else 0.0, 0.0)  # backs off: the walker goes on
            elif gt.x > 0.6:
                robot.drive(0.0, 0.0)  # stops ~0.55 m short of the walker's line
        assert saw_obstacle and robot.counts["walker_starts"] == 1
        assert robot.counts["walker_waits"] > 0, "the walker had to wait for the robot"
        assert closest >= keep_out - 1e-6
        assert robot.walker_positions() == [], "the walker has left after crossing"
        assert len(inner.scene_mesh()[1]) == n_tri
        assert robot.collisions() == 0
    finally:
        robot.close()


def test_the_fault_wrapper_passes_the_tilt_head_and_the_inspection_stream_through():
    from behaviors.testing import FakeRobot
    from robots.spec import TurtleBot3Spec
    from sim.faults import FaultyRobot, parse_faults

    inner = FakeRobot(spec=TurtleBot3Spec.by_name("burger_tilt"), capture_size=(96, 64))
    wrapped = FaultyRobot(inner, parse_faults("drop=0.1"), seed=0)
    wrapped.set_tilt(0.3)
    assert inner.tilt_cmd == 0.3
    for _ in range(20):
        wrapped.step(0.1)
    assert wrapped.tilt_rad() == inner.tilt_rad() > 0.25
    shot = wrapped.capture_image()
    assert shot is not None and shot[0].shape[:2] == (64, 96)
    assert wrapped.capture_intrinsics().width == 96
