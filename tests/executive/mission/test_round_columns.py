"""(slow) A round pier end to end: on ``round_2`` (viaduct_2 with C1 a 1 m cylinder beside the
1 m square C2) the real stack maps C1 as a cylinder and C2 as a box and images all eight faces
(C1's four quadrant views) within 25 cm of their true goals, without a collision.

A whole mission at 320x240 (about 230 s of robot time): some 9 minutes of CPU, so it has a
timeout of its own above the suite's 10 minutes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from executive.cli import main
from executive.evaluation.tables import reached_goals
from sim.world import load_world, true_face_goals


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_round_2_mission_maps_a_cylinder_and_images_its_quadrants(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["run", "--world", "round_2", "--preset", "quick", "--segmenter", "oracle"]
    rc = main([*argv, "--max-sim-time", "300", "--quiet", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 0 and summary["outcome"] == "completed", summary.get("outcome")
    assert summary["collisions"] == 0
    columns = json.loads((out / "map.json").read_text())["columns"]
    assert sorted(c["shape"] for c in columns) == ["box", "round"]
    world = load_world("round_2")
    round_col = next(c for c in columns if c["shape"] == "round")
    assert round_col["size"][0] == pytest.approx(1.0, abs=0.1)  # diameter, map frame
    captures = [json.loads(line) for line in (out / "captures.jsonl").read_text().splitlines()]
    reached = reached_goals(captures, true_face_goals(world, float(summary["standoff_m"])), 0.25)
    assert reached == {(c, f) for c in (0, 1) for f in range(4)}
