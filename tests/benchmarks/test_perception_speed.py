"""benchmarks.perception_speed: the per-stage summary and the argument checks."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from benchmarks.perception_speed import STAGES, summary


def _run(step_ms: list[float], grid_ms: list[float]) -> dict:
    n = len(step_ms)
    per = {s: [[0.0, 0.0]] * n for s in STAGES}
    per["grid"] = [[g, g / 2] for g in grid_ms]
    per["step"] = [[s, s / 2] for s in step_ms]
    return {
        "frames": n,
        "per_frame_ms": per,
        "worker_cpu_s": 0.5,
        "ate_m": 0.001,
        "tracked": n,
        "columns": 1,
        "load_average": [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]],
    }


def test_summary_leaves_out_the_start_and_takes_the_grid_off_the_step() -> None:
    # five start-up frames of 1000 ms are left out; then steps 10..19 ms with a 4 ms grid on one
    run = _run([1000.0] * 5 + [10.0 + k for k in range(10)], [0.0] * 5 + [4.0] + [0.0] * 9)
    s = summary([run, run])
    assert s["step"]["wall_median"] == np.median([10.0 + k for k in range(10)])
    perception = [6.0] + [11.0 + k for k in range(9)]  # 10 - 4, then 11..19
    assert s["perception"]["wall_median"] == np.median(perception)
    assert s["perception"]["cpu_median"] == np.median(perception) / 2
    assert s["ba_worker_cpu_ms_per_frame"] == 1e3 * 1.0 / 30
    assert s["ate_cm"] == [0.1, 0.1]


def test_a_bad_resolution_is_one_line_and_exit_2() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "benchmarks.perception_speed", "--resolution", "640by480"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "--resolution" in r.stderr


def test_a_variant_is_this_tree_with_more_sets_and_maybe_sequential() -> None:
    from benchmarks.perception_speed import ROOT, Side, parse_variant

    label, side = parse_variant("one thread; segmentation.threads=1 ;sequential", ["a.b=2"])
    assert label == "one thread"
    assert side == Side(ROOT, ("a.b=2", "segmentation.threads=1"), sequential=True)
    assert parse_variant("plain", [])[1] == Side(ROOT, (), sequential=False)


def test_a_bad_variant_is_one_line_and_exit_2() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "benchmarks.perception_speed", "--variant", "x;threads"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "'threads' is neither KEY=VALUE nor sequential" in r.stderr


def test_ratios_are_the_first_side_over_each_other() -> None:
    from benchmarks.perception_speed import ratios

    fast = summary([_run([10.0] * 20, [0.0] * 20)])
    slow = summary([_run([40.0] * 20, [0.0] * 20)])
    r = ratios({"new": fast, "old": slow})
    assert r == {"old": {"wall_median": 0.25, "wall_p95": 0.25, "cpu_median": 0.25}}


def test_a_variant_may_ask_for_the_concurrent_step_but_not_both_modes() -> None:
    from benchmarks.perception_speed import ROOT, Side, parse_variant

    assert parse_variant("beside;concurrent", [])[1] == Side(ROOT, (), concurrent=True)
    with pytest.raises(ValueError, match="exclude each other"):
        parse_variant("both;sequential;concurrent", [])
