"""ROS arguments and parameters: ``--ros-args`` reach rcl with one-line errors, dataclass fields
become node parameters (``-p`` and ``--params-file`` override them), and the driver's node takes
its topics, frames and camera mount from them. Each test makes a node in domain 76 or 77 and
waits for no other process."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from robots.ros2.params import coerce, field_docs, parameter_fields

pytestmark = pytest.mark.ros


@pytest.fixture(autouse=True)
def _localhost(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@dataclass(frozen=True)
class Demo:
    """A configuration with one field of each kind."""

    speed_mps: float = 0.2
    """Forward speed (m/s)."""
    laps: int = 2
    enabled: bool = True
    topic: str = "/a"
    labels: str | None = None
    """Optional topic; empty = none."""
    shape: tuple[int, int] = (1, 2)


def test_fields_docs_and_types() -> None:
    assert parameter_fields(Demo) == ["speed_mps", "laps", "enabled", "topic", "labels"]
    assert field_docs(Demo) == {
        "speed_mps": "Forward speed (m/s).",
        "labels": "Optional topic; empty = none.",
    }
    assert coerce("speed_mps", 1, float, False) == 1.0 and isinstance(
        coerce("speed_mps", 1, float, False), float
    )
    assert coerce("labels", "", str, True) is None
    with pytest.raises(ValueError, match="parameter laps: expected an integer, got 2.5"):
        coerce("laps", 2.5, int, False)
    with pytest.raises(ValueError, match="parameter enabled: expected a boolean, got 'yes'"):
        coerce("enabled", "yes", bool, False)
    with pytest.raises(ValueError, match="parameter laps: expected an integer, got True"):
        coerce("laps", True, int, False)


def _node(ros_args: list[str], domain: int = 76, name: str = "demo") -> Iterator[object]:
    import rclpy
    from rclpy.context import Context

    from robots.ros2.params import init_context

    context = Context()
    init_context(context, ros_args, domain)
    node = rclpy.create_node(name, context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        context.shutdown()


def test_declare_config_takes_overrides_from_p_and_a_params_file(tmp_path: Path) -> None:
    from robots.ros2.params import declare_config

    params = tmp_path / "p.yaml"
    params.write_text("demo:\n  ros__parameters:\n    laps: 5\n    prefix:\n      topic: /b\n")
    args = ["-p", "speed_mps:=1", "-p", "labels:=/l", "--params-file", str(params)]
    for node in _node(args):
        got = declare_config(node, Demo())
        assert got == Demo(speed_mps=1.0, laps=5, labels="/l")
        assert declare_config(node, Demo(), ["topic"], prefix="prefix.") == Demo(topic="/b")
        assert node.describe_parameter("speed_mps").description == "Forward speed (m/s)."
    for node in _node(["-p", "laps:=many"]):
        with pytest.raises(ValueError, match="parameter laps: expected an integer, got 'many'"):
            declare_config(node, Demo())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-r", "foo"], "--ros-args: Couldn't parse remap rule: '-r foo'."),
        (["--bogus"], "--ros-args: unknown ROS argument(s) --bogus"),
        (["-p", "x"], "--ros-args: Couldn't parse parameter override rule: '-p x'."),
    ],
)
def test_bad_ros_arguments_are_one_line(
    args: list[str], message: str, capfd: pytest.CaptureFixture[str]
) -> None:
    from rclpy.context import Context

    from robots.ros2.params import init_context

    with pytest.raises(ValueError) as info:
        init_context(Context(), args, 76)
    text = str(info.value)
    assert text.startswith(message) and "\n" not in text and "/project/" not in text, text
    assert capfd.readouterr().err == "", "rcl's own error lines are swallowed"


def test_driver_node_takes_topics_frames_mount_and_model_from_parameters() -> None:
    from robots.ros2.driver import Ros2Config, Ros2Robot

    args = [
        "-r", "/cmd_vel:=/robot/cmd_vel", "-r", "__ns:=/tb3",
        "-p", "base_frame:=base_link", "-p", "watchdog_timeout_s:=0.8",
        "-p", "camera_mount.z_m:=0.31", "-p", "camera_mount.pitch_rad:=-0.1",
        "-p", "model:=waffle_pi", "-p", "command_timeout_s:=0.0",
    ]  # fmt: skip
    robot = Ros2Robot(Ros2Config(domain_id=77, ros_args=tuple(args)))
    try:
        robot.connect()
        cfg = robot.config
        assert (cfg.base_frame, cfg.watchdog_timeout_s, cfg.command_timeout_s) == (
            "base_link",
            0.8,
            0.0,
        )
        assert robot.cmd_vel_topic == "/robot/cmd_vel", "remapped (absolute: no namespace)"
        assert robot.spec.model == "waffle_pi" and robot.spec.max_angular_radps == 1.82
        assert (robot.spec.camera.z_m, robot.spec.camera.x_m) == (0.31, 0.04)
        assert robot.T_base_cam[2, 3] == pytest.approx(0.31)
        assert robot.T_base_cam[2, 2] == pytest.approx(math.sin(-0.1)), "the axis looks down"
        # further settings (the mission's) come from the same node
        assert robot.declare_parameter("mission.standoff_m", 1.0, "stand-off") == 1.0
    finally:
        robot.close()


def test_driver_refuses_impossible_parameters_in_one_line() -> None:
    from robots.ros2.driver import Ros2Config, Ros2Robot

    for args, message in (
        (["-p", "watchdog_timeout_s:=-1.0"], "watchdog_timeout_s -1.0: must be > 0"),
        (["-p", "camera_mount_source:=urdf"], "camera_mount_source 'urdf': expected auto"),
        (["-p", "model:=tank"], "unknown TurtleBot3 model 'tank'"),
        (["-p", "twist_stamped:=1"], "parameter twist_stamped: expected a boolean, got 1"),
    ):
        robot = Ros2Robot(Ros2Config(domain_id=77, ros_args=tuple(args)))
        with pytest.raises(ValueError, match=message.replace("(", r"\(")):
            robot.connect()
        robot.close()
