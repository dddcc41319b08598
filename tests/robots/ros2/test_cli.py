"""``bridge-inspect ros``: bad input is one line and exit code 2; no robot is a clear message."""

from __future__ import annotations

from pathlib import Path

import pytest

from executive.cli import main


@pytest.mark.parametrize(
    ("argv", "culprit"),
    [
        (["ros", "sim", "--domain-id", "300"], "ROS domain id 300 outside 0..232"),
        (["ros", "sim", "--rtf", "-1"], "--rtf -1.0: must be >= 0"),
        (["ros", "sim", "--resolution", "320"], "--resolution 320: expected WxH"),
        (["ros", "sim", "--world", "viaduct_2", "--faults", "dorp=1"], "'dorp': unknown fault"),
        (["ros", "sim", "--world", "no_such_world"], "no_such_world"),
        (["ros", "executive", "--watchdog", "0"], "--watchdog 0.0: must be > 0"),
        (["ros", "executive", "--model", "tank"], "unknown TurtleBot3 model 'tank'"),
    ],
)
def test_bad_arguments_name_the_culprit(
    argv: list[str], culprit: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and culprit in err[0], err


@pytest.mark.ros
@pytest.mark.parametrize(
    ("ros_args", "culprit"),
    [
        (["-r", "cmd_vel"], "--ros-args: Couldn't parse remap rule: '-r cmd_vel'"),
        (["-p", "mission.standoff_m:=-1.0"], "mission.standoff_m -1.0: must be > 0"),
        (["-p", "slam.compass:=3"], "ROS parameter slam.compass=3: expected bool"),
        (["-p", "watchdog_timeout_s:=0.0"], "watchdog_timeout_s 0.0: must be > 0"),
    ],
)
def test_bad_ros_arguments_and_parameters_name_the_culprit(
    ros_args: list[str],
    culprit: str,
    capfd: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    argv = ["ros", "executive", "--domain-id", "58", "--out", str(tmp_path / "run")]
    assert main([*argv, "--ros-args", *ros_args]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and culprit in err[0], err
    assert not (tmp_path / "run").exists(), "nothing is written for bad input"


@pytest.mark.ros
def test_executive_without_a_robot_says_which_topics_are_silent(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = tmp_path / "run"
    argv = ["ros", "executive", "--domain-id", "57", "--setup-timeout", "0.5", "--out", str(out)]
    assert main([*argv, "--quiet"]) == 2
    err = capfd.readouterr().err.strip().splitlines()  # the stop guard's output included
    assert len(err) == 1 and "no data on /camera/camera/color/camera_info" in err[0], err
    assert not out.exists(), "the robot is waited for before a run folder is made"


def test_ros_executive_tees_the_live_view_into_inspection_topics() -> None:
    from executive.commands.ros import inspection_outputs
    from executive.viz import MissionViz
    from robots.ros2.inspection import TeeViz

    calls: list[tuple[str, object]] = []

    class Sink:
        def log_tree(self, t: float, text: str, statuses: dict[str, str]) -> None:
            calls.append(("tree", statuses))

        def log_capture(self, t: float, rgb: object, meta: dict[str, object]) -> None:
            calls.append(("capture", meta))

    class Robot:
        inspection = Sink()

    with inspection_outputs(Robot()):
        viz = MissionViz.create("off")
        assert isinstance(viz, TeeViz)
        viz.log_tree(1.0, "root", {"root": "RUNNING"})
        viz.log_capture(1.0, None, {"column": 1})
        viz.log_nav(1.0, None, 0.0, 0.0)  # the sink has no log_nav: skipped, no error
    assert calls == [("tree", {"root": "RUNNING"}), ("capture", {"column": 1})]
    assert type(MissionViz.create("off")) is MissionViz, "restored after the mission"


def test_every_mission_key_is_declared_with_a_value_ros_can_hold() -> None:
    """``ros executive`` declares each configuration key as a node parameter; a parameter block
    held by value (``mapping.box.circle``) has no ROS type and is declared unset, not refused."""
    from executive import config as C
    from executive.commands.ros import mission_parameters

    declared: dict[str, object] = {}

    class Node:
        def declare_parameter(self, name: str, default: object, description: str = "") -> object:
            declared[name] = default
            return default

    cfg = C.MissionConfig()
    assert cfg.mapping.box.circle is not None
    assert mission_parameters(Node(), cfg) == []
    assert declared["mapping.box.circle"] is None
    ros_types = (bool, int, float, str, list, type(None))
    assert all(isinstance(v, ros_types) for v in declared.values()), {
        k: v for k, v in declared.items() if not isinstance(v, ros_types)
    }
    assert declared["slam.compass"] is True and declared["seed"] == cfg.seed
