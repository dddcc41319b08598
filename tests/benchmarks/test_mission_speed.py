"""benchmarks.mission_speed: the campaign's medians and its table, on hand-made records."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.mission_speed import campaign_figures, markdown


def _world(tmp_path: Path) -> dict:
    runs = []
    for k, (t, driving) in enumerate([(300.0, 200.0), (400.0, 250.0), (350.0, 240.0)], 1):
        d = tmp_path / f"attempt-{k}"
        d.mkdir()
        budget = {"by_activity_s": {"driving": driving, "turning": 10.0 * k}}
        (d / "summary.json").write_text(json.dumps({"time_budget": budget}))
        mission = {"sim_time_s": t, "lower_bound_s": 250.0, "time_over_bound": t / 250.0}
        mission |= {"outcome": "completed", "collisions": k - 1, "wall_time_s": 2 * t}
        runs.append({"run": str(d), "mission": mission})
    # faces within 25 cm per column (2 columns, 8 goals): 8, 7 and 6 of 8
    counts = [[4, 4], [4, 3], [3, 3]]
    return {"attempts": 3, "n_columns": 2, "runs": runs, "table5": {"counts": {"low": counts}}}


def test_campaign_figures_are_medians_over_the_attempts(tmp_path: Path) -> None:
    f = campaign_figures(_world(tmp_path))
    assert f["robot_time_s"] == 350.0 and f["bound_s"] == 250.0
    assert f["time_over_bound"] == pytest.approx(1.4)
    assert f["within_25cm"] == pytest.approx(7 / 8)
    assert f["collisions"] == 3 and f["completed"] == 3
    assert f["by_activity_s"]["driving"] == 240.0 and f["by_activity_s"]["turning"] == 20.0
    assert f["by_activity_s"]["aligning"] == 0.0  # listed even when no run spent time on it
    md = markdown("viaduct_6", {"paper": f, "fast": f}, {"paper": "a", "fast": "b"})
    assert "| robot time / bound | 1.40 | 1.40 |" in md
    assert "| faces within 25 cm | 87.5% | 87.5% |" in md
