"""Tests for executive.viz: the no-op mode, the tree display and a recording rerun's reader opens."""

from __future__ import annotations

import io
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

from core.camera import CameraIntrinsics, RgbdFrame
from executive.viz import MissionViz, TreeDisplay, VizParams, dwa_arc, pose_matrix
from executive.viz.world import world_truth_boxes
from robots.port import Pose2D
from robots.spec import TurtleBot3Spec


@dataclass(frozen=True)
class _Box:
    center_xy: tuple[float, float]
    size: tuple[float, float]
    yaw_rad: float
    z_min: float
    z_max: float


@dataclass(frozen=True)
class _Column:
    id: int
    box: _Box
    n_points: int
    faces_done: frozenset[int] = field(default_factory=frozenset)


@dataclass(frozen=True)
class _Goal:
    column_id: int
    face: int
    x: float
    y: float
    yaw: float
    valid: bool = True


@dataclass(frozen=True)
class _Col:
    id: str
    x: float
    y: float
    width: float
    depth: float
    yaw_rad: float
    height: float | None = None


@dataclass(frozen=True)
class _Deck:
    x: float
    y: float
    length: float
    width: float
    thickness: float
    soffit: float
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class _World:
    deck: _Deck
    columns: list[_Col]
    beams: list = field(default_factory=list)
    clutter: list = field(default_factory=list)


def _world() -> _World:
    return _World(
        deck=_Deck(9.0, 0.0, 24.0, 7.0, 0.8, 4.0),
        columns=[_Col("C1", 3.0, -2.5, 1.0, 1.0, 0.0), _Col("C2", 3.0, 2.5, 1.0, 2.0, 0.3)],
        clutter=[
            {
                "type": "cylinder",
                "x": 1.0,
                "y": -5.0,
                "radius": 0.1,
                "height": 3.0,
                "label": "nonstructural",
            }
        ],
    )


def test_off_mode_is_a_free_no_op():
    viz = MissionViz.create("off")
    assert type(viz) is MissionViz
    frame = RgbdFrame(
        0.0,
        np.zeros((4, 4, 3), np.uint8),
        np.zeros((4, 4), np.float32),
        CameraIntrinsics.from_hfov(4, 4, 1.0),
    )
    t0 = time.perf_counter()
    for i in range(10000):
        viz.log_frame(i * 0.1, frame, None)
        viz.log_pose(i * 0.1, Pose2D(0, 0, 0))
        viz.log_tree(i * 0.1, "x", {"root": "RUNNING"})
    assert time.perf_counter() - t0 < 0.5  # 30k calls: a few microseconds each at most
    viz.close()


def test_bad_mode_and_missing_path_are_value_errors():
    with pytest.raises(ValueError, match="mode"):
        MissionViz.create("live")
    with pytest.raises(ValueError, match="rrd_path"):
        MissionViz.create("rrd")


def test_tree_display_prints_only_on_change():
    out = io.StringIO()
    viz = MissionViz.create("off", tree_display=True, stream=out)
    assert isinstance(viz, TreeDisplay)
    viz.log_tree(0.0, "[-] Mission [*]", {})
    viz.log_tree(0.1, "[-] Mission [*]", {})
    viz.log_tree(0.2, "[-] Mission [✓]", {})
    text = out.getvalue()
    assert text.count("--- t =") == 2
    assert "t = 0.20 s" in text and "[✓]" in text


def test_dwa_arc_straight_and_turning():
    straight = dwa_arc(Pose2D(1.0, 2.0, math.pi / 2), 0.2, 0.0, 1.0, n=3)
    np.testing.assert_allclose(straight[-1], [1.0, 2.2], atol=1e-12)
    # quarter circle of radius v/w = 0.5 from the origin facing +x ends at (0.5, 0.5)
    arc = dwa_arc(Pose2D(0.0, 0.0, 0.0), 0.5, 1.0, math.pi / 2, n=5)
    np.testing.assert_allclose(arc[-1], [0.5, 0.5], atol=1e-12)


def test_pose_matrix_accepts_pose_list_and_matrix():
    T = pose_matrix([1.0, 2.0, math.pi / 2])
    np.testing.assert_allclose(T @ [1, 0, 0, 1], [1.0, 3.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_array_equal(pose_matrix(T), T)
    with pytest.raises(ValueError, match="map_to_world"):
        pose_matrix([1.0, 2.0])


def test_world_truth_boxes_from_world_fields():
    boxes = {b.name: b for b in world_truth_boxes(_world())}
    assert set(boxes) == {"deck", "C1", "C2", "clutter_0"}
    # columns default to the soffit height; deck sits on the soffit
    assert boxes["C1"].center == (3.0, -2.5, 2.0)
    assert boxes["C2"].half_size == (0.5, 1.0, 2.0)
    assert boxes["deck"].center[2] == pytest.approx(4.4)
    assert boxes["clutter_0"].label == 5 and boxes["clutter_0"].half_size == (0.1, 0.1, 1.5)


def _entity_paths(path) -> set[str]:
    from rerun.chunk import RrdReader

    return {chunk.entity_path for chunk in RrdReader(path).stream()}


def _component(path, entity: str, column: str) -> list[list[float]]:
    """Every value an entity logged for one component column, in logging order."""
    from rerun.chunk import RrdReader

    out: list[list[float]] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity:
            continue
        rb = chunk.to_record_batch()
        if column in rb.schema.names:
            for row in rb.column(rb.schema.names.index(column)).to_pylist():
                out += [list(v) for v in row or []]
    return out


def test_rrd_recording_opens_with_rerun_reader_and_has_entities(tmp_path):
    rrd = tmp_path / "mission.rrd"
    viz = MissionViz.create("rrd", rrd, params=VizParams(image_period_s=0.0))
    K = CameraIntrinsics.from_hfov(64, 48, math.radians(60))
    rng = np.random.default_rng(0)
    columns = [_Column(1, _Box((3.0, -2.5), (1.0, 1.0), 0.1, 0.0, 4.0), 120, frozenset({0}))]
    goals = [_Goal(1, f, 3.0 + math.cos(f * math.pi / 2), -2.5, 0.0) for f in range(4)]
    viz.log_world_truth(_world(), [0.5, 0.0, 0.1])
    for k in range(5):
        t = 0.1 * k
        frame = RgbdFrame(
            t,
            rng.integers(0, 255, (48, 64, 3), dtype=np.uint8),
            np.full((48, 64), 2.0, np.float32),
            K,
        )
        viz.log_frame(t, frame, np.full((48, 64), 4, np.uint8))
        viz.log_pose(t, Pose2D(0.1 * k, 0.0, 0.0))
        viz.log_map(t, rng.normal(size=(50, 3)), rng.integers(0, 9, 50), columns, goals)
        viz.log_nav(t, np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 1.0]]), 0.2, 0.1)
        viz.log_tree(t, f"[-] Mission [*] {k // 2}", {"Mission": "RUNNING", "Explore": "SUCCESS"})
    # the inspection camera on a 1.35 m mast, tilted 30 deg up, 1 m off C1's -x face
    T_cap = np.eye(4)
    T_cap[:3, :3] = TurtleBot3Spec.burger().camera.T_base_cam(math.radians(30))[:3, :3]
    T_cap[:3, 3] = (2.04, -2.5, 1.55)
    viz.set_cameras(TurtleBot3Spec.burger().with_mast(1.35).T_base_cam(), K)
    viz.log_capture(
        0.5,
        frame.rgb,
        {
            "column": 1,
            "face": 0,
            "image": "images/C01/f0_000.png",
            "pose": [2.0, -2.5, 0.0],
            "T_map_cam": T_cap.ravel().tolist(),
        },
    )
    viz.close()
    viz.close()  # idempotent
    cap = _component(rrd, "/map/captures/camera", "Transform3D:translation")
    np.testing.assert_allclose(cap[-1], [2.04, -2.5, 1.55], atol=1e-6)
    # the perception camera's frustum stays on the base (the mast carries the other one)
    robot_cam = _component(rrd, "/map/robot/camera", "Transform3D:translation")
    np.testing.assert_allclose(robot_cam[-1], [0.04, 0.0, 0.2], atol=1e-6)
    paths = _entity_paths(rrd)
    expected = {
        "/camera/rgb",
        "/camera/labels",
        "/depth",
        "/map/points",
        "/map/columns",
        "/map/goals",
        "/map/robot",
        "/map/robot/body",
        "/map/trail",
        "/map/path",
        "/map/dwa",
        "/map/captures",
        "/map/robot/camera",
        "/map/captures/camera",
        "/map/truth",
        "/map/truth/solids",
        "/tree",
        "/tree_status/Mission",
        "/tree_status/Explore",
        "/nav/v",
        "/nav/w",
        "/captures/image",
        "/captures/log",
    }
    assert expected <= paths, expected - paths
    from rerun.chunk import RrdReader

    store = RrdReader(rrd).store()
    assert "sim_time" in store.summary()


def test_rrd_images_are_throttled_on_the_robot_clock(tmp_path):
    rrd = tmp_path / "t.rrd"
    viz = MissionViz.create("rrd", rrd, params=VizParams(image_period_s=0.5, image_scale=0.5))
    K = CameraIntrinsics.from_hfov(64, 48, 1.0)
    frame = RgbdFrame(0.0, np.zeros((48, 64, 3), np.uint8), np.ones((48, 64), np.float32), K)
    for k in range(10):  # 0.0 .. 0.9 s at 10 Hz: logged at 0.0 and 0.5 only
        viz.log_frame(0.1 * k, frame, None)
    viz.close()
    from rerun.chunk import RrdReader

    rows = sum(c.num_rows for c in RrdReader(rrd).stream() if c.entity_path == "/camera/rgb")
    assert rows == 2
    assert "rerun" in sys.modules


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_serve_mode_starts_grpc_and_web_viewer_and_prints_address(capsys):
    import urllib.request

    grpc_port, web_port = _free_port(), _free_port()
    viz = MissionViz.create("serve", params=VizParams(grpc_port=grpc_port, web_port=web_port))
    viz.log_pose(0.0, Pose2D(0.0, 0.0, 0.0))
    assert viz.address is not None and f":{web_port}/?url=" in viz.address
    # the viewer is pointed at the gRPC relay the SDK started (rerun >= 0.47 names it /relay)
    assert f":{grpc_port}/relay" in viz.address
    assert "rerun viewer:" in capsys.readouterr().err
    with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=5) as resp:
        assert resp.status == 200
    viz.close()


def test_world_truth_boxes_from_a_shipped_world():
    world_mod = pytest.importorskip("sim.world")
    world = world_mod.load_world("viaduct_6")
    boxes = world_truth_boxes(world)
    names = [b.name for b in boxes]
    assert names.count("deck") == 1 and sum(n.startswith("beam") for n in names) == 3
    c1 = next(b for b in boxes if b.name == "C1")
    assert c1.center == (3.0, -2.5, 2.0) and c1.half_size == (0.5, 0.5, 2.0)


def test_unlabelled_map_points_are_coloured_by_height():
    from executive.viz.rerun import height_colors

    c = height_colors(np.array([0.0, 2.0, 4.0, 9.0]))
    assert c.tolist() == [[40, 80, 220], [145, 150, 130], [250, 220, 40], [250, 220, 40]]
