"""Tests for ``bridge-inspect eval`` (executive/commands/eval.py) and its published page."""

from __future__ import annotations

import json

import pytest

from executive.cli import main
from executive.commands.eval import parse_options
from executive.evaluation.report import publish, published_markdown, results_markdown


def test_parse_options_types_values_by_their_key():
    assert parse_options(["max_sim_time_s=900", "compass_slam=False", "tree=fast"]) == {
        "max_sim_time_s": 900.0,
        "slam.compass": False,
        "tree": "fast",
    }
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_options(["900"])
    with pytest.raises(ValueError, match="^--set oracle: unknown key"):
        parse_options(["oracle=true"])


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


def test_results_md_has_the_tables_and_the_command():
    text = results_markdown(_results())
    assert text.startswith("## Evaluation results\n\nMade with:\n\n```\n")
    assert "| 1 | 50.0 % | 70.0 % | 100.0 % | 100.0 % |" in text
    assert "| 6 | — | 5.0 % | — | 20.0 % |" in text  # the paper has six columns, we have two
    assert "bridge-inspect eval --worlds viaduct_2 --attempts 1" in text
    assert "| Table 1: ATE RMSE (m) | 0.031 | 0.026 |" in text
    assert "the run saved no map points" in text
    assert "| sim time / lower bound (completed missions) | 2.50 | — |" in text
    assert "over 1 attempts (complete ×1;" in text
    assert "Campaign wall time 10.2 min with 1 job(s) on 2 CPU(s)." in text


def test_published_page_names_command_commit_and_machine():
    results = _results()
    results["campaign"] |= {"commit": "abc1234", "machine": "Test CPU, 2 cores, Linux"}
    text = published_markdown(results, "out/eval/results.json")
    assert text.startswith("# Results: evaluation campaigns\n")
    assert "`bridge-inspect eval --publish out/eval/results.json`" in text
    assert "- command: `bridge-inspect eval --worlds viaduct_2 --attempts 1`" in text
    assert "- commit: recorded at commit `abc1234`" in text
    assert "- machine: Test CPU, 2 cores, Linux" in text
    assert "| 1 | 50.0 % | 70.0 % | 100.0 % | 100.0 % |" in text
    assert "<!--" not in text and "Made with" not in text
    del results["campaign"]["commit"]  # an old results.json: the page says where it came from
    assert "- commit: published at commit `" in published_markdown(results, "r.json")


def test_eval_publish_writes_markdown_and_json_atomically(tmp_path, monkeypatch):
    import executive.evaluation.report as report

    results = tmp_path / "results.json"
    results.write_text(json.dumps(_results()))
    docs = tmp_path / "docs" / "results"
    monkeypatch.setattr(report, "RESULTS_DIR", docs)
    assert main(["eval", "--publish", str(results)]) == 0
    md, js = docs / "evaluation.md", docs / "evaluation.json"
    assert "| Table 1: ATE RMSE (m) | 0.031 | 0.026 |" in md.read_text()
    saved = json.loads(js.read_text())
    assert saved["worlds"].keys() == {"viaduct_2"} and "published_at_commit" in saved["campaign"]
    assert sorted(p.name for p in docs.iterdir()) == ["evaluation.json", "evaluation.md"]
    first = md.read_text()
    publish(results, docs)  # idempotent
    assert md.read_text() == first


def test_eval_publish_bad_input_is_one_line(capsys, tmp_path, monkeypatch):
    import executive.evaluation.report as report

    monkeypatch.setattr(report, "RESULTS_DIR", tmp_path / "docs" / "results")
    assert main(["eval", "--publish", str(tmp_path / "nope.json")]) == 2
    assert "nope.json" in capsys.readouterr().err
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"not": "results"}))
    assert main(["eval", "--publish", str(other)]) == 2
    assert "other.json: not an eval results.json" in capsys.readouterr().err
    other.write_text("{truncated")
    assert main(["eval", "--publish", str(other)]) == 2
    assert "other.json: not JSON" in capsys.readouterr().err
    assert not (tmp_path / "docs").exists()


def test_unknown_mission_setting_fails_before_any_mission(capsys, tmp_path):
    pytest.importorskip("executive.mission.runner")
    rc = main(
        ["eval", "--worlds", "viaduct_2", "--set", "no_such_option=1", "--out", str(tmp_path)]
    )
    assert rc == 2
    assert "no_such_option" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_published_pages_carry_no_path_of_the_machine(tmp_path, monkeypatch):
    import executive.evaluation.report as report

    results = _results()
    root = tmp_path / "repo"
    root.mkdir()
    results["campaign"]["command"] = f"bridge-inspect eval --out {root}/out/e --attempts 1"
    world = results["worlds"]["viaduct_2"]
    world["world_file"] = "/elsewhere/snapshot/sim/worlds/viaduct_2.yaml"
    for run in world["runs"]:
        run["run"] = f"{root}/out/e/runs/viaduct_2/attempt-1"
    src = tmp_path / "results.json"
    src.write_text(json.dumps(results))
    monkeypatch.chdir(root)
    md, js = report.publish(src, root / "docs")
    saved = json.loads(js.read_text())
    assert saved["campaign"]["command"] == "bridge-inspect eval --out out/e --attempts 1"
    assert saved["worlds"]["viaduct_2"]["world_file"] == "viaduct_2.yaml"
    assert saved["worlds"]["viaduct_2"]["runs"][0]["run"] == "out/e/runs/viaduct_2/attempt-1"
    assert str(tmp_path) not in md.read_text() + js.read_text()
