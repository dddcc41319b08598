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
