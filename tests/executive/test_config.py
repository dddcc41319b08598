"""The configuration tree (executive/config.py): typed parsing of --set and YAML, one-line errors,
config.yaml round trip, presets, the resume check, the key table."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from executive import config as C
from executive.config import ConfigError, MissionConfig


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and "__init__" not in text and "Traceback" not in text
    return text


# --- typed parsing ---------------------------------------------------------------------------
def test_compass_slam_false_really_turns_the_compass_off() -> None:
    """The old ``--set`` made ``bool('False')`` of it, which is True."""
    from behaviors.testing import FakeRobot
    from executive.mission.runner import make_world_model

    assert MissionConfig().slam.compass is True  # the mission's default
    cfg = C.build({"compass_slam": "False", "segmenter": "oracle"})
    assert cfg.slam.compass is False and cfg.slam.planar_prior is True
    wm = make_world_model(cfg, FakeRobot())
    assert wm.services.slam.params.compass is False
    assert C.parse_set(["slam.compass=no"]) == {"slam.compass": False}


def test_the_slam_takes_the_robots_rolling_shutter_unless_the_config_names_one() -> None:
    """The simulator's realistic sensor reads its rows out over 20 ms; a SLAM left at 0 would see
    every turning frame sheared."""
    from behaviors.testing import FakeRobot
    from executive.mission.runner import make_world_model, with_robot_camera

    class ShutterRobot(FakeRobot):
        camera_readout_s = 0.02

    assert FakeRobot().camera_readout_s == 0.0  # the port's default: a global shutter
    cfg = C.build({"segmenter": "oracle"})
    assert cfg.slam.rolling_shutter_s is None
    assert with_robot_camera(cfg, ShutterRobot()).slam.rolling_shutter_s == 0.02
    assert make_world_model(cfg, ShutterRobot()).services.slam.params.rolling_shutter_s == 0.02
    fixed = C.build({"segmenter": "oracle", "slam.rolling_shutter_s": "0"})
    assert with_robot_camera(fixed, ShutterRobot()).slam.rolling_shutter_s == 0.0
    assert C.parse_set(["slam.rolling_shutter_s=none"]) == {"slam.rolling_shutter_s": None}


@pytest.mark.parametrize(
    ("text", "value"),
    [("true", True), ("TRUE", True), ("yes", True), ("1", True)]
    + [("false", False), ("No", False), ("0", False)],
)
def test_booleans_accept_six_words(text: str, value: bool) -> None:
    assert C.parse_set([f"dense.enabled={text}"]) == {"dense.enabled": value}


@pytest.mark.parametrize("text", ["maybe", "2", "", "on", "t"])
def test_other_booleans_are_refused(text: str) -> None:
    with pytest.raises(ConfigError) as exc:
        C.parse_set([f"slam.compass={text}"])
    assert one_line(exc) == (
        f"--set slam.compass={text}: expected a boolean (true/false/yes/no/1/0)"
    )


def test_values_are_parsed_by_the_declared_type() -> None:
    got = C.parse_set(
        [
            "seed=7",
            "max_sim_time_s=900",
            "tree=lab_scale",
            "segmentation.model_path=models/x.onnx",
            "robot.width=320",
            "robot.faults=none",
            "robot.sim.ground_samples=2,3",
            "slam.reanchor_after_s=null",
            "mission.grid_memory_s=inf",
            "mapping.instances.method=dbscan",
        ]
    )
    assert got == {
        "seed": 7,
        "max_sim_time_s": 900.0,
        "tree": "lab_scale",
        "segmentation.model_path": Path("models/x.onnx"),
        "robot.width": 320,
        "robot.faults": None,
        "robot.sim.ground_samples": (2, 3),
        "slam.reanchor_after_s": None,
        "mission.grid_memory_s": math.inf,
        "mapping.instances.method": "dbscan",
    }
    assert type(got["max_sim_time_s"]) is float and type(got["seed"]) is int
    cfg = C.apply(MissionConfig(), got)
    assert cfg.robot.sim.ground_samples == (2, 3) and cfg.mapping.instances.method == "dbscan"


def test_old_flat_names_stand_for_their_keys() -> None:
    got = C.parse_set(["threads=1", "width=320", "segmenter=oracle", "planar_slam=false"])
    assert got == {
        "robot.sim.render_threads": 1,
        "segmentation.threads": 1,
        "robot.width": 320,
        "segmentation.kind": "oracle",
        "slam.planar_prior": False,
    }
    cfg = C.build({"robot": "ros2", "viz": "rrd", "rrd_path": "a.rrd", "dense_points": False})
    assert cfg.robot.kind == "ros2" and cfg.viz.mode == "rrd" and cfg.viz.rrd_path == Path("a.rrd")
    assert cfg.dense.enabled is False


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("nope=1", "--set nope: unknown key (bridge-inspect run --list-keys)"),
        ("slam.compas=true", "--set slam.compas: unknown key (did you mean slam.compass?)"),
        ("seed=1.5", "--set seed=1.5: expected an integer"),
        ("max_sim_time_s=abc", "--set max_sim_time_s=abc: expected a number"),
        ("grid.resolution_m=nan", "--set grid.resolution_m=nan: expected a finite number"),
        ("max_sim_time_s=inf", "--set max_sim_time_s=inf: expected a finite number"),
        ("robot.kind=tank", "--set robot.kind=tank: expected one of sim, ros2"),
        ("robot.sim.ground_samples=2", "--set robot.sim.ground_samples=2: expected 2 values"),
        ("slam=1", "--set slam: a section, not a key; name one of its keys (slam.n_features)"),
        ("out=x", "--set out: given by the command (--out), not a configuration"),
        ("compass_slam=maybe", "--set compass_slam=maybe: expected a boolean"),
        ("compass_slam", "--set 'compass_slam': expected KEY=VALUE"),
    ],
)
def test_bad_keys_and_values_are_one_line_naming_the_key(item: str, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        C.parse_set([item])
    assert one_line(exc).startswith(message)


def test_a_section_that_refuses_a_value_says_why_in_one_line() -> None:
    with pytest.raises(ConfigError) as exc:
        C.apply(MissionConfig(), C.parse_set(["grid.resolution_m=0"]))
    assert one_line(exc) == "--set: grid: GridParams.resolution_m must be > 0, got 0.0"
    with pytest.raises(ConfigError) as exc:
        C.apply(MissionConfig(), C.parse_set(["robot.height=0"]))
    assert one_line(exc) == "--set: robot.height 0: must be 32 to 4096 pixels"
    with pytest.raises(ConfigError, match="viz.mode rrd needs viz.rrd_path"):
        C.apply(MissionConfig(), C.parse_set(["viz.mode=rrd"]))
    # keys of one section are set together: the order of the two does not matter
    both = C.parse_set(["viz.mode=rrd", "viz.rrd_path=m.rrd"])
    assert C.apply(MissionConfig(), both).viz.mode == "rrd"


def test_python_values_must_be_of_the_type() -> None:
    with pytest.raises(ConfigError, match="^MissionConfig seed=true: expected int$"):
        C.build({"seed": True})
    with pytest.raises(ConfigError, match="max_sim_time_s=nan: expected a finite number"):
        C.build({"max_sim_time_s": float("nan")})
    with pytest.raises(ConfigError, match=r"robot.sim.ground_samples=\[1\]: expected tuple"):
        C.build({"robot.sim.ground_samples": [1]})
    assert C.build({"max_sim_time_s": 5}).max_sim_time_s == 5.0


# --- files -----------------------------------------------------------------------------------
def test_config_yaml_round_trip(tmp_path: Path) -> None:
    cfg = C.apply(
        MissionConfig(),
        C.parse_set(
            [
                "world=viaduct_2",
                "slam.compass=false",
                "robot.width=320",
                "robot.height=240",
                "robot.sim.ground_samples=1,1",
                "mission.grid_memory_s=inf",
                "segmentation.model_path=m.onnx",
                "navigation.dwa.v_samples=9",
            ]
        ),
    )
    text = C.dump_yaml(cfg, "abc123")
    data = yaml.safe_load(text)
    assert data["commit"] == "abc123"
    # every section, defaults included
    assert set(data) >= {"tree", "world", "seed", "mission", "slam", "segmentation", "mapping"}
    assert set(data) >= {"dense", "grid", "navigation", "robot", "viz"}
    assert "out" not in data and "resume" not in data
    assert data["slam"]["n_features"] == 1000 and data["mapping"]["votes"]
    (tmp_path / "config.yaml").write_text(text)
    back = C.apply(MissionConfig(), C.load_file(tmp_path / "config.yaml"))
    assert back == cfg
    assert back.robot.sim.ground_samples == (1, 1) and back.mission.grid_memory_s == math.inf


def test_write_config_is_atomic_and_read_back(tmp_path: Path) -> None:
    cfg = C.build({"world": "viaduct_2", "width": 320, "height": 240})
    path = C.write_config(tmp_path, cfg)
    assert path == tmp_path / "config.yaml"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]  # no temporary left
    assert C.read_run_config(tmp_path) == cfg


def test_yaml_file_errors_name_the_file_and_key(tmp_path: Path) -> None:
    f = tmp_path / "c.yaml"
    f.write_text("slam:\n  compass: maybe\n")
    with pytest.raises(ConfigError) as exc:
        C.load_file(f)
    assert one_line(exc).startswith(f"{f} slam.compass=maybe: expected a boolean")
    f.write_text("slam:\n  compas: true\n")
    with pytest.raises(ConfigError, match=r"c.yaml slam.compas: unknown key"):
        C.load_file(f)
    f.write_text("slam: true\n")
    with pytest.raises(ConfigError, match="slam is a section: expected a mapping"):
        C.load_file(f)
    f.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="expected a mapping of sections and keys"):
        C.load_file(f)
    f.write_text("slam: {compass: [}\n")
    with pytest.raises(ConfigError, match=r"c.yaml:1: "):
        C.load_file(f)
    f.write_text("slam:\n  compass: false\n")  # a partial file is fine
    assert C.load_file(f) == {"slam.compass": False}


def test_a_folder_without_config_yaml_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as exc:
        C.read_run_config(tmp_path)
    assert "no config.yaml" in one_line(exc)
    with pytest.raises(FileNotFoundError, match="no such mission folder"):
        C.read_run_config(tmp_path / "nope")


# --- presets, resume, docs -------------------------------------------------------------------
def test_presets() -> None:
    quick = C.build(C.PRESETS["quick"])
    assert (quick.robot.width, quick.robot.height) == (320, 240)
    lab = C.build(C.PRESETS["lab"])
    assert lab.tree == "lab_scale" and lab.robot.model == "waffle_pi"
    assert lab.mission.standoff_m == 0.35
    # the lab tree's ports say the same stand-off
    tree = (Path(__file__).resolve().parents[2] / "trees" / "lab_scale.xml").read_text()
    assert 'standoff_m="0.35"' in tree


def test_resume_refuses_what_contradicts_the_saved_configuration(tmp_path: Path) -> None:
    saved = C.build({"world": "viaduct_2", "width": 320, "height": 240})
    C.check_resume(saved, [("world", "viaduct_2", "--world viaduct_2")], tmp_path)  # a repeat
    C.check_resume(saved, [("max_sim_time_s", 5000.0, "--max-sim-time 5000")], tmp_path)
    C.check_resume(saved, [("viz.mode", "serve", "--viz")], tmp_path)
    with pytest.raises(ConfigError) as exc:
        C.check_resume(saved, [("world", "viaduct_6", "--world viaduct_6")], tmp_path)
    assert one_line(exc).startswith(
        f"--world viaduct_6: world=viaduct_6 contradicts {tmp_path / 'config.yaml'} "
        "(world=viaduct_2)"
    )
    with pytest.raises(ConfigError, match="slam.compass=false contradicts"):
        C.check_resume(saved, [("slam.compass", False, "--set slam.compass=false")], tmp_path)


def test_every_key_is_described_with_type_default_and_doc() -> None:
    rows = {key: (tp, default, doc) for key, tp, default, doc in C.describe()}
    assert set(rows) == set(C.all_keys()) and len(rows) > 200
    assert rows["slam.compass"][:2] == ("bool", "true")  # the mission's default, not SlamParams'
    assert rows["robot.kind"][0] == "sim | ros2" and rows["robot.width"][0] == "int | none"
    assert "Yaw-rate cap" in rows["navigation.max_w_radps"][2]
    assert rows["grid.resolution_m"] == ("float", "0.05", "Cell side.")
    table = C.markdown_table()
    assert "### `slam` (SlamParams)" in table and "| `slam.compass` | bool | `true` |" in table
    # every field is a key of the tree; the sections are all there
    names = {f.name for f in dataclasses.fields(MissionConfig)} - set(C.RUNTIME_KEYS)
    assert {k.split(".")[0] for k in rows} == names


def test_a_parameter_block_held_by_value_reads_back_from_yaml(tmp_path: Path) -> None:
    """``mapping.box.circle`` is a ``CircleParams | None`` field, not a section: config.yaml
    writes it as a mapping, which must read back as the block (or none)."""
    cfg = C.build({"world": "viaduct_2"})
    assert cfg.mapping.box.circle is not None
    (tmp_path / "a.yaml").write_text("mapping:\n  box:\n    circle:\n      ransac_tries: 32\n")
    back = C.apply(MissionConfig(), C.load_file(tmp_path / "a.yaml"))
    assert back.mapping.box.circle is not None and back.mapping.box.circle.ransac_tries == 32
    assert back.mapping.box.circle.max_rms_m == cfg.mapping.box.circle.max_rms_m  # defaults kept
    off = C.apply(cfg, C.parse_set(["mapping.box.circle=none"]))
    assert off.mapping.box.circle is None
    C.write_config(tmp_path, off)
    assert C.read_run_config(tmp_path).mapping.box.circle is None
    (tmp_path / "b.yaml").write_text("mapping:\n  box:\n    circle:\n      ransac_trys: 32\n")
    with pytest.raises(C.ConfigError, match=r"mapping\.box\.circle\.ransac_trys: no such key"):
        C.load_file(tmp_path / "b.yaml")
