"""The mission runner with the fake robot and perception: outputs, outcomes, SIGINT, resume,
full disk, bad trees; and (slow) one real mission on viaduct_2 in the simulator."""

from __future__ import annotations

import errno
import json
import os
import signal
from pathlib import Path

import pytest

from behaviors.testing import FakeColumn, FakeNavigator, FakeRobot, make_world
from executive.config import ConfigError, SegmentationParams, build
from executive.io.summary import MissionSummary
from executive.mission import captures as cap_mod
from executive.mission.runner import MissionConfig, exit_code, run_mission
from robots.port import Pose2D

COLUMNS = [(1, (3.0, 0.0), 120), (2, (3.0, 4.0), 60)]


def fake_factories(robot: FakeRobot | None = None):
    def robot_factory(cfg):
        return robot or FakeRobot(pose=Pose2D(0.0, 0.0, 0.0)), None

    def wm_factory(cfg, r):
        cols = [FakeColumn(i, xy, n_points=n) for i, xy, n in COLUMNS]
        wm = make_world(columns=cols, robot=r)
        wm.services.params.standoff_m = cfg.mission.standoff_m
        return wm

    return {"robot_factory": robot_factory, "world_model_factory": wm_factory}


def run(tmp_path: Path, robot: FakeRobot | None = None, **kw) -> MissionSummary:
    cfg = build({"out": tmp_path, "progress": False, "segmenter": "oracle", **kw})
    return run_mission(cfg, **fake_factories(robot))


def test_fake_mission_writes_every_output(tmp_path: Path) -> None:
    s = run(tmp_path, max_sim_time_s=300)
    assert s.outcome == "completed" and exit_code(s) == 0
    assert s.faces_captured == 8 and s.images == 24 and s.collisions == 0
    assert s.columns_mapped == 2 and s.sim_time_s > 0
    for name in ("summary.json", "captures.jsonl", "map.json", "ticks.jsonl", "report.html"):
        assert (tmp_path / name).exists(), name
    caps = [json.loads(x) for x in (tmp_path / "captures.jsonl").read_text().splitlines()]
    assert len(caps) == 24 and all((tmp_path / c["image"]).exists() for c in caps)
    c0 = caps[0]
    assert {"image", "column", "face", "t", "pose", "goal", "pose_world", "quality"} <= set(c0)
    # the paper's order: column 1 (most points) first, its nearest face (-x) first
    assert (c0["column"], c0["face"]) == (1, 2)
    ticks = [json.loads(x) for x in (tmp_path / "ticks.jsonl").read_text().splitlines()]
    assert ticks[0]["status"]["Mission"] == "RUNNING"
    assert ticks[-1]["status"].get("Mission") == "SUCCESS"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {
        "world",
        "tree",
        "seed",
        "standoff_m",
        "outcome",
        "sim_time_s",
        "wall_time_s",
        "columns_mapped",
        "faces_captured",
        "collisions",
    } <= set(summary)


def test_timeout_outcome(tmp_path: Path) -> None:
    s = run(tmp_path, max_sim_time_s=5)
    assert s.outcome == "timeout" and exit_code(s) == 1 and s.sim_time_s == pytest.approx(5.0)


class InterruptingRobot(FakeRobot):
    """Sends itself SIGINT at ``at_s`` of robot time, as a user pressing Ctrl-C."""

    def __init__(self, at_s: float, sig: int = signal.SIGINT) -> None:
        super().__init__()
        self.at_s, self.sig, self.sent = at_s, sig, False

    def step(self, dt_s: float) -> None:
        super().step(dt_s)
        if not self.sent and self.t >= self.at_s:
            self.sent = True
            os.kill(os.getpid(), self.sig)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_robot_flushes_and_exits_non_zero(tmp_path: Path, sig: int) -> None:
    robot = InterruptingRobot(12.0, sig)
    s = run(tmp_path, robot=robot)
    assert s.outcome == "interrupted" and exit_code(s) != 0
    assert robot.cmd == (0.0, 0.0) and robot.closed
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["outcome"] == "interrupted" and on_disk["sim_time_s"] == pytest.approx(
        12.0, abs=0.15
    )
    lines = (tmp_path / "captures.jsonl").read_text().splitlines()
    assert len(lines) == on_disk["images"] and all(json.loads(x) for x in lines)


def test_resume_continues_and_skips_faces_already_done(tmp_path: Path) -> None:
    first = run(tmp_path, robot=InterruptingRobot(30.0))
    assert first.outcome == "interrupted"
    done_before = {tuple(f) for f in first.faces_done}
    assert 1 <= len(done_before) < 8
    second = run(tmp_path, resume=True, max_sim_time_s=300)
    assert second.outcome == "completed" and second.resumed_faces == len(done_before)
    caps = [json.loads(x) for x in (tmp_path / "captures.jsonl").read_text().splitlines()]
    per_face: dict = {}
    for c in caps:
        per_face[(c["column"], c["face"])] = per_face.get((c["column"], c["face"]), 0) + 1
    assert len(per_face) == 8
    assert all(
        n <= 3 + 2 for n in per_face.values()
    )  # a face interrupted mid-capture may get extra
    assert all(per_face[f] == 3 for f in done_before)
    assert len({c["image"] for c in caps}) == len(caps)


def test_full_disk_ends_the_mission_with_a_clear_message(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"n": 0}
    real = cap_mod.write_bytes_exclusive

    def filling(path, data):
        calls["n"] += 1
        if calls["n"] > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, data)

    monkeypatch.setattr(cap_mod, "write_bytes_exclusive", filling)
    with pytest.raises(cap_mod.StorageError, match="No space left") as err:
        run(tmp_path, max_sim_time_s=300)
    assert err.value.summary_path == tmp_path / "summary.json"
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["outcome"] == "storage_error" and exit_code(s) == 3 and "No space left" in s["message"]
    assert len((tmp_path / "captures.jsonl").read_text().splitlines()) == 2


def test_bad_tree_fails_before_anything_starts(tmp_path: Path) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text('<root BTCPP_format="4"><BehaviorTree ID="M"><Fly/></BehaviorTree></root>')
    with pytest.raises(ValueError, match="bad.xml:1: <Fly>: unknown node 'Fly'"):
        run(tmp_path / "out", tree=str(bad))
    assert not (tmp_path / "out").exists()


def test_bad_world_fails_before_anything_is_written(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nope_world"):
        run_mission(MissionConfig(world="nope_world", out=tmp_path / "out", progress=False))
    assert not (tmp_path / "out").exists()


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="robot=tank: expected one of sim, ros2 for robot.kind"):
        build({"robot": "tank"})
    with pytest.raises(ConfigError, match="mission.standoff_m 0.0: must be > 0"):
        build({"standoff_m": 0.0})


@pytest.mark.slow
def test_sim_mission_on_viaduct_2(tmp_path: Path) -> None:
    """The real stack end to end (simulator at the paper's 640x480, SLAM, oracle segmentation,
    mapper, navigator), bounded to 100 s of robot time: it maps a column, photographs a face
    and never touches anything."""
    cfg = MissionConfig(
        world="viaduct_2",
        out=tmp_path,
        segmentation=SegmentationParams(kind="oracle"),
        max_sim_time_s=100,
        progress=False,
    )
    s = run_mission(cfg)
    assert s.outcome in ("completed", "timeout")
    assert s.collisions == 0
    assert s.columns_mapped >= 1 and s.images >= 3
    # the SLAM's counters come along: nearly every frame of this easy drive tracked
    slam = s.slam
    assert slam["frames"] > 500 and slam["tracked"] >= 0.95 * slam["frames"]
    assert {"ba_runs", "loop_tries", "loops"} <= set(slam)
    for name in ("report.html", "map.json", "captures.jsonl", "ticks.jsonl", "slam_trajectory.txt"):
        assert (tmp_path / name).exists(), name


def test_summary_records_confusion_timings_and_trajectories(tmp_path: Path) -> None:
    s = run(tmp_path, max_sim_time_s=3)
    cm = s.segmentation["confusion"]
    frames = s.segmentation["frames"]
    assert frames == 30
    # fake camera 64x48, every 4th pixel: 16 x 12 = 192 column pixels per frame, all correct
    assert cm[4][4] == 192 * frames and sum(map(sum, cm)) == 192 * frames
    assert set(s.timing_ms) == {"segmentation_ms", "slam_ms"}
    ticks = [json.loads(x) for x in (tmp_path / "ticks.jsonl").read_text().splitlines()]
    assert all("pose" in t and "tick_ms" in t for t in ticks)


def test_tree_display_prints_the_tree_each_time_it_changes(tmp_path: Path, capsys) -> None:
    s = run(tmp_path, max_sim_time_s=300, tree_display=True)
    assert s.outcome == "completed"
    out = capsys.readouterr().out
    snapshots = out.count("--- t = ")
    # the tree changes state many times in a mission, but far fewer times than it is ticked
    assert 5 <= snapshots < s.sim_time_s / 0.1
    assert "Mission" in out


def test_no_live_view_logs_nothing(tmp_path: Path, capsys, monkeypatch) -> None:
    import executive.mission.runner as runner_mod

    calls: list[str] = []
    monkeypatch.setattr(runner_mod, "_log_viz", lambda *a, **k: calls.append("log"))
    s = run(tmp_path, max_sim_time_s=300)
    assert s.outcome == "completed" and calls == []


def test_a_box_that_moves_after_the_robot_arrived_is_followed_not_skipped(tmp_path: Path) -> None:
    """The parametric map refits a column (its goals jump 0.45 m) in the very tick the robot
    reaches the first face goal: AlignToFace refuses the far goal, and the tree must drive to
    the new goal and photograph the face there instead of skipping it."""
    cols = [FakeColumn(1, (3.0, 0.0), n_points=120)]

    class RefitOnArrival(FakeNavigator):
        moved = False

        def update(self, t, pose, vel, grid):
            status = super().update(t, pose, vel, grid)
            if status.state == "succeeded" and not self.moved:
                cols[0].center_xy = (3.0, 0.45)  # the refit lands as the robot arrives
                self.moved = True
            return status

    nav = RefitOnArrival()

    def wm_factory(cfg, r):
        wm = make_world(columns=cols, robot=r)
        wm.use(navigator=nav)
        wm.services.params.standoff_m = cfg.mission.standoff_m
        return wm

    cfg = build({"out": tmp_path, "progress": False, "segmenter": "oracle", "max_sim_time_s": 300})
    s = run_mission(
        cfg,
        robot_factory=lambda c: (FakeRobot(pose=Pose2D(0.0, 0.0, 0.0)), None),
        world_model_factory=wm_factory,
    )
    assert nav.moved
    assert s.faces_skipped == [] and s.faces_captured == 4
    caps = [json.loads(x) for x in (tmp_path / "captures.jsonl").read_text().splitlines()]
    first = [c for c in caps if c["face"] == 2]
    assert len(first) == 3 and all(abs(c["pose"][1] - 0.45) < 0.1 for c in first)


def test_summary_and_ticks_say_why_navigation_failed_and_faces_were_skipped(
    tmp_path: Path,
) -> None:
    """Column 2's face 3 (-y, goal (3, 2.5) facing +y) and every pose of its viewpoint region
    lie in an obstacle: the summary counts the failures by kind and gives the skipped face's
    reason, ticks.jsonl carries the code on the ticks it happened."""
    from behaviors.testing import FakeNavigator
    from navigation.errors import NavError

    def in_obstacle(g):
        inside = abs(g[0] - 3.0) < 0.4 and abs(g[1] - 2.6) < 0.4
        return NavError.GOAL_IN_COLLISION if inside else None

    factories = fake_factories()
    make_wm = factories["world_model_factory"]

    def wm_factory(cfg, r):
        wm = make_wm(cfg, r)
        wm.use(navigator=FakeNavigator(fail_when=in_obstacle, fail_after_s=0.0))
        return wm

    factories["world_model_factory"] = wm_factory
    cfg = build({"out": tmp_path, "progress": False, "segmenter": "oracle", "max_sim_time_s": 400})
    s = run_mission(cfg, **factories)
    assert s.outcome == "completed" and s.faces_captured == 7
    assert s.faces_skipped == [(2, 3)]
    assert s.faces_skipped_reasons == [{"column": 2, "face": 3, "reason": "goal_in_collision"}]
    kinds = s.nav_failures_by_kind
    assert set(kinds) == {"goal_in_collision"} and kinds["goal_in_collision"] == s.nav_failures
    ticks = [json.loads(x) for x in (tmp_path / "ticks.jsonl").read_text().splitlines()]
    coded = [t for t in ticks if "nav_error" in t]
    assert coded and {t["nav_error"] for t in coded} == {"goal_in_collision"}


def test_a_capture_record_carries_the_lift_position_on_a_robot_with_one() -> None:
    from executive.mission.runner import _camera_record
    from robots.spec import TurtleBot3Spec

    robot = FakeRobot(spec=TurtleBot3Spec.burger().with_tilt_head().with_lift())
    wm = make_world(robot=robot)
    robot.lift, robot.tilt = 0.75, 0.2
    rec = _camera_record(robot, wm, None)
    assert rec["lift_m"] == 0.75 and rec["tilt_rad"] == 0.2
    plain = FakeRobot()
    assert "lift_m" not in _camera_record(plain, make_world(robot=plain), None)


BOX_IN_THE_WAY = """\
name: box-in-the-way
seed: 0
bridge:
  deck: {x: 2.0, y: 0.0, length: 12.0, width: 8.0, soffit: 3.0}
  columns:
    - {id: P1, x: 3.0, y: 0.0, width: 1.0, depth: 1.0}
clutter:
  - {type: box, x: 1.2, y: 0.0, size: [0.2, 1.0, 0.8], label: nonbridge}
robot: {model: burger, x: 0.0, y: 0.0, yaw_deg: 0}
camera: {width: 64, height: 48, hfov_deg: 60, rate_hz: 10}
"""


def test_a_real_contact_is_an_event_in_the_summary_the_ticks_and_the_report(
    tmp_path: Path,
) -> None:
    """The simulated burger drives (the fake navigator, straight at column 1's -x face goal)
    into a box the fake map does not hold: the collision is recorded with its time, the box,
    the pose and command and the running leaf, on the tick line after it and in the report."""
    from sim.robot import OdometryNoise, SimParams, SimRobot
    from sim.world import parse_world

    world = parse_world(BOX_IN_THE_WAY, "box.yaml")
    options = SimParams(odometry=OdometryNoise.none(), sensor_realism=False)
    factories = fake_factories()
    factories["robot_factory"] = lambda cfg: (SimRobot(world, options=options), world)
    cfg = build({"out": tmp_path, "progress": False, "segmenter": "oracle", "max_sim_time_s": 15})
    s = run_mission(cfg, **factories)
    assert s.collisions is not None and s.collisions >= 1
    assert s.collision_events is not None and len(s.collision_events) == s.collisions
    ev = s.collision_events[0]
    assert ev["body"] == "clutter 0 (box, nonbridge)" and ev["leaf"] == "NavigateTo"
    # the box's -x face is at 1.1 m, the burger's footprint radius 0.10 m
    assert ev["pose_world"][0] == pytest.approx(1.0, abs=0.01)
    assert ev["contact_xy"][0] == pytest.approx(1.1, abs=1e-3)
    assert ev["cmd"][0] > 0.0 and ev["tracking"] == "OK" and 3.0 < ev["t"] < 15.0
    assert ev["grid_cost"] is None  # the fake costmap builds no grid
    ticks = [json.loads(x) for x in (tmp_path / "ticks.jsonl").read_text().splitlines()]
    hit = [t for t in ticks if "collisions" in t]
    assert hit and hit[0]["collisions"][0] == ev
    assert hit[0]["tick"] == ev["tick"] + 1 and ev["t"] <= hit[0]["t"] < ev["t"] + 0.1 + 1e-6
    page = (tmp_path / "report.html").read_text()
    assert "hit clutter 0 (box, nonbridge) while NavigateTo ran" in page
