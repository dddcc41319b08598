"""executive.mission.time_budget: each tick in one activity; a mission's budget adds up to its time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from executive.mission.time_budget import ACTIVITIES, TimeBudget, classify


@pytest.mark.parametrize(
    ("leaf", "v", "w", "activity"),
    [
        ("NavigateTo", 0.2, 0.0, "driving"),
        ("NavigateTo", 0.0, 0.8, "turning"),
        ("NavigateTo", 0.01, 0.01, "waiting"),
        ("AlignToFace", 0.1, 0.3, "aligning"),
        ("TurnToFace", 0.0, 0.5, "aligning"),
        ("CorrectStandoff", 0.05, 0.0, "aligning"),
        ("CorrectLateral", 0.0, 0.0, "aligning"),
        ("WaitForMapSettled", 0.0, 0.0, "waiting"),
        ("CaptureImages", 0.0, 0.0, "capturing"),
        ("CaptureViewImage", 0.0, 0.0, "capturing"),
        ("TiltCamera", 0.0, 0.0, "tilting"),
        ("NavigateToPose", 0.2, 0.0, "driving"),
        ("Spin", 0.0, 1.0, "recovering"),
        ("BackUp", -0.1, 0.0, "recovering"),
        ("AdvanceUntilColumnFound", 0.15, 0.0, "exploring"),
        ("ExploreForColumns", 0.0, 0.0, "exploring"),
        (None, 0.0, 0.0, "other"),
    ],
)
def test_classify(leaf, v, w, activity):
    assert classify(leaf, v, w) == activity


def test_budget_sums_per_activity_and_face():
    b = TimeBudget()
    for _ in range(30):
        b.add(0.1, "NavigateTo", 0.2, 0.0, (1, 0))
    for _ in range(10):
        b.add(0.1, "CaptureImages", 0.0, 0.0, (1, 0))
    b.add(0.1, "Spin", 0.0, 1.0, None)
    d = b.as_dict()
    assert d["total_s"] == pytest.approx(4.1)
    assert d["by_activity_s"]["driving"] == pytest.approx(3.0)
    assert d["by_activity_s"]["capturing"] == pytest.approx(1.0)
    assert set(d["by_activity_s"]) == set(ACTIVITIES)
    assert d["by_face_s"]["1:0"]["driving"] == pytest.approx(3.0)
    assert "recovering" in d["by_activity_s"] and d["by_face_s"]["1:0"]["recovering"] == 0.0


def test_a_fake_mission_writes_a_budget_that_adds_up_to_its_robot_time(tmp_path: Path):
    from tests.executive.mission.test_runner import run

    s = run(tmp_path, max_sim_time_s=300)
    assert s.outcome == "completed"
    summary = json.loads((tmp_path / "summary.json").read_text())
    budget = summary["time_budget"]
    # one tick per step: the budget covers the robot time up to the last tick
    assert budget["total_s"] == pytest.approx(summary["sim_time_s"], abs=0.11)
    acts = budget["by_activity_s"]
    assert acts["capturing"] > 0 and acts["driving"] + acts["turning"] > 0
    assert acts["other"] == 0.0  # every leaf of the tree (the alignment's too) is classified
    # 2 columns x 4 faces, every face with its own split
    assert len(budget["by_face_s"]) == 8
