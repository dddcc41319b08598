"""MeasureFace: a face's plan moved to where the mast camera's depth sees the face (its plane,
its ends, its top), and the rest of its views re-planned from there."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.capture import MIN_FACE_AGREE
from behaviors.testing import build
from behaviors.viewing import (
    FaceMeasure,
    FaceViews,
    MeasureFace,
    _structure_still_at,
    measure_face,
    moved_face,
)
from behaviors.world_model import Target
from mapping.coverage import FaceSurface
from mapping.face_offset import FacePlane
from perception.image_quality import face_in_depth
from tests.behaviors.test_viewing_height import (
    MastRobot,
    mast_mission,
    plan_from_afar,
    run_planner,
    stand_at,
)
from tests.mapping.test_dense_overhead import CAP_Z, COLUMN_XY, render_depth

TRUE_FACE_X = COLUMN_XY[0] - 0.5
"""The column's -x face (face 2), the one the robot stands in front of."""


def tilt_to(robot: MastRobot, tilt_deg: float) -> None:
    robot.tilt = robot.tilt_cmd = math.radians(tilt_deg)


def measure(wm, views: FaceViews) -> MeasureFace:
    py_trees.blackboard.Blackboard.set("/views", views)
    node = build(MeasureFace, views="{views}")
    node.setup(services=wm.services)
    node.tick_once()
    assert node.status is Status.SUCCESS
    return node


def agree(robot: MastRobot, wm, f: FaceSurface) -> float:
    """What the capture's depth check (``face_in_depth``) says of ``f`` from where the robot is."""
    depth, K = robot.capture_depth()
    T = wm.perception.pose.T() @ robot.T_base_inspection_at(robot.tilt)
    return face_in_depth(depth, K, T, f.center_xy, f.normal_xy, f.width_m, f.z0_m, f.z1_m).agree


def test_a_face_planned_off_is_moved_where_depth_sees_it_and_replanned() -> None:
    wm, robot = mast_mission()
    near = robot.true_pose
    views = plan_from_afar(wm, robot)
    stand_at(wm, robot, near)
    tilt_to(robot, 10.0)
    true = views.face
    assert true.center_xy[0] == pytest.approx(TRUE_FACE_X, abs=0.01)
    # the box fitted 0.25 m out of the face (towards the robot), 0.2 m to the side, too wide
    off = replace(true, center_xy=(TRUE_FACE_X - 0.25, 0.2), width_m=1.5)
    views.face = off
    assert agree(robot, wm, off) < MIN_FACE_AGREE  # every view of it would fail the check
    measure(wm, views)
    f = views.face
    assert f.center_xy == pytest.approx((TRUE_FACE_X, 0.0), abs=0.03)
    assert f.width_m == pytest.approx(1.0, abs=0.05)
    assert views.moves == 1 and views.replans == 1
    assert agree(robot, wm, f) >= 0.95
    # the views left stand at their stand-offs from the true face
    mount_x = float(robot.T_base_inspection[0, 3])
    assert views.pending
    for v in views.pending:
        assert TRUE_FACE_X - v.x - mount_x == pytest.approx(v.standoff_m, abs=0.03)
        assert abs(v.y) <= 0.5 + 1e-6  # along the true face, not the one fitted 0.2 m aside
    # measured again from the same place: nothing left to move, no re-plan
    measure(wm, views)
    assert views.moves == 1 and views.replans == 1


def test_a_face_planned_to_its_column_points_grows_to_the_top_depth_sees() -> None:
    wm, robot = mast_mission()
    near = robot.true_pose
    views = plan_from_afar(wm, robot)
    assert views.height_source == "column points" and views.face.z1_m == pytest.approx(1.6)
    stand_at(wm, robot, near)
    tilt_to(robot, 40.0)  # the mast's camera, 1.55 m up, looks up the face to the cap
    node = measure(wm, views)
    assert views.height_source == "face depth" and views.moves == 0
    assert views.face.z1_m == pytest.approx(CAP_Z, abs=0.06)
    assert views.face.center_xy[0] == pytest.approx(TRUE_FACE_X, abs=1e-9)  # plane unchanged
    assert "top 1.60 ->" in node.feedback_message
    assert views.plan.reached_m[1] == pytest.approx(views.face.z1_m, abs=0.06)


def test_a_face_believed_farther_off_than_the_first_search_is_found_in_the_wide_one() -> None:
    # viaduct_6 seed 2, C3's -x face: the box from the column's first points put the face 0.63 m
    # in front of itself; nothing within 0.5 m of that plane, every view failed the depth check
    wm, robot = mast_mission()
    near = robot.true_pose
    views = plan_from_afar(wm, robot)
    stand_at(wm, robot, near)
    tilt_to(robot, 10.0)
    views.face = replace(views.face, center_xy=(TRUE_FACE_X - 0.63, 0.0))
    narrow = replace(MeasureFace.MEASURE, wide_search_m=MeasureFace.MEASURE.search_m)
    assert measure_face(wm, views, narrow) is None
    measure(wm, views)
    assert views.face.center_xy[0] == pytest.approx(TRUE_FACE_X, abs=0.03)
    assert views.moves == 1 and views.replans == 1
    assert agree(robot, wm, views.face) >= 0.95


def test_moved_face_keeps_small_errors_a_port_height_and_its_move_budget() -> None:
    face = FaceSurface(1, 2, (2.5, 0.0), (-1.0, 0.0), 1.0, 0.0, 3.1)
    m = FaceMeasure()
    small = FacePlane(0.03, (-0.54, 0.46), (False, False), 3.0, False, 500)
    assert moved_face(face, small, m, True, "structure above") == (face, [])
    big = FacePlane(-0.2, (-0.55, 0.75), (False, False), 3.5, False, 500)
    moved, changes = moved_face(face, big, m, True, "structure above")
    # -0.2 along the outward normal (-x): 0.2 m deeper, to +x; +0.1 along (-n_y, n_x) = -y
    assert moved.center_xy == pytest.approx((2.7, -0.1))
    assert moved.width_m == pytest.approx(1.3) and moved.z1_m == pytest.approx(3.5)
    assert changes == [
        "plane -0.20 m",
        "centre +0.10 m along, width 1.00 -> 1.30 m",
        "top 3.10 -> 3.50 m",
    ]
    # a run under half the face's width with both ends in view is something else's
    sliver = FacePlane(0.0, (0.1, 0.4), (False, False), 3.0, False, 500)
    assert moved_face(face, sliver, m, True, "structure above") == (face, [])
    # out of moves: only the top; a height from the port: not even that
    only_top, changes = moved_face(face, big, m, False, "structure above")
    assert only_top.center_xy == face.center_xy and only_top.z1_m == pytest.approx(3.5)
    assert changes == ["top 3.10 -> 3.50 m"]
    assert moved_face(face, big, m, False, "port") == (face, [])


def test_a_face_that_runs_out_of_the_image_above_its_top_is_planned_taller() -> None:
    m = FaceMeasure()
    low = FaceSurface(1, 2, (2.5, 0.0), (-1.0, 0.0), 1.0, 0.0, 1.7)  # a cap misread at 1.7 m
    # the face up to the image's upper border at 1.77 m: it goes on above the image
    cut = FacePlane(0.0, (-0.5, 0.5), (False, False), 1.77, True, 500)
    taller, changes = moved_face(low, cut, m, True, "structure above")
    assert taller.z1_m == pytest.approx(1.77 + m.continue_m)
    assert changes == ["top 1.70 -> 2.27 m (on above the image)"]
    # a view of the face's foot (cut at 1.0 m, below the planned top) says nothing of the top
    foot = FacePlane(0.0, (-0.5, 0.5), (False, False), 1.0, True, 500)
    assert moved_face(low, foot, m, True, "structure above") == (low, [])
    # the guessed top (face depth) seen ending below it, under the cap: the face's top
    guessed = replace(low, z1_m=3.6)
    ends = FacePlane(0.0, (-0.5, 0.5), (False, False), 3.1, False, 500)
    short, changes = moved_face(guessed, ends, m, True, "face depth")
    assert short.z1_m == pytest.approx(3.1) and changes == ["top 3.60 -> 3.10 m"]
    # a top from the structure above is never lowered by a view that sees less of the face
    assert moved_face(guessed, ends, m, True, "structure above") == (guessed, [])


def test_a_top_the_structure_above_still_shows_stays_when_the_face_goes_on_beside_the_cap() -> None:
    # viaduct_6's +-x faces: the column goes on beside the 0.8 m cap beam up to the deck; the
    # face is scored to the cap's underside at 3.1 m, and a view up there sees it run past the
    # image's upper border. While the map still shows the underside at the top, the top stays;
    # a cap misread low that the map no longer shows is planned taller as before.
    m = FaceMeasure()
    face = FaceSurface(1, 0, (2.5, 0.0), (-1.0, 0.0), 1.0, 0.0, 3.1)
    beside = FacePlane(0.0, (-0.5, 0.5), (False, False), 3.3, True, 500)
    assert moved_face(face, beside, m, True, "structure above", keep_top=True) == (face, [])
    taller, changes = moved_face(face, beside, m, True, "structure above")
    assert taller.z1_m == pytest.approx(3.3 + m.continue_m)
    # the plane still moves with a kept top
    off = FacePlane(-0.2, (-0.5, 0.5), (False, False), 3.3, True, 500)
    moved, changes = moved_face(face, off, m, True, "structure above", keep_top=True)
    assert moved.z1_m == pytest.approx(3.1) and changes == ["plane -0.20 m"]


def test_no_face_in_view_leaves_the_plan() -> None:
    wm, robot = mast_mission()
    views = plan_from_afar(wm, robot)  # 3.5 m off, level: the face is under the mast's view
    robot.true_pose = replace(robot.true_pose, yaw=math.pi)  # looking away from the column
    stand_at(wm, robot, robot.true_pose)
    depth, _ = robot.capture_depth()
    assert np.count_nonzero(depth) > 0  # the floor is in view, not the face
    before = views.plan
    measure(wm, views)
    assert views.plan is before and views.replans == 0
    assert render_depth is not None


def test_a_cap_the_map_still_shows_at_the_planned_top_is_kept_and_one_misread_is_not() -> None:
    wm, robot = mast_mission()
    run_planner(wm, robot, Target(1, 2))  # the mast's look up sees the cap's underside
    views: FaceViews = py_trees.blackboard.Blackboard.get("/views")
    assert views.height_source == "structure above"
    assert views.face.z1_m == pytest.approx(CAP_Z, abs=0.05)
    m = FaceMeasure()
    assert _structure_still_at(wm, views, m)
    # a top planned 0.5 m off the underside the map shows (a cap misread, the deck read before
    # the cap was seen) is not the map's any more: MeasureFace may move it
    views.face = replace(views.face, z1_m=CAP_Z - 0.5)
    assert not _structure_still_at(wm, views, m)
    views.face = replace(views.face, z1_m=CAP_Z + m.same_top_m + 0.05)
    assert not _structure_still_at(wm, views, m)
