"""Tests for executive.evaluation.evaluate: a campaign over hand-made run folders, scored by hand."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from executive.evaluation.evaluate import Attempt, EvalConfig, Progress, evaluate, plan_attempts
from executive.evaluation.score import score_runs
from executive.evaluation.tables import kinematic_lower_bound

START = [-1.5, 0.0, 0.0]  # viaduct_2's robot start; the map frame sits there
# viaduct_2, stand-off 1 m: true goals (world frame) of C1 (index 0) and C2 (index 1)
GOAL = {
    (0, 0): (4.5, -2.5),
    (0, 1): (3.0, -1.0),
    (0, 2): (1.5, -2.5),
    (0, 3): (3.0, -4.0),
    (1, 0): (4.5, 2.5),
    (1, 1): (3.0, 4.0),
    (1, 2): (1.5, 2.5),
    (1, 3): (3.0, 1.0),
}
# per seed: (column, face, offset in x of the true pose from the goal)
CAPTURES = {
    1: [(0, 0, 0.1), (0, 1, 0.3), (1, 2, 0.0)],
    2: [(0, 0, 0.0), (0, 2, 0.2), (0, 3, 0.4), (1, 0, 0.6)],
}


def _world_to_map(x: float, y: float) -> tuple[float, float]:
    return x - START[0], y - START[1]


def fake_runner(attempt: Attempt) -> dict:
    """Writes what a finished mission leaves on disk, with hand-chosen numbers."""
    d = Path(attempt.out_dir)
    d.mkdir(parents=True, exist_ok=True)
    caps = []
    for col, face, dx in CAPTURES[attempt.seed]:
        gx, gy = GOAL[(col, face)]
        mx, my = _world_to_map(gx + dx, gy)
        caps.append(
            {
                "image": f"images/C{col:02d}/f{face}_000.png",
                "column": col + 7,
                "face": face,
                "t": 10.0,
                "pose": [mx, my, 0.0],
                "goal": [mx, my, 0.0],
                "pose_world": [gx + dx, gy, 0.0],
            }
        )
    (d / "captures.jsonl").write_text("".join(json.dumps(c) + "\n" for c in caps) + '{"torn')
    ticks = []
    for k in range(20):
        px, py = 0.1 * k, 0.05 * k * k / 20
        ticks.append(
            {
                "t": 0.5 * k,
                "pose": [px, py, 0.1],
                "pose_world": [px - 1.5, py, 0.1],
                "seg_ms": 10.0,
                "slam_ms": 20.0 + attempt.seed,
                "tick_ms": 50.0,
            }
        )
    (d / "ticks.jsonl").write_text("".join(json.dumps(t) + "\n" for t in ticks))
    # three map points 0, 2 and 10 cm in front of C1's +x face (x = 3.5 in the world)
    pts_world = np.array([[3.5, -2.5, 1.0], [3.52, -2.5, 1.0], [3.6, -2.5, 1.0]])
    np.save(d / "map_points.npy", pts_world - [START[0], START[1], 0.0])
    cm = np.zeros((9, 9), dtype=int)
    cm[4, 4], cm[4, 1] = (90, 10) if attempt.seed == 1 else (80, 20)
    cm[3, 3] = 50
    summary = {
        "world": attempt.world,
        "seed": attempt.seed,
        "standoff_m": 1.0,
        "outcome": "completed",
        "sim_time_s": 200.0,
        "wall_time_s": 100.0 * attempt.seed,
        "collisions": attempt.seed - 1,
        "start_pose_world": START,
        "map_to_world": START,
        "columns_mapped": 2,
        "faces_captured": len(caps),
        "segmentation": {"confusion": cm.tolist()},
    }
    (d / "summary.json").write_text(json.dumps(summary))
    return {
        "attempt": {"world": attempt.world, "index": attempt.index},
        "ok": True,
        "outcome": "completed",
    }


def crashing_runner(attempt: Attempt) -> dict:
    if attempt.index == 2:
        raise RuntimeError("simulated crash")
    return fake_runner(attempt)


def test_plan_attempts_seeds_and_folders(tmp_path):
    cfg = EvalConfig(
        worlds=("viaduct_2", "sim/worlds/skewed_6.yaml"), attempts=2, out=tmp_path, base_seed=10
    )
    plan = plan_attempts(cfg)
    assert [(a.world, a.index, a.seed) for a in plan] == [
        ("viaduct_2", 1, 11),
        ("viaduct_2", 2, 12),
        ("sim/worlds/skewed_6.yaml", 1, 11),
        ("sim/worlds/skewed_6.yaml", 2, 12),
    ]
    assert plan[3].out_dir == str(tmp_path / "runs" / "skewed_6" / "attempt-2")
    with pytest.raises(ValueError, match="attempts"):
        plan_attempts(EvalConfig(worlds=("viaduct_2",), attempts=0))


def test_parallel_missions_get_one_thread_each_unless_they_say_otherwise(tmp_path):
    from executive.evaluation.evaluate import one_thread_each

    cfg = EvalConfig(worlds=("viaduct_2",), attempts=2, out=tmp_path, options={"width": 320})
    plan = one_thread_each(plan_attempts(cfg))
    assert [a.options for a in plan] == [{"width": 320, "threads": 1}] * 2
    own = plan_attempts(EvalConfig(worlds=("viaduct_2",), attempts=1, options={"threads": 2}))
    assert one_thread_each(own)[0].options == {"threads": 2}


def test_campaign_in_two_processes_gives_hand_computed_tables(tmp_path):
    cfg = EvalConfig(worlds=("viaduct_2",), attempts=2, out=tmp_path, jobs=2)
    err = io.StringIO()
    results = evaluate(cfg, runner=fake_runner, stream=err, command="bridge-inspect eval ...")
    assert err.getvalue().count("eval [") == 2 and "2/2" in err.getvalue()
    w = results["worlds"]["viaduct_2"]
    # low (25 cm): seed 1 -> C1 {f0}, C2 {f2}; seed 2 -> C1 {f0, f2}  => C1 3/8, C2 1/8
    # high (50 cm): seed 1 -> C1 {f0, f1}, C2 {f2}; seed 2 -> C1 {f0, f2, f3} => C1 5/8, C2 1/8
    assert w["table5"]["low"] == [0.375, 0.125]
    assert w["table5"]["high"] == [0.625, 0.125]
    assert w["table5"]["counts"]["low"] == [[1, 1], [2, 0]]
    # Table 1 from ticks: the belief is the truth shifted by the start pose -> zero error
    assert w["table1"]["ate_rmse_m"] == pytest.approx(0.0, abs=1e-9)
    assert w["table1"]["ate_rmse_unaligned_m"] == pytest.approx(0.0, abs=1e-9)
    # Table 2: 0, 2 and 10 cm from the face
    assert w["table2"]["mean_m"] == pytest.approx(0.04)
    assert w["table2"]["within_5cm"] == pytest.approx(2 / 3)
    # Table 3 pools the confusion matrices: column 170/200, beam 100/100
    assert w["table3"]["pixel_accuracy"]["column"] == pytest.approx(0.85)
    assert w["table3"]["pixel_accuracy"]["beam"] == pytest.approx(1.0)
    # Table 4: means over ticks, then over runs
    assert w["table4"]["segmentation_ms"] == pytest.approx(10.0)
    assert w["table4"]["seg_plus_slam_ms"] == pytest.approx(31.5)
    m = w["mission"]
    assert m["real_time_factor"] == pytest.approx((2.0 + 1.0) / 2)
    assert m["collisions"] == pytest.approx(0.5)
    from sim.world import load_world, true_face_goals

    world = load_world("viaduct_2")
    lb = kinematic_lower_bound(START, true_face_goals(world, 1.0), 0.22, 2.84)["time_s"]
    assert m["lower_bound_s"] == pytest.approx(lb)
    assert m["time_over_bound"] == pytest.approx(200.0 / lb)
    assert 8 * 1.0 / 0.22 < lb < 200.0  # at least the 8 metres between the goal rows
    # inspection coverage of the 8 true faces (1 x 3.1 m, floor to cap, 5 cm cells: 20 x 62).
    # Every fake capture looks along +x, so only the -x faces (f2) are in view: seed 1's C2 f2
    # with the camera (0.04 m ahead of the base) 0.96 m off, seed 2's C1 f2 0.76 m off. A level
    # 640x480 camera 0.2 m up (f = 554.3 px, 2 px margin) sees the face up to
    # 0.2 + d 237.5 / 554.3 and across +-d 317.5 / 554.3 m, all at <= 2 mm/px; a cell counts
    # where its centre is in view
    c1, c2 = (r["coverage"] for r in w["runs"])
    assert (c1["images"], c2["images"]) == (3, 4) and c1["faces"] == c2["faces"] == 8
    for c, d in ((c1, 0.96), (c2, 0.76)):
        rows = math.floor((0.2 + d * 237.5 / 554.26) / 0.05 + 0.5)
        cols = min(20, 2 * math.floor(d * 317.5 / 554.26 / 0.05 + 0.5))
        assert c["covered_area_share"] == pytest.approx(rows * cols / (62 * 20) / 8, abs=1e-4)
        assert c["covered_min"] == 0.0 and c["faces_at_95"] == 0
    assert w["coverage"]["covered_area_share"] == pytest.approx(
        (c1["covered_area_share"] + c2["covered_area_share"]) / 2
    )
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["worlds"]["viaduct_2"]["table5"]["high"] == [0.625, 0.125]
    md = (tmp_path / "results.md").read_text()
    assert "| 1 | 37.5 % | 70.0 % | 62.5 % | 100.0 % |" in md
    assert "bridge-inspect eval ..." in md
    assert "Inspection coverage of the 8 true faces" in md
    assert f"| attempt-1 | 3 | {100 * c1['covered_area_share']:.1f} % | 0.0 % | 0 of 8 |" in md


def test_a_crashed_attempt_counts_as_nothing_captured(tmp_path):
    cfg = EvalConfig(worlds=("viaduct_2",), attempts=2, out=tmp_path, jobs=1)
    results = evaluate(cfg, runner=crashing_runner, stream=io.StringIO())
    w = results["worlds"]["viaduct_2"]
    assert w["finished"] == 1 and len(w["failed"]) == 1
    # only seed 1's captures, averaged over both attempts: C1 1/8, C2 1/8 (low)
    assert w["table5"]["low"] == [0.125, 0.125]
    assert results["campaign"]["crashed"][0]["error"].startswith("RuntimeError")


def test_missing_figures_are_reported_not_invented(tmp_path):
    d = tmp_path / "runs" / "viaduct_2" / "attempt-1"
    d.mkdir(parents=True)
    (d / "summary.json").write_text(
        json.dumps({"world": "viaduct_2", "standoff_m": 1.0, "outcome": "timeout"})
    )
    w = score_runs(tmp_path, ["viaduct_2"], (0.25, 0.5))["worlds"]["viaduct_2"]
    assert w["table5"]["low"] == [0.0, 0.0]
    assert w["table1"]["ate_rmse_m"] is None and w["table3"] is None
    assert w["table4"]["tick_ms"] is None
    assert w["runs"][0]["coverage"] is None and w["coverage"]["covered_area_share"] is None
    missing = w["runs"][0]["missing"]
    assert {"table1", "table2", "table3", "table4"} <= set(missing)
    with pytest.raises(FileNotFoundError, match="attempt"):
        score_runs(tmp_path, ["viaduct_6"], (0.25, 0.5))


def test_progress_bar_lines():
    out = io.StringIO()
    p = Progress(4, out, width=8)
    p.update("a #1: complete")
    assert out.getvalue().startswith("eval [##------] 1/4  a #1: complete")
    assert math.isfinite(p.t0)


@pytest.mark.slow
def test_campaign_on_a_local_ray_instance(tmp_path, local_ray):
    # Ray's workers import this module (tests.executive.evaluation...) to unpickle fake_runner:
    # the checkout is on their path without the test adding it
    cfg = EvalConfig(worlds=("viaduct_2",), attempts=2, out=tmp_path, ray_address="local")
    err = io.StringIO()
    results = evaluate(cfg, runner=fake_runner, stream=err)
    assert "2/2" in err.getvalue() and "crashed" not in err.getvalue()
    assert results["worlds"]["viaduct_2"]["table5"]["low"] == [0.375, 0.125]
    assert results["campaign"]["ray"] == "local"


def test_finished_runs_are_never_overwritten(tmp_path):
    cfg = EvalConfig(worlds=("viaduct_2",), attempts=2, out=tmp_path)
    evaluate(cfg, runner=fake_runner, stream=io.StringIO())
    with pytest.raises(ValueError, match="attempt-1 holds a finished mission"):
        evaluate(cfg, runner=fake_runner, stream=io.StringIO())
    # a campaign cut short: attempt 2 never wrote its summary
    (tmp_path / "runs" / "viaduct_2" / "attempt-2" / "summary.json").unlink()
    resumed = EvalConfig(worlds=("viaduct_2",), attempts=2, out=tmp_path, skip_done=True)
    err = io.StringIO()
    results = evaluate(resumed, runner=fake_runner, stream=err)
    assert "1/1" in err.getvalue()  # only attempt 2 ran again
    assert (tmp_path / "runs" / "viaduct_2" / "attempt-2.incomplete-1").is_dir()
    assert results["worlds"]["viaduct_2"]["table5"]["low"] == [0.375, 0.125]


@pytest.mark.slow
def test_a_real_short_mission_is_scored(tmp_path):
    pytest.importorskip("executive.mission.runner")
    options = {"segmenter": "oracle", "max_sim_time_s": 2.0, "width": 160, "height": 120}
    cfg = EvalConfig(worlds=("viaduct_2",), attempts=1, out=tmp_path, options=options)
    results = evaluate(cfg, stream=io.StringIO())
    assert results["campaign"]["crashed"] == []
    w = results["worlds"]["viaduct_2"]
    run = w["runs"][0]
    assert run["mission"]["outcome"] == "timeout"
    assert run["mission"]["sim_time_s"] == pytest.approx(2.0, abs=0.15)
    assert run["table4"]["tick_ms"] is not None and run["table4"]["tick_ms"] > 0
    assert w["table3"] is not None and w["segmenters"] == ["oracle"]
    assert w["table3"]["pixel_accuracy"]["column"] in (None, 1.0)  # oracle labels are the truth
    assert len(w["table5"]["low"]) == 2


def test_rescoring_keeps_the_campaign_that_made_the_runs(tmp_path):
    cfg = EvalConfig(worlds=("viaduct_2",), attempts=1, out=tmp_path)
    first = evaluate(cfg, runner=fake_runner, stream=io.StringIO(), command="eval A")
    again = evaluate(cfg, run=False, command="eval A --rescore")
    assert again["campaign"]["command"] == "eval A"
    assert again["campaign"]["wall_time_s"] == pytest.approx(first["campaign"]["wall_time_s"])
    assert again["campaign"]["rescored_with"] == "eval A --rescore"
