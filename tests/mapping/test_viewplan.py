"""mapping.viewplan: views that tile a face, and honest reports of what cannot be reached."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from mapping.coverage import CoverageParams, FaceSurface, face_coverage
from mapping.viewplan import (
    ViewPlanParams,
    base_pose,
    lifted,
    plan_face,
    plan_views_as_captures,
    unreachable_text,
)
from robots.spec import CameraMount, TurtleBot3Spec

K640 = CameraIntrinsics.from_hfov(640, 480, math.radians(60.0))
K1080 = CameraIntrinsics.from_hfov(1920, 1080, math.radians(69.0))
MOUNT = CameraMount(x_m=0.04, y_m=0.0, z_m=0.2).T_base_cam()
FACE = FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 1.0, 0.0, 3.1)


def test_base_pose_faces_the_face_with_the_camera_at_the_standoff():
    x, y, yaw = base_pose(FACE, 1.0, 0.25, mount_x_m=0.04)
    # camera 1 m from the plane x = 0.5 -> base 1.04 m out; facing -x; a positive lateral offset
    # is to the viewer's left, which is -y when looking along -x
    assert x == pytest.approx(0.5 + 1.04)
    assert y == pytest.approx(-0.25)
    assert (math.cos(yaw), math.sin(yaw)) == pytest.approx((-1.0, 0.0))


def test_a_small_face_within_one_image_takes_one_view():
    small = FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 0.4, 0.0, 0.5)
    # 2 mm/px over the whole face (no 1 mm band: a 0.2 m high camera at <= 0.55 m sees only
    # up to 0.44 m of it)
    plan = plan_face(small, K640, MOUNT, ViewPlanParams(fine_band=False), CoverageParams())
    assert len(plan.views) == 1
    assert plan.predicted_coverage == pytest.approx(1.0)
    assert plan.reason == "" and plan.unreachable == 0.0


def test_without_a_tilt_head_the_plan_reports_the_height_the_optics_reach():
    cp = CoverageParams()
    plan = plan_face(FACE, K640, MOUNT, ViewPlanParams(fine_band=False), cp)
    # level camera 0.2 m up; 2 mm/px needs d <= 2 mm * 554 px = 1.11 m, so the top in frame is
    # at most 0.2 + 1.1 * 240 / 554 = 0.68 m: the rest of the 3.1 m face is out of reach
    assert plan.reason == "above the optics' reach"
    assert 0.6 <= plan.unreachable_above_m <= 0.7
    assert plan.predicted_coverage == pytest.approx(1.0 - plan.unreachable, abs=1e-9)
    assert plan.predicted_coverage < 0.25


def test_a_tilt_head_and_the_full_colour_stream_reach_higher_and_the_plan_scores_as_predicted():
    cp = CoverageParams()
    level = plan_face(FACE, K1080, MOUNT, ViewPlanParams(standoff_max_m=2.0), cp)
    tilt = plan_face(
        FACE, K1080, MOUNT, ViewPlanParams(tilt_max_rad=math.radians(60), standoff_max_m=2.0), cp
    )
    assert tilt.unreachable_above_m > level.unreachable_above_m + 0.3
    cov = face_coverage(FACE, plan_views_as_captures(tilt, K1080, MOUNT), cp)
    # the bottom metre at 1 mm/px, the rest at 2 mm/px where the optics allow
    assert cov.fine_covered >= 0.95
    assert cov.covered >= tilt.predicted_coverage - 1e-9
    # every view is at a distinct (pose, tilt) and the poses are few (tilt steps are cheap)
    keys = {(v.x, v.y, v.tilt_rad) for v in tilt.views}
    assert len(keys) == len(tilt.views)
    assert len(tilt.poses()) <= len(tilt.views)


def test_blocked_poses_are_not_used_and_reported():
    cp = CoverageParams()
    small = FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 0.4, 0.0, 0.5)
    pp = ViewPlanParams(fine_band=False)
    plan = plan_face(small, K640, MOUNT, pp, cp, is_free=lambda x, y: False)
    assert plan.views == ()
    assert plan.reason == "blocked"
    assert plan.blocked == pytest.approx(1.0)
    near_only = plan_face(small, K640, MOUNT, pp, cp, is_free=lambda x, y: x < 1.3)
    assert near_only.views and all(v.x < 1.3 for v in near_only.views)


def test_neighbouring_views_overlap():
    cp = CoverageParams(fine_gsd_m=0.002)
    wide = FaceSurface("P", 1, (0.0, 1.0), (0.0, 1.0), 2.0, 0.0, 0.6)
    plan = plan_face(wide, K640, MOUNT, ViewPlanParams(standoff_max_m=0.6, overlap=0.3), cp)
    assert len(plan.views) >= 2
    caps = plan_views_as_captures(plan, K640, MOUNT)
    masks = [face_coverage(wide, [c], cp).mask for c in caps]
    overlaps = [np.logical_and(a, b).sum() for a, b in zip(masks, masks[1:])]
    assert all(o > 0 for o in overlaps)


def test_a_replan_with_taken_views_adds_only_what_the_rest_of_a_taller_face_needs():
    cp = CoverageParams()
    pp = ViewPlanParams(tilt_max_rad=math.radians(60), standoff_max_m=2.0)
    low = FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 1.0, 0.0, 1.6)  # the column points' top
    first = plan_face(low, K1080, MOUNT, pp, cp)
    taken = list(first.views[: len(first.views) // 2 + 1])
    fresh = plan_face(FACE, K1080, MOUNT, pp, cp)
    again = plan_face(FACE, K1080, MOUNT, pp, cp, taken=taken)
    # the re-plan leaves out what the taken views already image ...
    assert 0 < len(again.views) < len(fresh.views)
    assert not {(v.x, v.y, v.tilt_rad) for v in again.views} & {
        (v.x, v.y, v.tilt_rad) for v in taken
    }
    # ... and the taken views plus the new ones cover the taller face as a fresh plan would
    K = K1080
    both = plan_views_as_captures(again, K, MOUNT) + [
        c for c in plan_views_as_captures(first, K, MOUNT)[: len(taken)]
    ]
    cov = face_coverage(FACE, both, cp)
    assert cov.covered >= again.predicted_coverage - 1e-9
    assert again.predicted_coverage >= fresh.predicted_coverage - 0.02
    # taken views seed the plan: with none, it is the fresh plan
    assert plan_face(FACE, K1080, MOUNT, pp, cp, taken=()).views == fresh.views


def test_a_camera_on_a_mast_images_a_3_1_m_face_higher_and_needs_to_tilt_down_for_its_foot():
    # the 1920x1080 stream on a tilt head, coarse grids to keep the test quick
    cp = CoverageParams(cell_m=0.1)
    params = ViewPlanParams(
        tilt_max_rad=math.radians(60),
        tilt_step_rad=math.radians(10),
        standoff_max_m=2.0,
        standoff_step_m=0.2,
        fine_band=False,
    )
    face = FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 0.5, 0.0, 3.1)
    mast = TurtleBot3Spec.burger().with_mast(1.0).T_base_inspection()
    assert mast[2, 3] == pytest.approx(1.2)
    low = plan_face(face, K1080, MOUNT, params, cp)
    high = plan_face(face, K1080, mast, params, cp)
    # 2 mm/px along the face's worst direction needs range^2 / distance <= 2 mm * f = 2.79 m
    # on the optical axis (f = 960 / tan 34.5 deg = 1398 px): at most 1.4 m above the camera
    # there, ~1.55 m off-axis. So the 0.2 m camera stops near 1.75 m, the 1.2 m one near 2.75 m
    assert low.reached_m[0] == 0.0 and 1.6 <= low.reached_m[1] <= 1.9
    assert low.reason == "above the optics' reach"
    assert 2.6 <= high.reached_m[1] <= 2.9
    # ... but a level-or-up camera 1.2 m high sees at most 2.0 m x tan(21.1 deg) = 0.77 m below
    # itself from the farthest stand-off (half the 42.3 deg vertical field of view): the foot
    # of the face is lost
    assert 0.35 <= high.reached_m[0] <= 0.5
    assert high.reason == "above and below the optics' reach"
    low_cov = face_coverage(face, plan_views_as_captures(low, K1080, MOUNT), cp).covered
    high_cov = face_coverage(face, plan_views_as_captures(high, K1080, mast), cp).covered
    assert low_cov == pytest.approx(low.reached_m[1] / 3.1, abs=0.04)
    assert high_cov == pytest.approx((high.reached_m[1] - high.reached_m[0]) / 3.1, abs=0.04)
    assert high_cov > low_cov + 0.1
    # a head that also tilts 30 deg down images the foot from the mast: the whole 0-2.75 m
    down = dataclasses.replace(params, tilt_min_rad=math.radians(-30))
    both = plan_face(face, K1080, mast, down, cp)
    assert both.reached_m[0] == 0.0 and 2.6 <= both.reached_m[1] <= 2.9
    assert both.reason == "above the optics' reach"
    both_cov = face_coverage(face, plan_views_as_captures(both, K1080, mast), cp).covered
    assert both_cov > high_cov + 0.1


def test_a_1_35_m_mast_and_a_head_tilting_30_deg_down_reach_the_whole_3_1_m_face():
    # the inspection camera 0.2 + 1.35 = 1.55 m up on a -30..60 deg head (the coverage model's
    # 100 % row); coarse grids keep the test quick
    cp = CoverageParams(cell_m=0.1)
    params = ViewPlanParams(
        tilt_min_rad=math.radians(-30),
        tilt_max_rad=math.radians(60),
        tilt_step_rad=math.radians(10),
        standoff_max_m=2.0,
        standoff_step_m=0.2,
        fine_band=False,
    )
    spec = TurtleBot3Spec.burger().with_mast(1.35)
    face = FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 0.5, 0.0, 3.1)
    T = spec.T_base_inspection()
    assert T[2, 3] == pytest.approx(1.55)
    plan = plan_face(face, K1080, T, params, cp)
    assert plan.reached_m == pytest.approx((0.0, 3.1))
    assert plan.reason == "" and plan.unreachable == 0.0
    assert plan.predicted_coverage == pytest.approx(1.0)
    # the foot takes a downward tilt: from 2 m it lies atan(1.55 / 2) = 37.8 deg below the
    # camera, past the level view's half field of view (21.1 deg): at least 16.7 deg down
    assert min(v.tilt_rad for v in plan.views) < math.radians(-16.7)
    cov = face_coverage(face, plan_views_as_captures(plan, K1080, T), cp)
    assert cov.covered == pytest.approx(1.0)
    # the perception camera's mount (0.2 m) would plan a different, lower-reaching face
    low = plan_face(face, K1080, spec.T_base_cam(), params, cp)
    assert low.reached_m[1] < 2.0


def test_the_unreachable_share_is_put_where_it_is():
    assert unreachable_text(0.0, "", (0.0, 3.1)) == ""
    assert unreachable_text(0.435, "above the optics' reach", (0.0, 1.75)) == "44 % above 1.75 m"
    assert unreachable_text(0.12, "below the optics' reach", (0.35, 3.1)) == "12 % below 0.35 m"
    assert (
        unreachable_text(0.26, "above and below the optics' reach", (0.45, 2.75))
        == "26 % outside 0.45-2.75 m"
    )
    assert unreachable_text(1.0, "above the optics' reach", (0.0, 0.0)) == "100 % (none imaged)"
    # an older record without reached_m
    assert unreachable_text(0.3, "above the optics' reach", None, 2.2) == "30 % above 2.20 m"


def test_a_camera_lift_images_the_whole_face_and_its_bottom_metre_at_the_fine_gsd():
    # one camera height cannot do both (0.2 m: the fine band but not the cap; 1.55 m: the cap
    # but not the fine band); a lift from 0.2 m to 1.55 m plans each part at its own height
    cp = CoverageParams(cell_m=0.1)
    params = ViewPlanParams(
        tilt_min_rad=math.radians(-10),
        tilt_max_rad=math.radians(60),
        tilt_step_rad=math.radians(10),
        standoff_max_m=2.0,
        standoff_step_m=0.2,
    )
    face = FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 1.0, 0.0, 3.1)
    T = TurtleBot3Spec.burger().with_lift().T_base_inspection()
    low = plan_face(face, K1080, T, params, cp)
    high = plan_face(face, K1080, lifted(T, 1.35), params, cp)
    # the shipped head's -10 deg: from 0.2 m up to about 1.8 m, from 1.55 m down to 0.3 m
    assert low.predicted_coverage < 0.7 and low.predicted_fine >= 0.95
    assert high.reason == "below the optics' reach" and high.reached_m[0] == pytest.approx(0.3)
    assert high.predicted_fine < 0.5
    both = plan_face(face, K1080, T, dataclasses.replace(params, lifts_m=(0.0, 1.35)), cp)
    assert both.predicted_coverage == pytest.approx(1.0) and both.predicted_fine >= 0.95
    assert both.reason == ""
    assert {v.lift_m for v in both.views} == {0.0, 1.35}
    # the plan scores as predicted, each view from its own height
    cov = face_coverage(face, plan_views_as_captures(both, K1080, T), cp)
    assert cov.covered == pytest.approx(both.predicted_coverage)
    assert cov.fine_covered == pytest.approx(both.predicted_fine)


def _seen_above_top(face: FaceSurface, plan, K: CameraIntrinsics, T: np.ndarray) -> float:
    """How far above ``face``'s top the plan's highest image reaches on the face's centre line
    (the whole image, no margin: what the depth of a view shows)."""
    from mapping.coverage import camera_pose_on_floor, view_gsd

    zs = np.arange(0.0, 5.0, 0.01)
    line = np.stack([np.full_like(zs, face.center_xy[0]), np.zeros_like(zs), zs], axis=1)
    best = 0.0
    for v in plan.views:
        Tc = camera_pose_on_floor(v.x, v.y, v.yaw, lifted(T, v.lift_m), tilt_rad=v.tilt_rad)
        visible = view_gsd(line, face.normal_xy, Tc, K, 0.0)[0]
        best = max(best, float(zs[visible].max()))
    return best - face.z1_m


def test_a_plan_asked_to_look_past_the_top_has_a_view_that_shows_the_face_above_it():
    # a face planned to a cap misread at 1.75 m: its views planned to the top with a 20 px
    # margin show 3 cm above it, short of the 5 cm MeasureFace needs to see the face go on
    cp = CoverageParams(cell_m=0.1, margin_px=20.0)
    params = ViewPlanParams(
        lifts_m=(0.0, 1.35),
        standoff_max_m=2.0,
        standoff_step_m=0.2,
        tilt_min_rad=math.radians(-10),
        tilt_max_rad=math.radians(60),
        tilt_step_rad=math.radians(10),
    )
    T = TurtleBot3Spec.burger().with_lift().T_base_inspection()
    face = FaceSurface("C1", 0, (0.5, 0.0), (1.0, 0.0), 1.0, 0.0, 1.75)
    plain = plan_face(face, K1080, T, params, cp)
    assert _seen_above_top(face, plain, K1080, T) < 0.05
    past = plan_face(face, K1080, T, dataclasses.replace(params, look_past_m=0.08), cp)
    assert _seen_above_top(face, past, K1080, T) >= 0.08
    # the strip is no part of the face: the same coverage promised, nothing unreachable
    assert past.predicted_coverage == pytest.approx(plain.predicted_coverage)
    assert past.predicted_fine >= plain.predicted_fine - 1e-9 and past.reason == ""
    assert len(past.views) <= len(plain.views) + 1
