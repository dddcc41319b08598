"""Map exports: the PLY of the map points (Open3D reads it, labels and column ids per point),
the Nav2 map_server PGM + YAML (the grid's cells round-trip through map_server's reading rule),
map.json against its JSON Schema, and the exports of a fake mission's run folder."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from behaviors.testing import FakeColumn, FakeCostmap, FakeRobot, ScriptedSlam, make_world
from executive.config import build
from executive.io import exports
from executive.mission.runner import run_mission
from mapping import ColumnMapper
from mapping.grid import FREE, OCCUPIED, UNKNOWN, GridParams, build_grid
from mapping.synthetic import SyntheticSurvey, TrueColumn
from robots.port import Pose2D

SCHEMA = Path(__file__).resolve().parents[3] / "docs" / "map.schema.json"
COLUMNS = [TrueColumn(2.0, -1.5, 1.0, 0.8, 0.2), TrueColumn(2.0, 1.5, 0.7, 0.7, -0.4)]


@pytest.fixture(scope="module")
def surveyed() -> tuple[SyntheticSurvey, ColumnMapper]:
    """A real ColumnMapper after a synthetic survey of two columns (90 % correct labels)."""
    t = np.linspace(0.0, 2 * np.pi, 160)
    survey = SyntheticSurvey(
        COLUMNS, np.column_stack([2.0 + 3.5 * np.cos(t), 4.0 * np.sin(t)]), n_background=3000
    )
    mapper = ColumnMapper()
    for i in range(len(survey.path_xy)):
        obs, labels, vp = survey.frame(i)
        mapper.update(obs, labels, survey.ids, survey.xyz, viewpoint_xy=vp)
    mapper.flush()
    assert len(mapper.columns()) == 2
    return survey, mapper


def test_ply_opens_in_open3d_with_a_label_and_column_per_point(
    surveyed: tuple[SyntheticSurvey, ColumnMapper], tmp_path: Path
) -> None:
    import open3d as o3d

    survey, mapper = surveyed
    wm = SimpleNamespace(
        services=SimpleNamespace(
            slam=SimpleNamespace(map_points=lambda: (survey.ids, survey.xyz)),
            mapper=mapper,
            dense=None,
        ),
        costmap=SimpleNamespace(grid=None),
    )
    assert exports.write_exports(tmp_path, wm) == ["map_points.ply"]
    path = tmp_path / "map_points.ply"
    cloud = o3d.io.read_point_cloud(str(path))
    assert len(cloud.points) == len(survey.xyz) == 4849
    np.testing.assert_array_equal(np.asarray(cloud.points), survey.xyz.astype(np.float32))
    t = o3d.t.io.read_point_cloud(str(path))  # the extra properties come through by name
    labels = t.point.label.numpy().ravel()
    inst = t.point.instance.numpy().ravel()
    xyz, labels2, inst2 = exports.read_ply(path)
    np.testing.assert_array_equal(labels, labels2)
    np.testing.assert_array_equal(inst, inst2)
    # the majority of 90 %-correct votes is the true label on nearly every seen point
    seen = labels > 0
    assert seen.mean() > 0.5
    assert (labels[seen] == survey.labels[seen]).mean() > 0.97
    # column points carry their column's id, the floor none
    col_ids = {c.id for c in mapper.columns()}
    on_column = survey.labels == 4
    assert set(np.unique(inst[inst >= 0])) == col_ids
    assert (inst[~on_column] == -1).all()
    for cid in col_ids:  # each id sits on one true column
        centre = xyz[inst == cid, :2].mean(axis=0)
        box = next(c for c in mapper.columns() if c.id == cid).box
        assert np.hypot(*(centre - box.center_xy)) < 0.5


def test_ply_of_mixed_ids_reads_the_slam_points_votes() -> None:
    """With depth voxels on, the mapper sees SLAM id i as 2 i: the PLY's labels are those."""
    from mapping.dense import mix_ids

    mapper = ColumnMapper()
    ids = np.array([0, 1, 2])
    for _ in range(3):
        mapper.update(mix_ids(ids, np.array([0])), np.array([4, 2, 0, 1]), [], np.zeros((0, 3)))
    labels, inst = exports.point_labels(ids, mapper, mixed_ids=True)
    np.testing.assert_array_equal(labels, [4, 2, 0])
    np.testing.assert_array_equal(inst, [-1, -1, -1])
    assert exports.point_labels(ids, mapper)[0].tolist() == [4, 1, 2]  # the unmixed reading


def test_ply_refuses_mismatched_arrays_and_foreign_files(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="3 points but 2 labels"):
        exports.ply_bytes(np.zeros((3, 3)), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="label ids"):
        exports.ply_bytes(np.zeros((1, 3)), np.array([9]), np.array([-1]))
    (tmp_path / "x.ply").write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
    with pytest.raises(ValueError, match="x.ply: not a binary little-endian PLY"):
        exports.read_ply(tmp_path / "x.ply")


def _grid():
    """A grid with all three cell values: a column box (occupied), floor points (free), unseen
    corners (unknown); 0.05 m cells, origin off the integers."""
    rng = np.random.default_rng(1)
    floor = np.column_stack([rng.uniform(-1.0, 1.0, (400, 2)), np.zeros(400)])
    wall = np.column_stack([np.full(50, 1.3), np.linspace(-0.5, 0.5, 50), np.full(50, 0.5)])
    pts = np.vstack([floor, wall])
    return build_grid(
        pts, [((0.3, 0.9), (0.4, 0.3), 0.3)], GridParams(), bounds=(-1.52, -1.37, 1.61, 1.48)
    )


def test_nav2_map_round_trips_the_grid_cells(tmp_path: Path) -> None:
    grid = _grid()
    values = set(np.unique(grid.occupancy).tolist())
    assert values == {UNKNOWN, FREE, OCCUPIED}
    yaml_path = exports.write_nav2_map(grid, tmp_path)
    text = yaml_path.read_text()
    assert "image: occupancy.pgm\nmode: trinary\n" in text
    assert "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n" in text
    occ, origin, res = exports.read_nav2_map(yaml_path)
    np.testing.assert_array_equal(occ, grid.occupancy)
    np.testing.assert_array_equal(origin, grid.origin_xy)
    assert res == grid.resolution_m == 0.05
    # the image's bottom-left pixel is cell (0, 0): a cell's world position survives the trip
    pgm = (tmp_path / "occupancy.pgm").read_bytes()
    h, w = grid.shape
    assert pgm.startswith(b"P5\n") and f"\n{w} {h}\n255\n".encode() in pgm
    i, j = np.argwhere(grid.occupancy == OCCUPIED)[0]
    assert pgm[-h * w :][(h - 1 - i) * w + j] == exports.PGM_OCCUPIED


def test_map_saver_grey_would_read_back_as_free_under_these_thresholds() -> None:
    """Why unknown is 128, not map_saver's 205: (255 - 205) / 255 < free_thresh 0.25."""
    assert (255 - 205) / 255 < exports.FREE_THRESH
    assert exports.FREE_THRESH < (255 - exports.PGM_UNKNOWN) / 255 < exports.OCCUPIED_THRESH


def test_map_json_validates_against_its_schema(
    surveyed: tuple[SyntheticSurvey, ColumnMapper],
) -> None:
    import jsonschema

    _, mapper = surveyed
    schema = json.loads(SCHEMA.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    mapper.mark_face_done(mapper.columns()[0].id, 2)
    doc = json.loads(json.dumps(mapper.to_json()))
    jsonschema.validate(doc, schema)
    assert doc["columns"][0]["faces_done"] == [2]
    bad = json.loads(json.dumps(doc))
    del bad["columns"][0]["yaw"]
    with pytest.raises(jsonschema.ValidationError, match="'yaw' is a required property"):
        jsonschema.validate(bad, schema)
    bad["columns"][0]["yaw"] = 0.0
    bad["columns"][0]["faces_done"] = [4]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


class _CloudSlam(ScriptedSlam):
    """The scripted SLAM with a fixed map of 300 points (a wall 2 m ahead and the floor)."""

    def __init__(self, robot) -> None:  # type: ignore[no-untyped-def]
        super().__init__(robot)
        rng = np.random.default_rng(2)
        wall = np.column_stack(
            [np.full(100, 2.0), rng.uniform(-1, 1, 100), rng.uniform(0.1, 1.5, 100)]
        )
        floor = np.column_stack([rng.uniform(-0.5, 1.8, (200, 2)), np.zeros(200)])
        self.xyz = np.vstack([wall, floor])

    def map_points(self) -> tuple[np.ndarray, np.ndarray]:
        return np.arange(len(self.xyz), dtype=np.int64), self.xyz


def _fake_mission(tmp_path: Path, fail: bool = False) -> tuple[dict, object]:
    made = {}

    def wm_factory(cfg, robot):  # type: ignore[no-untyped-def]
        wm = make_world(columns=[FakeColumn(1, (3.0, 0.0), n_points=120)], robot=robot)
        wm.use(slam=_CloudSlam(robot))
        wm.use(
            costmap=FakeCostmap(
                on_build=lambda map_xyz, **kw: build_grid(map_xyz, [], GridParams())
            )
        )
        wm.services.params.standoff_m = cfg.mission.standoff_m
        made["wm"] = wm
        return wm

    cfg = build({"out": tmp_path, "progress": False, "segmenter": "oracle", "max_sim_time_s": 2})
    s = run_mission(
        cfg,
        robot_factory=lambda c: (FakeRobot(pose=Pose2D(0.0, 0.0, 0.0)), None),
        world_model_factory=wm_factory,
    )
    return s, made["wm"]


def test_fake_mission_leaves_the_ply_and_the_nav2_map_in_its_folder(tmp_path: Path) -> None:
    import open3d as o3d

    s, wm = _fake_mission(tmp_path)
    assert s.exports == ["map_points.ply", "occupancy.pgm", "occupancy.yaml"]
    assert s.export_error is None and s.not_written is None
    cloud = o3d.io.read_point_cloud(str(tmp_path / "map_points.ply"))
    npy = np.load(tmp_path / "map_points.npy")
    assert len(cloud.points) == len(npy) == 300
    np.testing.assert_array_equal(np.asarray(cloud.points), npy)
    occ, origin, res = exports.read_nav2_map(tmp_path / "occupancy.yaml")
    np.testing.assert_array_equal(occ, wm.costmap.grid.occupancy)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(origin, wm.costmap.grid.origin_xy)  # type: ignore[attr-defined]


def test_an_export_failure_never_loses_the_run(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    def broken(out, wm):  # type: ignore[no-untyped-def]
        raise RuntimeError("exporter bug")

    monkeypatch.setattr(exports, "write_exports", broken)
    s, _ = _fake_mission(tmp_path)
    assert s.outcome == "timeout" and s.export_error == "RuntimeError: exporter bug"
    for name in ("summary.json", "map.json", "map_points.npy", "report.html"):
        assert (tmp_path / name).exists(), name
    assert not (tmp_path / "map_points.ply").exists()
