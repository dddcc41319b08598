"""Record and replay: ``RecordingRobot`` writes a rosbag2 MCAP file on the robot's topics, the
mission sees what was recorded, ``BagReader`` gives the frames and odometry back (also from a
bag laid out as ``ros2 bag record`` makes it), bad ``--bag`` paths fail before a mission, and
(slow) a viaduct_2 run's bag replays into the live run's SLAM trajectory bit for bit."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from behaviors.testing import FakeColumn, FakeRobot, make_world
from executive.config import build
from executive.mission import bag as B
from executive.mission.runner import run_mission
from robots.port import Odometry, Pose2D

ROBOT_TOPICS = {
    B.COLOR_TOPIC: "sensor_msgs/msg/Image",
    B.DEPTH_TOPIC: "sensor_msgs/msg/Image",
    B.CAMERA_INFO_TOPIC: "sensor_msgs/msg/CameraInfo",
    B.ODOM_TOPIC: "nav_msgs/msg/Odometry",
    B.CMD_VEL_TOPIC: "geometry_msgs/msg/TwistStamped",
}


def _record(path: Path, ticks: int = 5) -> tuple[list, list, FakeRobot]:
    """A FakeRobot (64x48, depth 0.9613 m) recorded for ``ticks`` ticks: the frames and
    odometry the wrapper handed out."""
    robot = FakeRobot(size=(64, 48), wall_depth_m=0.9613)
    timeline = [SimpleNamespace(t=0.05, kind="map", text="column 1 found")]
    rec = B.RecordingRobot(robot, B.BagWriter(path), lambda: timeline, "seed: 3\n")
    rec.setup()
    frames, odoms = [], []
    for _ in range(ticks):
        odoms.append(rec.get_odometry())
        rec.get_odometry()  # a second read in the tick is not a second message
        frames.append(rec.get_frame())
        rec.drive(0.1, 0.2)
        rec.step(0.1)
    rec.close()
    return frames, odoms, robot


def test_recording_robot_writes_the_robot_topics_and_reads_back_what_the_mission_saw(
    tmp_path: Path,
) -> None:
    path = tmp_path / "run.mcap"
    frames, odoms, robot = _record(path)
    assert path.is_file() and sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"]
    assert path.read_bytes()[:8] == b"\x89MCAP0\r\n" and path.read_bytes()[-8:] == b"\x89MCAP0\r\n"
    # the mission got depth in whole millimetres, as a RealSense gives it
    assert np.all(frames[0].depth_m == np.float32(0.961))
    with B.BagReader(path) as bag:
        topics = bag.topics()
        for topic, typ in ROBOT_TOPICS.items():
            assert topics[topic][0] == typ
        assert {t: n for t, (_, n) in topics.items()} == {
            B.CONFIG_TOPIC: 1,
            B.TF_STATIC_TOPIC: 1,
            B.ODOM_TOPIC: 5,
            B.CAMERA_INFO_TOPIC: 5,
            B.COLOR_TOPIC: 5,
            B.DEPTH_TOPIC: 5,
            B.LABELS_TOPIC: 5,
            B.CMD_VEL_TOPIC: 5,
            B.EVENTS_TOPIC: 1,
        }
        assert bag.config_yaml() == "seed: 3\n"
        assert bag.events() == [{"t": 0.05, "kind": "map", "text": "column 1 found"}]
        np.testing.assert_allclose(bag.T_base_cam(), robot.T_base_cam, atol=1e-15)
        got = list(bag.frames())
        cmds = [
            (m.twist.linear.x, m.twist.angular.z) for _, _, m in bag.messages([B.CMD_VEL_TOPIC])
        ]
    assert cmds == [(0.1, 0.2)] * 5
    assert len(got) == 5
    for item, frame, odom in zip(got, frames, odoms, strict=True):
        assert item.frame.t == frame.t and item.frame.intrinsics == frame.intrinsics
        np.testing.assert_array_equal(item.frame.rgb, frame.rgb)
        np.testing.assert_array_equal(item.frame.depth_m, frame.depth_m)
        np.testing.assert_array_equal(item.frame.gt_labels, frame.gt_labels)
        assert item.odom == odom  # the odometry read just before the frame, bit for bit


def test_an_interrupted_recording_never_leaves_a_truncated_file_under_the_name(
    tmp_path: Path,
) -> None:
    path = tmp_path / "run.mcap"
    rec = B.RecordingRobot(FakeRobot(size=(64, 48)), B.BagWriter(path))
    rec.setup()
    rec.get_frame()
    assert not path.exists()  # until close, the data sits in a temporary folder beside it
    (tmp,) = tmp_path.iterdir()
    assert tmp.name.startswith(".run.mcap.tmp") and (tmp / f"{tmp.name}.mcap").is_file()

    class Broken(FakeRobot):
        def close(self) -> None:
            raise RuntimeError("driver hung")

    path2 = tmp_path / "run2.mcap"
    rec2 = B.RecordingRobot(Broken(size=(64, 48)), B.BagWriter(path2))
    rec2.setup()
    with pytest.raises(RuntimeError, match="driver hung"):
        rec2.close()
    with B.BagReader(path2) as bag:  # finished all the same
        assert bag.topics()[B.TF_STATIC_TOPIC][1] == 1


def test_bad_bag_paths_are_refused_in_one_line(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from executive.cli import main

    (tmp_path / "old.mcap").write_bytes(b"x")
    cases = {
        "run.bag": "expected a file name ending in .mcap",
        "old.mcap": "exists already; recordings are never overwritten",
        "nope/run.mcap": "no such folder",
    }
    for name, why in cases.items():
        with pytest.raises(B.BagError, match=why):
            B.check_bag_path(tmp_path / name)
        out = tmp_path / f"out-{len(name)}"
        rc = main(["run", "--bag", str(tmp_path / name), "--out", str(out), "--quiet"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and why in err[0]
        assert not out.exists()  # refused before anything was written
    with pytest.raises(FileNotFoundError, match="no such bag"):
        B.BagReader(tmp_path / "missing.mcap")
    with pytest.raises(B.BagError, match="not a rosbag2 recording"):
        B.BagReader(tmp_path)


def test_a_fake_mission_records_frames_commands_and_events(tmp_path: Path) -> None:
    made = {}

    def wm_factory(cfg, robot):  # type: ignore[no-untyped-def]
        wm = make_world(columns=[FakeColumn(1, (3.0, 0.0), n_points=120)], robot=robot)
        wm.services.params.standoff_m = cfg.mission.standoff_m
        made["wm"] = wm
        return wm

    path = tmp_path / "mission.mcap"
    cfg = build({"out": tmp_path / "run", "progress": False, "max_sim_time_s": 200, "bag": path})
    s = run_mission(
        cfg,
        robot_factory=lambda c: (FakeRobot(pose=Pose2D(0.0, 0.0, 0.0)), None),
        world_model_factory=wm_factory,
    )
    assert s.outcome == "completed" and s.images == 12
    wm = made["wm"]
    with B.BagReader(path) as bag:
        n = {t: c for t, (_, c) in bag.topics().items()}
        events = bag.events()
        config = B.recorded_config(bag)
        first = next(bag.frames())
    # a frame every tick (917 in 91.6 s), each read once; odometry read again where it moved
    assert n[B.COLOR_TOPIC] == n[B.DEPTH_TOPIC] == s.segmentation["frames"] == s.ticks == 917
    assert n[B.CMD_VEL_TOPIC] > 917 and n[B.ODOM_TOPIC] >= 917
    assert [e["text"] for e in events] == [e.text for e in wm.log.timeline]
    assert any(e["kind"] == "capture" for e in events)
    assert config is not None and config.max_sim_time_s == 200 and config.bag is None
    assert first.odom is not None and first.odom.pose == Pose2D(0.0, 0.0, 0.0)


def test_a_bag_recorded_by_ros2_bag_record_reads_as_frames(tmp_path: Path) -> None:
    """A rosbag2 folder as ``ros2 bag record`` leaves it: colour (bgr8) and depth arrive as
    separate messages, odometry at its own rate, the mount as a chain on /tf_static."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = B._typestore()
    K = FakeRobot(size=(32, 24)).intrinsics
    rgb = np.random.default_rng(0).integers(0, 255, (24, 32, 3), dtype=np.uint8)
    depth = np.full((24, 32), 1234, dtype="<u2")
    T_link = np.eye(4)
    T_link[:3, 3] = [0.05, 0.0, 0.1]
    T_opt = np.array([[0, 0, 1, 0.01], [-1, 0, 0, 0.0], [0, -1, 0, 0.0], [0, 0, 0, 1.0]])
    chain = B.tf_static_msg(0.0, T_link, "camera_link").transforms
    tail = B.tf_static_msg(0.0, T_opt, B.CAMERA_FRAME).transforms[0]
    tail.header.frame_id = "camera_link"
    folder = tmp_path / "rosbag2_2026_12_21"
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {
            topic: w.add_connection(topic, typ, typestore=ts)
            for topic, typ in [*ROBOT_TOPICS.items(), (B.TF_STATIC_TOPIC, B.TF_MESSAGE)]
        }

        def put(topic: str, t: float, msg) -> None:  # type: ignore[no-untyped-def]
            w.write(conns[topic], int(t * 1e9), ts.serialize_cdr(msg, msg.__msgtype__))

        put(B.TF_STATIC_TOPIC, 0.0, ts.types[B.TF_MESSAGE](transforms=[chain[0], tail]))
        for k in range(3):
            t = 1.0 + k / 15
            put(B.ODOM_TOPIC, t - 0.01, B.odometry_msg(Odometry(t - 0.01, Pose2D(k, 0, 0), 0, 0)))
            put(B.CAMERA_INFO_TOPIC, t + 0.002, B.camera_info_msg(t, K))
            put(B.COLOR_TOPIC, t + 0.003, B.image_msg(t, rgb[:, :, ::-1], "bgr8"))
            put(B.DEPTH_TOPIC, t + 0.004, B.image_msg(t, depth, "16UC1"))
    assert B.is_bag(folder)
    with B.BagReader(folder) as bag:
        np.testing.assert_allclose(bag.T_base_cam(), T_link @ T_opt, atol=1e-12)
        got = list(bag.frames())
        assert bag.config_yaml() is None
    assert [g.odom.pose.x for g in got if g.odom is not None] == [0.0, 1.0, 2.0]
    np.testing.assert_array_equal(got[0].frame.rgb, rgb)
    assert np.all(got[0].frame.depth_m == np.float32(1.234)) and got[0].frame.gt_labels is None
    assert got[2].frame.t == pytest.approx(1.0 + 2 / 15, abs=1e-9)


class _RoomRobot(FakeRobot):
    """The FakeRobot driving through the ray-cast SLAM test room at 160x120."""

    def __init__(self) -> None:
        super().__init__(pose=Pose2D(-1.0, -0.5, 0.2), size=(160, 120))

    def get_frame(self):  # type: ignore[no-untyped-def]
        from perception.slam.testing import render

        return render(self.true_pose.T() @ self.T_base_cam, self.intrinsics, self.t)


def test_slam_on_a_bag_is_the_slam_on_the_frames_directly(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``bridge-inspect slam FILE.mcap``: the SLAM (inline BA: deterministic) over the bag's
    frames with their odometry gives the trajectory of the same SLAM fed the frames and
    odometry the recording robot handed out."""
    from executive.cli import main
    from executive.io.tum import read_trajectory
    from perception.slam import Slam, SlamParams

    path = tmp_path / "room.mcap"
    rec = B.RecordingRobot(_RoomRobot(), B.BagWriter(path))
    rec.setup()
    seen = []
    for _ in range(24):
        odom = rec.get_odometry()
        seen.append((rec.get_frame(), odom))
        rec.drive(0.2, 0.3)
        rec.step(0.1)
    rec.close()
    slam = Slam(seen[0][0].intrinsics, SlamParams(ba_async=False), T_base_cam=rec.T_base_cam)
    for frame, odom in seen:
        slam.track(frame, odom.pose)
    want_t, want_T = slam.trajectory()
    slam.close()
    assert len(want_t) == 24
    out = tmp_path / "traj.txt"
    assert main(["slam", str(path), "--out", str(out), "--stats", str(tmp_path / "s.json")]) == 0
    assert "tracked 24/24 frames" in capsys.readouterr().out
    got_t, got_T = read_trajectory(out)
    np.testing.assert_allclose(got_t, want_t, atol=1e-6)
    np.testing.assert_allclose(got_T, want_T, atol=2e-6)  # the file's printed digits
    with B.BagReader(path) as bag:
        t, T, stats = B.run_slam(bag, SlamParams(ba_async=False))
    np.testing.assert_array_equal(t, want_t)
    np.testing.assert_array_equal(T, want_T)
    assert json.loads((tmp_path / "s.json").read_text())["tracked"] == stats["tracked"] == 24
    assert np.linalg.norm(T[-1][:3, 3] - T[0][:3, 3]) > 0.4  # it did move: 24 x 0.02 m


@pytest.mark.slow
def test_a_viaduct_2_bag_replays_into_the_live_slam_trajectory(tmp_path: Path) -> None:
    """5 s of robot time on viaduct_2 at 320x240 (inline BA: deterministic SLAM): the SLAM on
    the recorded bag, and the replay command's perception, give the live run's trajectory."""
    import jsonschema

    from executive.commands.replay import bag_config, replay_bag
    from executive.io.exports import read_ply
    from executive.mission.runner import make_world_model

    made = {}

    def wm_factory(cfg, robot):  # type: ignore[no-untyped-def]
        made["wm"] = make_world_model(cfg, robot)
        return made["wm"]

    path = tmp_path / "v2.mcap"
    cfg = build(
        {
            "world": "viaduct_2",
            "out": tmp_path / "run",
            "progress": False,
            "segmenter": "oracle",
            "width": 320,
            "height": 240,
            "max_sim_time_s": 5,
            "slam.ba_async": False,
            "bag": path,
        }
    )
    s = run_mission(cfg, world_model_factory=wm_factory)
    live_t, live_T = made["wm"].services.slam.trajectory()
    assert s.slam["frames"] == len(live_t) == 50 and s.slam["tracked"] == 50
    with B.BagReader(path) as bag:
        counts = {t: n for t, (_, n) in bag.topics().items()}
        recorded = B.recorded_config(bag)
        t, T, stats = B.run_slam(bag, recorded.slam)
        replay_cfg = bag_config(bag, [], out=tmp_path / "replay")
    for topic in (B.COLOR_TOPIC, B.DEPTH_TOPIC, B.CAMERA_INFO_TOPIC, B.LABELS_TOPIC):
        assert counts[topic] == 50
    assert counts[B.ODOM_TOPIC] == 50 and counts[B.CMD_VEL_TOPIC] >= 50
    assert recorded.world == "viaduct_2" and recorded.slam.ba_async is False
    np.testing.assert_array_equal(t, live_t)
    np.testing.assert_array_equal(T, live_T)  # bit for bit
    assert stats["tracked"] == 50
    counts2 = replay_bag(path, replay_cfg)
    assert counts2["frames"] == 50
    from executive.io.tum import read_trajectory

    rt, rT = read_trajectory(tmp_path / "replay" / "slam_trajectory.txt")
    ft, fT = read_trajectory(tmp_path / "run" / "slam_trajectory.txt")
    np.testing.assert_array_equal(rt, ft)
    np.testing.assert_array_equal(rT, fT)  # the same file, to its printed digits
    # the run folder's exports: the PLY holds map_points.npy, map.json follows its schema
    xyz, _, _ = read_ply(tmp_path / "run" / "map_points.ply")
    np.testing.assert_array_equal(xyz, np.load(tmp_path / "run" / "map_points.npy"))
    schema = json.loads((Path(__file__).parents[3] / "docs" / "map.schema.json").read_text())
    jsonschema.validate(json.loads((tmp_path / "run" / "map.json").read_text()), schema)
    assert dataclasses.asdict(replay_cfg.slam) == dataclasses.asdict(recorded.slam)
