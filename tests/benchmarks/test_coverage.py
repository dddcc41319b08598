"""benchmarks.coverage: one plan per face shape moved onto each face scores as planning each
face itself; a mast set-up raises the camera; published run rows are carried over."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from benchmarks import coverage as B
from core.camera import CameraIntrinsics
from mapping.coverage import CoverageParams, FaceSurface, face_coverage
from mapping.viewplan import ViewPlanParams, plan_face, plan_views_as_captures
from robots.spec import TurtleBot3Spec

K = CameraIntrinsics.from_hfov(1920, 1080, math.radians(69.0))


def test_a_shape_plan_moved_onto_each_face_is_that_faces_own_plan() -> None:
    cp = CoverageParams(cell_m=0.1)
    params = ViewPlanParams(
        tilt_max_rad=math.radians(60), tilt_step_rad=math.radians(15), standoff_step_m=0.2
    )
    T = TurtleBot3Spec.burger().with_mast(0.6).camera.T_base_cam()
    s = math.sqrt(0.5)
    faces = [
        FaceSurface("A", 0, (3.5, -2.0), (1.0, 0.0), 1.0, 0.0, 2.5),
        FaceSurface("A", 1, (3.0, -1.5), (0.0, 1.0), 1.0, 0.0, 2.5),
        FaceSurface("B", 2, (-1.0, 4.0), (-s, s), 1.0, 0.0, 2.5),
    ]
    plans, _, shapes = B.plan_faces(faces, K, T, params, cp)
    assert shapes == 1
    for f, moved in zip(faces, plans):
        own = plan_face(f, K, T, params, cp)
        assert (moved.column, moved.face) == (f.column, f.face)
        assert len(moved.views) == len(own.views)
        for a, b in zip(moved.views, own.views):
            assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=1e-9)
            assert math.remainder(a.yaw - b.yaw, math.tau) == pytest.approx(0.0, abs=1e-9)
            assert a.tilt_rad == pytest.approx(b.tilt_rad)
        got = face_coverage(f, plan_views_as_captures(moved, K, T), cp).covered
        assert got == pytest.approx(own.predicted_coverage, abs=1e-9)
        assert moved.reached_m == own.reached_m


def test_the_mast_set_ups_raise_the_camera_and_name_their_tilt() -> None:
    masts = {s.name: s for s in B.setups() if s.mast_m > 0}
    assert "1920x1080 tilt 0-60 deg, 1 m mast" in masts
    down = masts["1920x1080 tilt -30 to 60 deg, 1.35 m mast"]
    assert down.plan.tilt_min_rad == pytest.approx(math.radians(-30))
    assert down.mast_m == 1.35
    mount = TurtleBot3Spec.burger().with_mast(down.mast_m).inspection_mount
    assert mount.z_m == pytest.approx(1.55)


def test_kept_runs_carry_the_published_rows_not_scored_again(tmp_path: Path) -> None:
    published = {
        "provenance": {"commit": "abc123"},
        "runs": [{"run": "old", "images": 3}, {"run": "again", "images": 1}],
    }
    path = tmp_path / "coverage.json"
    path.write_text(json.dumps(published))
    kept = B.kept_runs(path, [{"run": "again", "images": 9}])
    assert kept == [{"run": "old", "images": 3, "scored_at": "abc123"}]
    assert B.kept_runs(tmp_path / "missing.json", []) == []
    # a row carried twice keeps the commit it was first scored at
    path.write_text(json.dumps({"provenance": {"commit": "later"}, "runs": kept}))
    assert B.kept_runs(path, [])[0]["scored_at"] == "abc123"


def test_the_lift_set_ups_plan_two_heights_and_their_runs_bound_the_lift(tmp_path: Path) -> None:
    lifts = {s.name: s for s in B.setups() if s.lift_m > 0}
    shipped = lifts["1920x1080 tilt -10 to 60 deg, lift 0-1.35 m"]
    assert shipped.plan.lifts_m == (0.0, 1.35) and shipped.mast_m == 0.0
    assert B._camera_z({"camera_z_m": 0.2, "lift_m": 1.35}) == "0.20-1.55 m"
    # a run's bound adds the lift's travel between its images in the order taken: 0 -> 1.35 ->
    # 1.35 -> 0 is 2.7 m at 0.2 m/s, 13.5 s
    run = tmp_path / "camp" / "runs" / "viaduct_2" / "attempt-3"
    run.mkdir(parents=True)
    (run / "summary.json").write_text(json.dumps({"world": "viaduct_2", "outcome": "completed"}))
    recs = [{"lift_m": h, "tilt_rad": 0.0} for h in (1.35, 1.35, 0.0)]
    (run / "captures.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    fig = B.plan_figures(run)
    assert fig["bound_lift_s"] == pytest.approx(13.5) and fig["bound_s"] == pytest.approx(13.5)
    assert B._folder_name(run) == "camp/attempt-3"
