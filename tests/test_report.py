"""report.html from a hand-made mission folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from executive.captures import CaptureStore
from executive.report import _world_to_map, map_svg, write_report


def test_world_to_map_inverts_the_start_pose() -> None:
    x, y, yaw = _world_to_map([2.0, 1.0, np.pi / 2], 2.0, 3.0, np.pi / 2)
    assert (x, y, yaw) == pytest.approx((2.0, 0.0, 0.0))


def test_report_shows_map_images_quality_and_timeline(tmp_path: Path) -> None:
    store = CaptureStore(tmp_path)
    store.save(
        np.zeros((4, 4, 3), np.uint8),
        {
            "column": 1,
            "face": 2,
            "t": 12.5,
            "pose": [1.5, 0, 0],
            "quality": {
                "sharpness": 88.0,
                "distance_m": 0.97,
                "view_angle_deg": 3.2,
                "column_share": 0.8,
            },
            "retakes": 1,
            "pose_world": [0.0, 0.0, 0.0],
        },
    )
    store.close()
    summary = {
        "outcome": "completed",
        "world": "viaduct-2",
        "sim_time_s": 100.0,
        "columns_mapped": 1,
        "map_to_world": [-1.5, 0.0, 0.0],
        "columns": [
            {
                "id": 1,
                "center_xy": [3.0, 0.0],
                "size": [1.0, 1.0],
                "yaw_rad": 0.0,
                "n_points": 50,
                "goals": [[2, 1.5, 0.0, 0.0, True]],
            }
        ],
        "true_columns": [
            {"id": "C1", "x": 1.5, "y": 0.0, "width": 1.0, "depth": 1.0, "yaw_rad": 0.0}
        ],
        "path": [[0.0, 0.0, 0.0, 0.0], [10.0, 1.5, 0.0, 0.0]],
        "timeline": [{"t": 3.0, "kind": "map", "text": "column 1 found"}],
    }
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    html = write_report(tmp_path).read_text()
    assert "images/C01/f2_000.png" in html and "Column C01" in html and "Face 2 (1 images)" in html
    assert "sharpness 88" in html and "distance 0.97 m" in html and "view angle 3.2°" in html
    assert "column 1 found" in html and "completed" in html
    assert html.count("<polygon") == 2 and "<polyline" in html


def test_map_svg_places_true_columns_in_the_map_frame() -> None:
    s = {
        "map_to_world": [1.0, 0.0, 0.0],
        "true_columns": [{"x": 4.0, "y": 0.0, "width": 2.0, "depth": 2.0}],
    }
    svg = map_svg(s, [], size_px=100)
    # true column at world x=4 is map x=3: spans 2..4, bounds with 1 m margin: 1..5 -> scale 25
    assert "25.0,25.0" in svg and "75.0,75.0" in svg


def test_missing_summary_is_reported(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="summary.json"):
        write_report(tmp_path)
