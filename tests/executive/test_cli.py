"""The command line's contract: help works, bad input is one line and exit code 2."""

import subprocess
import sys

import pytest

from executive.cli import build_parser, main


def test_help_lists_commands(capsys):
    parser = build_parser()
    text = parser.format_help()
    assert "bridge-inspect" in text


def test_value_error_becomes_one_line_exit_2(capsys, monkeypatch):
    import argparse

    def boom(args: argparse.Namespace) -> int:
        raise ValueError("worlds/bad.yaml:3: key 'colums': unknown key")

    parser = build_parser()
    monkeypatch.setattr("executive.cli.build_parser", lambda: _with_command(parser, boom))
    rc = main(["boom"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err == ["bridge-inspect: error: worlds/bad.yaml:3: key 'colums': unknown key"]


def _with_command(parser, func):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            action.add_parser("boom").set_defaults(func=func)
            return parser
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("boom").set_defaults(func=func)
    return parser


def test_module_entry_point_runs():
    out = subprocess.run(
        [sys.executable, "-m", "executive.cli", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0
    assert "usage: bridge-inspect" in out.stdout


# --- run: configuration, --resolution, --resume -----------------------------------------------
def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_run_refuses_bad_resolutions_in_one_line(capsys, tmp_path):
    for text in ("0x0", "-320x240", "320x0", "320", "99999x240", "axb"):
        assert main(["run", f"--resolution={text}", "--out", str(tmp_path / "o")]) == 2
        assert _error_line(capsys).startswith(f"bridge-inspect: error: --resolution {text}: ")
    assert not (tmp_path / "o").exists()


def test_run_set_is_typed_and_refuses_bad_values_in_one_line(capsys, tmp_path):
    out = tmp_path / "o"
    assert main(["run", "--set", "compass_slam=maybe", "--out", str(out)]) == 2
    assert _error_line(capsys) == (
        "bridge-inspect: error: --set compass_slam=maybe: expected a boolean "
        "(true/false/yes/no/1/0) for slam.compass"
    )
    assert main(["run", "--set", "no_such=1", "--out", str(out)]) == 2
    assert "no_such: unknown key" in _error_line(capsys)
    assert main(["run", "--standoff", "nan", "--out", str(out)]) == 2
    assert _error_line(capsys).endswith(
        "--standoff nan: expected a finite number (mission.standoff_m)"
    )
    assert not out.exists()


def test_run_print_config_shows_the_resolved_keys(capsys, tmp_path):
    import yaml

    cfg = tmp_path / "c.yaml"
    cfg.write_text("world: viaduct_2\nslam:\n  planar_prior: false\n")
    argv = ["run", "--config", str(cfg), "--preset", "quick", "--set", "compass_slam=False"]
    assert main([*argv, "--seed", "4", "--print-config"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert data["world"] == "viaduct_2" and data["seed"] == 4
    assert data["slam"]["compass"] is False and data["slam"]["planar_prior"] is False
    assert (data["robot"]["width"], data["robot"]["height"]) == (320, 240)
    # --set wins over the shorthand flags, which win over --config and --preset
    argv = ["run", "--config", str(cfg), "--world", "viaduct_6", "--set", "world=skewed_6"]
    assert main([*argv, "--print-config"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["world"] == "skewed_6"


def test_resume_without_config_yaml_is_one_line(capsys, tmp_path):
    (tmp_path / "captures.jsonl").write_text("")
    assert main(["run", "--resume", str(tmp_path)]) == 2
    assert "no config.yaml" in _error_line(capsys)


def test_resume_continues_with_the_run_folders_configuration(capsys, tmp_path, monkeypatch):
    """A viaduct_2 run at 320x240, resumed without repeating its flags, continues on viaduct_2
    at 320x240 (the runner's defaults are viaduct_6 at 640x480); a flag that contradicts the
    folder's config.yaml is refused before anything runs."""
    import yaml

    import executive.mission.runner as runner

    made = []
    real = runner.make_robot

    def recording(cfg):
        robot, world = real(cfg)
        made.append((world.name, robot.intrinsics.width, robot.intrinsics.height, cfg))
        return robot, world

    monkeypatch.setattr(runner, "make_robot", recording)
    d = tmp_path / "run"
    first = ["run", "--world", "viaduct_2", "--resolution", "320x240", "--segmenter", "oracle"]
    assert main(
        [*first, "--set", "slam.compass=false", "--max-sim-time", "1", "--out", str(d)]
    ) in (0, 1)
    saved = yaml.safe_load((d / "config.yaml").read_text())
    assert saved["world"] == "viaduct_2" and saved["slam"]["compass"] is False
    assert saved["commit"] is None or len(saved["commit"]) >= 40
    capsys.readouterr()

    for flag in (
        ["--world", "viaduct_6"],
        ["--resolution", "640x480"],
        ["--set", "slam.compass=true"],
    ):
        assert main(["run", "--resume", str(d), *flag]) == 2
        line = _error_line(capsys)
        assert "contradicts" in line and str(d / "config.yaml") in line, line
    assert len(made) == 1

    # no flags repeated (one repeated with the same value is fine); the time budget may change
    assert main(
        ["run", "--resume", str(d), "--segmenter", "oracle", "--max-sim-time", "2", "--quiet"]
    ) in (0, 1)
    name, width, height, cfg = made[-1]
    assert (name, width, height) == ("viaduct-2", 320, 240)
    assert cfg.resume and cfg.slam.compass is False and cfg.max_sim_time_s == 2.0
    again = yaml.safe_load((d / "config.yaml").read_text())
    assert again["world"] == "viaduct_2" and again["robot"]["width"] == 320
    assert again["max_sim_time_s"] == 2.0


# --- logging: -v / -q, stderr for diagnostics and progress, stdout for output ----------------------
def _logging_command(parser, name="speak"):
    """A sub-command that logs one record per level on a project logger and prints a result."""
    import argparse
    import logging

    def speak(args: argparse.Namespace) -> int:
        log = logging.getLogger("executive.commands.speak")
        log.debug("debug line")
        log.info("info line")
        log.warning("warning line\nsecond line")
        log.error("error line")
        logging.getLogger("numexpr.utils").info("third-party chatter")
        print("the result")
        return 0

    return _with_command_named(parser, name, speak)


def _with_command_named(parser, name, func):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            action.add_parser(name).set_defaults(func=func)
    return parser


def _run_speak(capsys, monkeypatch, *flags: str) -> tuple[list[str], str]:
    parser = _logging_command(build_parser())
    monkeypatch.setattr("executive.cli.build_parser", lambda: parser)
    assert main([*flags, "speak"]) == 0
    cap = capsys.readouterr()
    return cap.err.splitlines(), cap.out


def test_log_levels_follow_v_and_q_and_stay_off_stdout(capsys, monkeypatch) -> None:
    err, out = _run_speak(capsys, monkeypatch)
    assert out == "the result\n"  # stdout: the command's output only
    assert err == ["info line", "warning: warning line | second line", "error: error line"]
    err, _ = _run_speak(capsys, monkeypatch, "-q")
    assert err == ["warning: warning line | second line", "error: error line"]
    err, _ = _run_speak(capsys, monkeypatch, "-qq")
    assert err == ["error: error line"]
    err, out = _run_speak(capsys, monkeypatch, "-v")
    assert out == "the result\n"
    assert [line.split(" ", 1)[1] for line in err] == [
        "DEBUG executive.commands.speak: debug line",
        "INFO executive.commands.speak: info line",
        "WARNING executive.commands.speak: warning line | second line",
        "ERROR executive.commands.speak: error line",
    ]  # one line each, after the time; third-party INFO stays out even with -v


def test_v_and_q_go_before_or_after_the_sub_command() -> None:
    from executive.cli import verbosity

    parser = build_parser()
    assert verbosity(parser.parse_args(["-v", "tree", "nodes"])) == 1
    assert verbosity(parser.parse_args(["tree", "nodes", "-v"])) == 1
    assert verbosity(parser.parse_args(["-qq", "eval", "--worlds", "viaduct_2"])) == -2
    assert verbosity(parser.parse_args(["eval", "--worlds", "viaduct_2", "-q"])) == -1
    # run's own --quiet (no progress lines) is -q too, either side of the sub-command
    for argv in (["run", "--quiet"], ["run", "-q"], ["-q", "run"]):
        args = parser.parse_args(argv)
        assert args.quiet and verbosity(args) == -1, argv
    assert not parser.parse_args(["run"]).quiet
    assert verbosity(parser.parse_args(["ros", "executive", "-q"])) == -1


def test_quiet_before_run_drops_the_progress_lines(tmp_path) -> None:
    from executive.commands.run import resolve

    parser = build_parser()
    quiet = resolve(parser.parse_args(["-q", "run", "--out", str(tmp_path / "a")]))
    loud = resolve(parser.parse_args(["run", "--out", str(tmp_path / "b")]))
    assert quiet.progress is False and loud.progress is True


def test_mission_progress_lines_go_to_stderr(capsys, tmp_path) -> None:
    from executive.config import build
    from executive.mission.runner import run_mission
    from tests.executive.mission.test_runner import fake_factories

    cfg = build({"out": tmp_path, "segmenter": "oracle", "max_sim_time_s": 3})
    assert cfg.progress
    run_mission(cfg, **fake_factories())
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.splitlines()
    assert lines[0].startswith("[t=") and "columns mapped" in lines[0]
    assert "mission timeout" in lines


def test_library_layers_never_print_nor_configure_logging() -> None:
    """perception/, mapping/, navigation/ and core/ log through getLogger(__name__) only: a
    handler or a print there would write into every program that imports them."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    bad = re.compile(r"\bprint\(|basicConfig\(|addHandler\(|logging\.root\.|getLogger\(\)")
    offenders = [
        f"{path.relative_to(root)}:{i}"
        for pkg in ("perception", "mapping", "navigation", "core")
        for path in sorted((root / pkg).rglob("*.py"))
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if bad.search(line.split("#")[0])
    ]
    assert offenders == []


# --- Ctrl-C: an evaluation campaign stops with one line, exit 130, no worker traceback --------------
def _workers_importing(pid: int, n: int, timeout_s: float, cpu_s: float = 0.5) -> bool:
    """True once ``n`` spawned workers of ``pid`` each used ``cpu_s`` of CPU: past the
    interpreter's start, inside the import of the mission stack."""
    import time

    import psutil

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        try:
            kids = [
                k for k in psutil.Process(pid).children() if "spawn_main" in " ".join(k.cmdline())
            ]
            busy = [k for k in kids if sum(k.cpu_times()[:2]) >= cpu_s]
        except psutil.NoSuchProcess:
            busy = []
        if len(busy) >= n:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
def test_ctrl_c_stops_an_eval_campaign_with_one_line_and_no_worker_traceback(tmp_path) -> None:
    """SIGINT to the whole process group (as a terminal's Ctrl-C) while the two workers are
    still importing the mission stack: without the workers' handler each printed a
    KeyboardInterrupt traceback from ``concurrent.futures``."""
    import os
    import signal
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    cmd = [
        sys.executable, "-m", "executive.cli", "eval", "--worlds", "viaduct_2",
        "--attempts", "2", "--jobs", "2", "--out", str(tmp_path / "eval"),
        "--set", "segmentation.kind=oracle",
    ]  # fmt: skip
    p = subprocess.Popen(
        cmd, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        assert _workers_importing(p.pid, 2, timeout_s=120), "the workers never started"
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.splitlines() == ["interrupted: the attempts that finished are scored"]
    assert "Table 5" in out  # the finished attempts (none here) are still scored and written
