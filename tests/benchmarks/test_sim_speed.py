"""benchmarks.sim_speed: the render table's ratios and the argument checks (the timing runs
themselves are the benchmark's, too slow for the suite)."""

from __future__ import annotations

import sys

import pytest

from benchmarks import sim_speed


def test_render_table_gives_the_ratio_to_the_baseline() -> None:
    rows = [
        {
            "width": 640,
            "height": 480,
            "realism": False,
            "now": {"wall_ms": 30.0, "cpu_ms": 50.0, "wall_ms_p90": 33.0},
            "base": {"wall_ms": 40.0, "cpu_ms": 80.0, "wall_ms_p90": 44.0},
        },
        {
            "width": 640,
            "height": 480,
            "realism": True,
            "now": {"wall_ms": 36.0, "cpu_ms": 60.0, "wall_ms_p90": 39.0},
        },
    ]
    table = sim_speed._render_table(rows, "abc1234").splitlines()
    assert "`abc1234`" in table[0]
    assert table[2] == "| 640x480 | off | 30.0 (33.0) | 50.0 | 40.0 | 80.0 | 0.75 | 0.62 |"
    assert table[3].startswith("| 640x480 | on | 36.0 (39.0) | 60.0 | – |")
    assert "ratio" not in sim_speed._render_table(rows[1:], None)


@pytest.mark.parametrize("flag", [["--rounds", "0"], ["--frames", "0"]])
def test_bad_counts_are_one_line_and_exit_2(monkeypatch, capsys, flag) -> None:
    monkeypatch.setattr(sys, "argv", ["sim_speed", *flag])
    assert sim_speed.main() == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "must be >= 1" in err[0]


def test_frame_difference_reports_the_worst_frame() -> None:
    import numpy as np

    base = {"rgb0": np.zeros((2, 2, 3), np.uint8), "depth0": np.ones((2, 2), np.float32)}
    base |= {"labels0": np.zeros((2, 2), np.uint8)}
    base |= {"rgb1": base["rgb0"], "depth1": base["depth0"], "labels1": base["labels0"]}
    now = dict(base)
    now["rgb1"] = base["rgb0"].copy()
    now["rgb1"][0, 0] = (3, 0, 0)  # one pixel of four, one channel of three: 3 / 12 levels
    now["depth0"] = base["depth0"] + np.float32(0.001) * np.eye(2, dtype=np.float32)
    now["labels0"] = np.array([[0, 4], [0, 0]], np.uint8)
    d = sim_speed.frame_difference(now, base)
    assert d["frames"] == 2
    assert d["colour_mean_abs"] == pytest.approx(0.25)
    assert d["colour_changed"] == pytest.approx(0.25)
    assert d["depth_max_abs_m"] == pytest.approx(0.001, rel=1e-3)
    assert d["labels_changed"] == pytest.approx(0.25)
