"""benchmarks/faults.py: its image check and stall measure on a hand-made run folder."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from benchmarks.faults import image_check, leftover_tmp, longest_stall


def _run_folder(tmp_path: Path) -> Path:
    """Two capture records (one image on disk, one lost) and a torn third line; the store's
    temporary files a kill leaves (``.NAME.tmp<pid>``) and one ordinary file ending in .tmp."""
    d = tmp_path / "run"
    (d / "images" / "C01").mkdir(parents=True)
    cv2.imwrite(str(d / "images" / "C01" / "f0_000.png"), np.full((12, 16, 3), 90, np.uint8))
    recs = [{"image": "images/C01/f0_000.png"}, {"image": "images/C01/f0_001.png"}]
    text = "".join(json.dumps(r) + "\n" for r in recs) + '{"image": "images/C0'
    (d / "captures.jsonl").write_text(text)
    (d / "images" / "C01" / ".x.png.tmp123").write_bytes(b"\x89PNG half")
    (d / "images" / "C01" / ".f0_001.png.tmp4567").write_bytes(b"")
    (d / "images" / "notes.tmp").write_text("not a temporary file of the store")
    (d / ".summary.json.tmp99").write_text("{")
    return d


def test_image_check_counts_the_store_temporary_files(tmp_path: Path) -> None:
    d = _run_folder(tmp_path)
    # 2 records; f0_001 lost; corrupt: the torn line and the two .NAME.tmp<pid> files
    assert image_check(d) == (2, 1, 3)
    assert leftover_tmp(d) == 3  # the summary's too
    assert leftover_tmp(d / "missing") == 0


def _tick(t: float, x: float, yaw: float = 0.0) -> str:
    return json.dumps({"tick": int(t * 10), "t": t, "pose_world": [x, 0.0, yaw]}) + "\n"


def test_longest_stall_skips_a_torn_line_and_restarts_at_a_segment_marker(tmp_path: Path) -> None:
    ticks = tmp_path / "ticks.jsonl"
    lines = [_tick(0.0, 0.0), _tick(1.0, 0.01), _tick(2.0, 0.02), _tick(3.0, 0.03)]
    lines += ['{"tick": 35, "t": 3.5, "pose_wo\n']  # torn by a kill
    lines += [_tick(4.0, 1.0), _tick(5.0, 2.0)]  # still from 0 s until it moved at 4 s
    lines += [json.dumps({"segment": 2, "t": 0.0, "resumed": True, "cut_bytes": 31}) + "\n"]
    # the resumed segment's clock restarts at 0: still for 6 s (turned 0.05 rad < 0.1)
    lines += [_tick(0.0, 2.0), _tick(3.0, 2.0, 0.05), _tick(6.0, 2.0, 0.05)]
    lines += ['{"tick": 61, "t": 6.1, "pose_world": null}\n', "[1, 2]\n"]
    ticks.write_text("".join(lines))
    assert longest_stall(ticks) == pytest.approx(6.0)
    ticks.write_text("".join(lines[:6]))
    assert longest_stall(ticks) == pytest.approx(4.0)
    assert np.isnan(longest_stall(tmp_path / "none.jsonl"))
