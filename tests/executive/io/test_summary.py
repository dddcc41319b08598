"""summary.json as a typed dataclass: the keys stay as documented, older summaries and unknown
keys read back, a bad value is one line naming the file and the key."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from executive.io.summary import (
    MINIMAL_KEYS,
    MissionSummary,
    Outcome,
    SummaryError,
)
from executive.mission.runner import exit_code

DESIGN_KEYS = {
    "world",
    "tree",
    "seed",
    "standoff_m",
    "outcome",
    "sim_time_s",
    "wall_time_s",
    "columns_mapped",
    "faces_captured",
    "collisions",
}
"""The keys DESIGN.md promises in every summary.json."""


def _full() -> MissionSummary:
    return MissionSummary(
        world="viaduct-2",
        world_file="sim/worlds/viaduct_2.yaml",
        tree="trees/inspect_columns.xml",
        seed=3,
        standoff_m=1.0,
        robot="sim",
        segmenter="oracle",
        outcome=Outcome.COMPLETED,
        segment=2,
        previous_segments=[
            {
                "segment": 1,
                "outcome": "interrupted",
                "sim_time_s": 30.0,
                "images": 4,
                "summary": "segments/1/summary.json",
            }
        ],
        start_pose_world=[0.0, 0.0, 0.5],
        map_to_world=[0.0, 0.0, 0.5],
        sim_time_s=184.2,
        collisions=0,
        wall_time_s=60.5,
        images=24,
        columns_mapped=2,
        faces_captured=8,
        faces_done=[(1, 0), (2, 3)],
        faces_skipped=[(2, 1)],
        faces_skipped_reasons=[{"column": 2, "face": 1, "reason": "goal_in_collision"}],
        nav_failures=1,
        nav_failures_by_kind={"goal_in_collision": 1},
        time_budget={"total_s": 184.2, "by_activity_s": {"driving": 100.0}, "by_face_s": {}},
        segmentation={"confusion": [[1, 0], [0, 1]], "frames": 2},
    )


def test_round_trip_through_the_file_keeps_every_value(tmp_path: Path) -> None:
    s = _full()
    s.write(tmp_path / "summary.json")
    back = MissionSummary.read(tmp_path / "summary.json")
    assert back == s
    assert back.faces_done == [(1, 0), (2, 3)] and back.outcome is Outcome.COMPLETED


def test_the_file_has_the_documented_keys_and_plain_json_values(tmp_path: Path) -> None:
    _full().write(tmp_path / "summary.json")
    obj = json.loads((tmp_path / "summary.json").read_text())
    assert DESIGN_KEYS <= set(obj)
    assert obj["outcome"] == "completed" and obj["faces_done"] == [[1, 0], [2, 3]]
    assert obj["nav_failures_by_kind"] == {"goal_in_collision": 1}
    # keys nobody set are left out, not written as null; "extra" is never a key of the file
    assert "storage_error" not in obj and "message" not in obj and "extra" not in obj
    assert "minimal" not in obj


def test_design_keys_are_written_even_when_unknown() -> None:
    obj = MissionSummary(outcome=Outcome.ERROR).to_json()
    assert DESIGN_KEYS <= set(obj) and obj["sim_time_s"] is None and obj["world"] is None


def test_an_older_summary_reads_with_defaults_and_disk_full_as_storage_error() -> None:
    old = {"world": "viaduct-2", "outcome": "disk_full", "seed": 1, "standoff_m": 1}
    s = MissionSummary.from_json(old)
    assert s.outcome is Outcome.STORAGE_ERROR and s.exit_code() == 3
    assert s.segment == 1 and s.faces_done is None and s.view_plans is None
    assert s.standoff_m == 1.0 and isinstance(s.standoff_m, float)
    assert exit_code({"outcome": "disk_full"}) == 3 and exit_code({"outcome": "odd"}) == 1


def test_an_unknown_key_is_kept_and_written_back(tmp_path: Path) -> None:
    obj = {"outcome": "timeout", "seg_confusion": [[1]], "from_the_future": {"a": 1}}
    s = MissionSummary.from_json(obj)
    assert s.extra == {"seg_confusion": [[1]], "from_the_future": {"a": 1}}
    s.write(tmp_path / "summary.json")
    again = json.loads((tmp_path / "summary.json").read_text())
    assert again["from_the_future"] == {"a": 1} and again["seg_confusion"] == [[1]]


def test_minimal_summary_has_only_the_minimal_keys() -> None:
    s = _full()
    s.message = "cannot write summary.json: No space left on device (ENOSPC)"
    obj = s.to_json(minimal=True)
    assert obj["minimal"] is True
    assert set(obj) - {"minimal"} <= set(MINIMAL_KEYS)
    assert obj["outcome"] == "completed" and obj["message"].startswith("cannot write")


@pytest.mark.parametrize(
    ("obj", "culprit"),
    [
        ({"outcome": "exploded"}, "outcome 'exploded'"),
        ({"seed": "three"}, "seed should be int"),
        ({"collisions": True}, "collisions should be int"),
        ({"faces_done": [[1]]}, "faces_done should hold [column, face] pairs"),
        ([1, 2], "not a JSON object"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_file_and_key(obj: object, culprit: str) -> None:
    with pytest.raises(SummaryError) as err:
        MissionSummary.from_json(obj, "run/summary.json")
    assert str(err.value).startswith("run/summary.json: ") and culprit in str(err.value)
    assert "\n" not in str(err.value)


def test_a_truncated_file_names_the_file(tmp_path: Path) -> None:
    (tmp_path / "summary.json").write_text('{"outcome": "compl')
    with pytest.raises(SummaryError, match="summary.json: not valid JSON"):
        MissionSummary.read(tmp_path / "summary.json")
    with pytest.raises(FileNotFoundError, match="no summary.json"):
        MissionSummary.read(tmp_path / "nope" / "summary.json")


def test_a_misspelt_field_is_a_mypy_error(tmp_path: Path) -> None:
    """The fields are typed: mypy refuses ``s.faces_captued`` and a string for ``collisions``
    (with a dict, both were silent)."""
    src = tmp_path / "typo.py"
    src.write_text(
        "from executive.io.summary import MissionSummary\n"
        "s = MissionSummary()\n"
        "n: int | None = s.faces_captued\n"
        "s.collisions = 'none'\n"
    )
    ok = tmp_path / "ok.py"
    ok.write_text(
        "from executive.io.summary import MissionSummary\n"
        "s = MissionSummary()\n"
        "n: int | None = s.faces_captured\n"
        "s.collisions = 0\n"
    )
    root = Path(__file__).resolve().parents[3]
    cmd = [sys.executable, "-m", "mypy", "--no-incremental", "--follow-imports=silent"]
    bad = subprocess.run([*cmd, str(src)], cwd=root, capture_output=True, text=True)
    assert bad.returncode == 1, bad.stdout
    assert '"MissionSummary" has no attribute "faces_captued"' in bad.stdout
    assert "Incompatible types in assignment" in bad.stdout
    good = subprocess.run([*cmd, str(ok)], cwd=root, capture_output=True, text=True)
    assert good.returncode == 0, good.stdout


def test_docs_run_folder_lists_every_field_as_generated() -> None:
    from executive.mission.summary_doc import markdown_table

    docs = (Path(__file__).resolve().parents[3] / "docs" / "run-folder.md").read_text()
    assert markdown_table() in docs, "regenerate: python -m executive.mission.summary_doc"
