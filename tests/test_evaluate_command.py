"""Tests for ``bridge-inspect eval`` (executive/commands/eval.py) and the README section."""

from __future__ import annotations

import json

import pytest

from executive.cli import main
from executive.commands.eval import parse_options
from executive.eval_report import README_BEGIN, README_END, readme_section, update_readme


def test_parse_options_json_values():
    assert parse_options(["max_sim_time_s=900", "oracle=true", "tree_name=fast"]) == {
        "max_sim_time_s": 900,
        "oracle": True,
        "tree_name": "fast",
    }
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_options(["900"])


def test_bad_input_exits_2_naming_the_culprit(capsys, tmp_path):
    assert main(["eval", "--attempts", "1", "--out", str(tmp_path)]) == 2
    assert "--worlds" in capsys.readouterr().err
    assert main(["eval", "--worlds", "no_such_world", "--out", str(tmp_path)]) == 2
    assert "no_such_world" in capsys.readouterr().err
    assert main(["eval", "--worlds", "viaduct_2", "--rescore", "--out", str(tmp_path)]) == 2
    assert "attempt" in capsys.readouterr().err


def _results() -> dict:
    runs = [
        {
            "run": "x/attempt-1",
            "missing": {"table2": "the run saved no map points"},
            "mission": {
                "seed": 1,
                "outcome": "complete",
                "sim_time_s": 300.0,
                "lower_bound_s": 120.0,
                "wall_time_s": 600.0,
                "collisions": 0,
                "images": 9,
            },
        }
    ]
    none4 = dict.fromkeys(("segmentation_ms", "slam_ms", "seg_plus_slam_ms", "tick_ms"))
    return {
        "lab": False,
        "campaign": {
            "command": "bridge-inspect eval --worlds viaduct_2 --attempts 1",
            "wall_time_s": 610.0,
            "jobs": 1,
            "cpu_count": 2,
        },
        "worlds": {
            "viaduct_2": {
                "world_name": "viaduct-2",
                "n_columns": 2,
                "standoff_m": 1.0,
                "attempts": 1,
                "finished": 1,
                "failed": [],
                "table5": {"low": [0.5, 0.25], "high": [1.0, 0.75], "tolerances_m": [0.25, 0.5]},
                "table1": {"ate_rmse_m": 0.031, "ate_mean_m": 0.02, "rpe_rmse_m": 0.01},
                "table2": {"mean_m": None, "std_m": None, "within_5cm": None},
                "table3": None,
                "table4": none4,
                "mission": {
                    "sim_time_s": 300.0,
                    "wall_time_s": 600.0,
                    "real_time_factor": 0.5,
                    "collisions": 0.0,
                    "lower_bound_s": 120.0,
                    "time_over_bound": 2.5,
                },
                "runs": runs,
            }
        },
    }


def test_readme_section_has_the_tables_and_the_command(tmp_path):
    text = readme_section(_results())
    assert "| 1 | 50.0 % | 70.0 % | 100.0 % | 100.0 % |" in text
    assert "| 6 | — | 5.0 % | — | 20.0 % |" in text  # the paper has six columns, we have two
    assert "bridge-inspect eval --worlds viaduct_2 --attempts 1" in text
    assert "| Table 1: ATE RMSE (m) | 0.031 | 0.026 |" in text
    assert "the run saved no map points" in text
    assert "| sim time / lower bound (completed missions) | 2.50 | — |" in text
    assert "over 1 attempts (complete ×1;" in text


def test_eval_readme_flag_rewrites_only_between_markers(tmp_path, monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text(f"# title\n\n{README_BEGIN}\nold\n{README_END}\n\nafter\n")
    results = tmp_path / "results.json"
    results.write_text(json.dumps(_results()))
    update_readme(readme, results)
    text = readme.read_text()
    assert text.startswith("# title\n\n" + README_BEGIN + "\n## Evaluation")
    assert "old" not in text and text.endswith(README_END + "\n\nafter\n")
    update_readme(readme, results)  # idempotent
    assert readme.read_text() == text
    readme.write_text("no markers")
    with pytest.raises(ValueError, match="markers"):
        update_readme(readme, results)


def test_unknown_mission_setting_fails_before_any_mission(capsys, tmp_path):
    pytest.importorskip("executive.runner")
    rc = main(
        ["eval", "--worlds", "viaduct_2", "--set", "no_such_option=1", "--out", str(tmp_path)]
    )
    assert rc == 2
    assert "no_such_option" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()
