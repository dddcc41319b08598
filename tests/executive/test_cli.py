"""The command line's contract: help works, bad input is one line and exit code 2."""

import subprocess
import sys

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
