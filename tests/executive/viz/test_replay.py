"""Tests for ``bridge-inspect replay`` (executive/commands/replay.py) on a hand-made run folder."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from executive.cli import main
from executive.commands.replay import tree_text


def _run_folder(d):
    d.mkdir()
    (d / "images" / "C01").mkdir(parents=True)
    cv2.imwrite(str(d / "images" / "C01" / "f0_000.png"), np.full((12, 16, 3), 200, np.uint8))
    (d / "summary.json").write_text(
        json.dumps({"world_file": "viaduct_2", "map_to_world": [-1.5, 0.0, 0.0], "sim_time_s": 3.0})
    )
    ticks = [
        {
            "t": 0.0,
            "pose": [0, 0, 0],
            "status": {
                "Mission": "RUNNING",
                "Mission.Perceive": "SUCCESS",
                "Mission.Inspect": "RUNNING",
                "Mission.Inspect.Go": "RUNNING",
            },
        },
        {"t": 1.0, "pose": [0.2, 0, 0], "status": {}},
        {"t": 2.0, "pose": [0.4, 0, 0], "status": {"Mission.Inspect.Go": "SUCCESS"}},
    ]
    (d / "ticks.jsonl").write_text("".join(json.dumps(t) + "\n" for t in ticks))
    cap = {
        "image": "images/C01/f0_000.png",
        "column": 1,
        "face": 0,
        "t": 2.5,
        "pose": [0.4, 0, 0],
        "goal": [0.4, 0, 0],
        "pose_world": [-1.1, 0, 0],
    }
    (d / "captures.jsonl").write_text(json.dumps(cap) + "\n")
    (d / "map.json").write_text(
        json.dumps(
            {
                "columns": [
                    {
                        "id": 1,
                        "center": [4.5, -2.5],
                        "size": [1.0, 1.0],
                        "yaw": 0.0,
                        "height": 4.0,
                        "n_points": 50,
                        "faces_done": [0],
                    }
                ]
            }
        )
    )
    np.save(d / "map_points.npy", np.zeros((5, 3), np.float32))


def test_tree_text_indents_by_path():
    text = tree_text(
        {
            "Mission": "RUNNING",
            "Mission.A": "SUCCESS",
            "Mission.A.x": "FAILURE",
            "Mission.B": "INVALID",
        }
    )
    assert text.splitlines() == ["Mission [*]", "    A [✓]", "        x [✕]", "    B [-]"]


def test_replay_writes_a_recording_with_the_run(tmp_path, capsys):
    from rerun.chunk import RrdReader

    run = tmp_path / "run"
    _run_folder(run)
    assert main(["replay", str(run)]) == 0
    assert "replayed 3 tick records, 1 captures, 1 columns" in capsys.readouterr().out
    rows: dict[str, int] = {}
    for chunk in RrdReader(run / "replay.rrd").stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rows["/map/robot"] == 3
    assert rows["/tree"] == 2  # the text changed twice
    assert rows["/tree_status/Mission_Inspect"] == 1  # top-level nodes only
    assert "/tree_status/Mission_Inspect_Go" not in rows
    for path in ("/captures/image", "/map/columns", "/map/points", "/map/truth/solids"):
        assert rows.get(path, 0) >= 1, path


def test_replay_of_a_missing_folder_exits_2(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nope")]) == 2
    assert "nope" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["replay", str(tmp_path / "empty")]) == 2
    with pytest.raises(SystemExit):
        main(["replay"])
