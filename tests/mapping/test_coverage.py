"""mapping.coverage: face coverage and GSD against hand-computed pinhole geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from mapping.coverage import (
    CaptureView,
    CoverageParams,
    FaceSurface,
    box_faces,
    camera_pose_on_floor,
    face_coverage,
    summarise,
    view_gsd,
)
from robots.spec import CameraMount

K = CameraIntrinsics.from_hfov(640, 480, math.radians(60.0))
F = 320.0 / math.tan(math.radians(30.0))  # 554.26 px
MOUNT = CameraMount(x_m=0.0, y_m=0.0, z_m=0.2, pitch_rad=0.0).T_base_cam()


def _face(height: float = 3.1) -> FaceSurface:
    # face 0 of a 1 m column at the origin: the plane x = 0.5, normal +x
    return FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 1.0, 0.0, height)


def _view(standoff: float, tilt: float = 0.0) -> CaptureView:
    T = camera_pose_on_floor(0.5 + standoff, 0.0, math.pi, MOUNT, tilt_rad=tilt)
    return CaptureView(T, K)


def test_straight_on_gsd_is_range_over_focal_length_everywhere_on_a_parallel_plane():
    face = _face()
    xyz, _ = face.cells(0.05)
    visible, gsd, angle = view_gsd(xyz, face.normal_xy, _view(1.0).T_cam, K)
    # a pinhole maps a parallel plane by a similarity: every pixel covers d / f
    np.testing.assert_allclose(gsd[visible], 1.0 / F, rtol=1e-9)
    # the view angle is the angle off the optical axis, which meets the face at (0, 0.2)
    r = np.hypot(xyz[:, 1], xyz[:, 2] - 0.2)
    np.testing.assert_allclose(angle[visible], np.arctan(r[visible] / 1.0), rtol=1e-9)
    assert not visible[xyz[:, 2] > 0.2 + 240 / F].any()


def test_level_camera_at_one_metre_covers_the_bottom_fifth_of_a_3_1_m_face():
    cov = face_coverage(_face(), [_view(1.0)], CoverageParams(cell_m=0.05))
    # in frame up to 0.2 + 240 / f = 0.633 m: cell rows centred at 0.025 ... 0.625 -> 13 of 62
    assert cov.covered == pytest.approx(13 / 62)
    assert cov.covered_top_m == pytest.approx(0.65)
    assert cov.gsd_min_m == pytest.approx(1.0 / F)
    # the bottom metre at 1 mm/px needs a stand-off under 0.55 m: none of it here
    assert cov.fine_covered == 0.0
    assert cov.n_views == 1


def test_too_far_is_seen_but_not_inspection_grade():
    cov = face_coverage(_face(), [_view(1.2)])  # 1.2 / 554 = 2.17 mm > 2 mm
    assert cov.covered == 0.0
    assert cov.covered_any > 0.2
    assert cov.gsd_min_m == pytest.approx(1.2 / F)


def test_tilted_view_stretches_the_footprint_by_the_view_angle():
    tilt = math.radians(30.0)
    T = _view(1.0, tilt).T_cam
    h = 0.2 + math.tan(tilt)  # where the optical axis meets the face
    visible, gsd, angle = view_gsd(np.array([[0.5, 0.0, h]]), (1.0, 0.0), T, K)
    assert visible[0]
    d = 1.0 / math.cos(tilt)
    # vertical side d / (f cos theta) is the longer one (horizontal is d / f)
    assert gsd[0] == pytest.approx(d / (F * math.cos(tilt)), rel=1e-9)
    assert angle[0] == pytest.approx(tilt)


def test_back_side_and_behind_the_camera_are_not_visible():
    face = _face()
    inside = CaptureView(camera_pose_on_floor(0.2, 0.0, 0.0, MOUNT), K)  # inside, facing +x
    behind = CaptureView(camera_pose_on_floor(1.5, 0.0, 0.0, MOUNT), K)  # facing away
    cov = face_coverage(face, [inside, behind])
    assert cov.covered_any == 0.0 and cov.n_views == 0
    assert math.isnan(cov.gsd_min_m)


def test_unsharp_views_do_not_count_and_views_add_up():
    face = _face(1.0)
    low = _view(0.5)
    high = CaptureView(camera_pose_on_floor(1.0, 0.0, math.pi, MOUNT, math.radians(20)), K)
    blurred = CaptureView(low.T_cam, K, sharp=False)
    assert face_coverage(face, [blurred]).covered == 0.0
    a = face_coverage(face, [low]).covered
    b = face_coverage(face, [high]).covered
    both = face_coverage(face, [low, high]).covered
    assert both >= max(a, b) and both <= a + b + 1e-9
    assert face_coverage(face, [low]).fine_covered > 0.0  # 0.5 m: 0.9 mm/px


def test_box_faces_follow_the_column_axes():
    faces = box_faces("P1", (2.0, 1.0), (1.6, 0.8), math.radians(20.0), 3.0)
    assert [f.face for f in faces] == [0, 1, 2, 3]
    np.testing.assert_allclose([f.width_m for f in faces], [0.8, 1.6, 0.8, 1.6])
    n0 = np.array(faces[0].normal_xy)
    np.testing.assert_allclose(n0, [math.cos(math.radians(20)), math.sin(math.radians(20))])
    np.testing.assert_allclose(np.array(faces[0].center_xy), np.array([2.0, 1.0]) + 0.8 * n0)
    assert faces[2].area_m2 == pytest.approx(0.8 * 3.0)


def test_tilt_turns_the_optical_axis_up():
    T = camera_pose_on_floor(0.0, 0.0, 0.0, MOUNT, tilt_rad=math.radians(30))
    axis = T[:3, 2]
    np.testing.assert_allclose(
        axis, [math.cos(math.radians(30)), 0.0, math.sin(math.radians(30))], atol=1e-12
    )


def test_summary_weighs_by_area():
    faces = [_face(1.0), FaceSurface("C1", 1, (0.0, 0.5), (0.0, 1.0), 1.0, 0.0, 3.0)]
    covs = [face_coverage(faces[0], [_view(0.5)]), face_coverage(faces[1], [])]
    s = summarise(covs)
    assert s["faces"] == 2
    assert s["covered_area_share"] == pytest.approx(covs[0].covered * 1.0 / 4.0, abs=1e-4)
    assert s["covered_min"] == 0.0


def test_true_faces_of_viaduct_2_stop_under_the_cap_beam():
    from executive.report.coverage import true_faces
    from sim.world import load_world

    faces = true_faces(load_world("viaduct_2"))
    assert len(faces) == 8
    # soffit 4.0 m, a 0.9 m deep cross beam over both columns: faces 3.1 m high
    np.testing.assert_allclose([f.height_m for f in faces], 3.1)
    np.testing.assert_allclose([f.width_m for f in faces], 1.0)


def test_a_run_folder_is_scored_from_its_capture_records(tmp_path):
    import json

    from executive.report.coverage import score_run
    from sim.world import load_world, true_face_goals

    world = load_world("viaduct_2")
    goals = true_face_goals(world, 1.0)
    with open(tmp_path / "captures.jsonl", "w") as f:
        for g in goals:  # one level image per face from its 1 m goal, as old records hold it
            rec = {"column": g.column_index, "face": g.face, "pose_world": [g.x, g.y, g.yaw]}
            f.write(json.dumps(rec) + "\n")
    (tmp_path / "summary.json").write_text(json.dumps({"world": "viaduct_2"}))
    scored = score_run(tmp_path)
    # the burger's camera sits 0.2 m up and 4 cm ahead of the base: 0.96 m from the face, in frame
    # up to 0.2 + 0.96 * 240 / f = 0.616 m: rows centred 0.025 ... 0.575, 12 of 62, full width
    covered = [face["covered"] for face in scored["faces"]]
    np.testing.assert_allclose(covered, 12 / 62, atol=1e-4)
    assert scored["total"]["faces_at_95"] == 0
    assert scored["images"] == 8
