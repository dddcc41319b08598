"""View-planning leaves with the test kit's fakes: PlanFaceViews (with and without a tilt head),
NextView, TiltCamera (speed, limits), NavigateToPose, CaptureViewImage and FinishFaceViews,
Perceive holding SLAM while the camera is tilted, and a short inspect_coverage mission."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.capture import CaptureViewImage, image_on_face
from behaviors.perception import Perceive
from behaviors.testing import (
    FakeBox,
    FakeColumn,
    FakeRobot,
    build,
    make_world,
    status_is,
    tick_until,
)
from behaviors.viewing import (
    FaceViews,
    FinishFaceViews,
    NavigateToPose,
    NextView,
    PlanFaceViews,
    TiltCamera,
    estimate_face,
    tour_order,
)
from behaviors.world_model import Target
from core.camera import CameraIntrinsics, RgbdFrame
from core.labels import Label
from mapping.coverage import CaptureView, box_faces, camera_pose_on_floor
from robots.port import Pose2D
from robots.spec import TurtleBot3Spec

TILT_SPEC = TurtleBot3Spec.burger().with_tilt_head()
HD = (1920, 1080)


def column_frame(robot: FakeRobot) -> RgbdFrame:
    """The fake column at (3, 0) (1 m square) seen from the robot: the depth of the face plane
    ahead along the heading, turned up by the tilt (every pixel column alike)."""
    K = robot.intrinsics
    p = robot.true_pose
    cam = np.array([p.x, p.y]) + 0.04 * np.array([math.cos(p.yaw), math.sin(p.yaw)])
    heading = np.array([math.cos(p.yaw), math.sin(p.yaw)])
    # distance to the nearest of the box's four face planes in front
    d = math.inf
    for n in ((1, 0), (0, 1), (-1, 0), (0, -1)):
        nv = np.array(n, dtype=float)
        plane = np.array([3.0, 0.0]) + 0.5 * nv
        den = float(heading @ -nv)
        if den > 0.3:
            d = min(d, float((cam - plane) @ nv) / den)
    t = robot.tilt
    v = np.arange(K.height, dtype=np.float64)[:, None].repeat(K.width, 1)
    depth = np.where(
        np.isfinite(d), d / (math.cos(t) + (v - K.cy) / K.fy * math.sin(t)), 0.0
    ).astype(np.float32)
    labels = np.full((K.height, K.width), int(Label.COLUMN), np.uint8)
    shift = int(round(p.yaw * K.fx)) + int(round(t * K.fy))
    rgb = np.roll(robot._texture, -shift, axis=1)
    return RgbdFrame(robot.t, rgb, depth, K, labels)


def world(spec: TurtleBot3Spec = TILT_SPEC, pose: Pose2D | None = None, captures=None):
    robot = FakeRobot(
        pose=pose or Pose2D(1.0, 0.0, 0.0),
        size=(160, 120),
        spec=spec,
        capture_size=HD,
        frame_fn=column_frame,
    )
    return make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot, captures=captures)


def _views(node) -> FaceViews:
    return py_trees.blackboard.Blackboard.get("/views")


def planner(**ports):
    """PlanFaceViews of column 1's -x face (face 2), wired to ``/target`` and ``/views``."""
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    return build(PlanFaceViews, target="{target}", views="{views}", **ports)


def test_plan_face_views_with_a_tilt_head_reaches_higher_than_without() -> None:
    wm = world()
    node = planner(face_height_m=3.1)
    tick_until(node, status_is(node, Status.SUCCESS), max_ticks=2)
    tilted = _views(node)
    rec = wm.faces.view_plans[(1, 2)]
    assert rec["height_source"] == "port" and rec["face_height_m"] == pytest.approx(3.1)
    assert rec["tilt_head"] is True and rec["views"] == len(tilted.plan.views) > 0
    # the face is the box's -x side (the robot's side), 1 m wide, floor to 3.1 m
    assert tilted.face.normal_xy == pytest.approx((-1.0, 0.0))
    assert tilted.face.center_xy == pytest.approx((2.5, 0.0))
    # a 3.1 m face is out of the optics' reach at the top: said, with the height it starts at
    assert tilted.plan.reason == "above the optics' reach" and rec["unreachable"] > 0
    assert any(v.tilt_rad > 0 for v in tilted.plan.views)
    assert any(e.kind == "viewplan" and "above" in e.text for e in wm.log.timeline)

    wm = world(spec=TurtleBot3Spec.burger())
    node = planner(face_height_m=3.1)
    tick_until(node, status_is(node, Status.SUCCESS), max_ticks=2)
    level = _views(node)
    assert all(v.tilt_rad == 0.0 for v in level.plan.views)
    assert level.plan.unreachable_above_m < tilted.plan.unreachable_above_m - 0.3
    assert level.plan.predicted_coverage < tilted.plan.predicted_coverage
    assert wm.faces.view_plans[(1, 2)]["tilt_head"] is False


def test_the_face_height_comes_from_the_column_points_unless_a_port_gives_it() -> None:
    col = FakeColumn(1, (3.0, 0.0))
    face, source = estimate_face(col, 0)
    assert source == "column points" and face.z1_m == pytest.approx(col.box.z_max)
    face, source = estimate_face(col, 0, face_height_m=2.0)
    assert source == "port" and face.height_m == pytest.approx(2.0)


def test_the_face_height_comes_from_the_structure_above_when_the_map_shows_it() -> None:
    # the labelled part reaches 1.6 m; the cap's underside is at 3.1 m
    col = SimpleNamespace(id=1, box=FakeBox(np.array([3.0, 0.0]), np.array([1.0, 1.0]), z_max=1.6))
    ring = [  # the cap's underside around the 1 x 1 m footprint, 10 cm voxels
        (3.0 + x, y, 3.1)
        for x in np.arange(-1.0, 1.01, 0.1)
        for y in np.arange(-1.0, 1.01, 0.1)
        if max(abs(x), abs(y)) > 0.65
    ]
    face, source = estimate_face(col, 0, points_xyz=np.array(ring))
    assert source == "structure above" and face.z1_m == pytest.approx(3.1, abs=0.01)
    low = np.array([(3.0 + 0.8, 0.0, z) for z in np.arange(0.1, 1.5, 0.1)])  # nothing above
    face, source = estimate_face(col, 0, points_xyz=low)
    assert source == "column points" and face.z1_m == pytest.approx(1.6)
    face, source = estimate_face(col, 0, face_height_m=2.0, points_xyz=np.array(ring))
    assert source == "port" and face.height_m == pytest.approx(2.0)


def test_next_view_pops_the_views_in_order_and_fails_when_none_is_left() -> None:
    world()
    node = planner(face_height_m=1.0)
    tick_until(node, status_is(node, Status.SUCCESS), max_ticks=2)
    views = _views(node)
    planned = list(views.plan.views)
    nxt = build(NextView, views="{views}", goal="{goal}", tilt="{tilt}")
    for v in planned:
        nxt.tick_once()
        assert nxt.status == Status.SUCCESS and views.current == v
        assert py_trees.blackboard.Blackboard.get("/goal") == (v.x, v.y, v.yaw)
        assert py_trees.blackboard.Blackboard.get("/tilt") == v.tilt_rad
        views.taken += 1
    nxt.tick_once()
    assert nxt.status == Status.FAILURE and views.current is None


def test_tilt_camera_waits_for_the_head_at_its_speed() -> None:
    wm = world()
    node = build(TiltCamera, tilt=0.6)
    ticks = tick_until(node, status_is(node, Status.SUCCESS), max_ticks=50)
    # 0.6 rad at 1 rad/s in 0.1 s steps: 6 steps, SUCCESS on the 7th tick
    assert ticks == 7 and wm.services.robot.tilt_rad() == pytest.approx(0.6)
    out_of_range = build(TiltCamera, tilt=1.2)
    out_of_range.tick_once()
    assert out_of_range.status == Status.FAILURE and "limits" in out_of_range.feedback_message


def test_tilt_camera_without_a_head_only_accepts_level() -> None:
    world(spec=TurtleBot3Spec.burger())
    level = build(TiltCamera, tilt=0.0)
    level.tick_once()
    assert level.status == Status.SUCCESS
    up = build(TiltCamera, tilt=0.3)
    up.tick_once()
    assert up.status == Status.FAILURE


LIFT_SPEC = TurtleBot3Spec.burger().with_tilt_head().with_lift()


def test_tilt_camera_moves_the_lift_and_the_head_together_and_waits_for_both() -> None:
    wm = world(spec=LIFT_SPEC)
    robot = wm.services.robot
    node = build(TiltCamera, tilt=0.3, lift=1.0)
    ticks = tick_until(node, status_is(node, Status.SUCCESS), max_ticks=100)
    # the head is there after 3 steps; the lift's 1.0 m at 0.2 m/s takes 5 s (50 steps)
    assert ticks == 51 and robot.lift_m() == pytest.approx(1.0)
    assert robot.tilt_rad() == pytest.approx(0.3)
    # the inspection camera rode up with it, the perception camera stayed on the base
    assert robot.T_base_inspection_at(robot.tilt_rad())[2, 3] == pytest.approx(1.2)
    assert robot.T_base_cam_at(robot.tilt_rad())[2, 3] == pytest.approx(0.2)
    # the default (lift < 0) leaves the lift where it is; beyond the travel is refused
    level = build(TiltCamera, tilt=0.0)
    tick_until(level, status_is(level, Status.SUCCESS), max_ticks=10)
    assert robot.lift_m() == pytest.approx(1.0)
    too_high = build(TiltCamera, tilt=0.0, lift=1.5)
    too_high.tick_once()
    assert too_high.status == Status.FAILURE and "travel" in too_high.feedback_message
    # a robot without a lift takes 0 m as where it is and refuses a height
    world(spec=TILT_SPEC)
    zero = build(TiltCamera, tilt=0.0, lift=0.0)
    zero.tick_once()
    assert zero.status == Status.SUCCESS
    up = build(TiltCamera, tilt=0.0, lift=0.5)
    up.tick_once()
    assert up.status == Status.FAILURE and up.feedback_message == "no camera lift"


def test_on_a_lift_the_plan_takes_the_foot_low_and_the_top_high() -> None:
    world(spec=LIFT_SPEC)
    node = planner(face_height_m=3.1)
    tick_until(node, status_is(node, Status.SUCCESS), max_ticks=2)
    views = _views(node)
    plan = views.plan
    # the whole face at 2 mm/px and its bottom metre at 1 mm/px: two camera heights
    assert plan.predicted_coverage == pytest.approx(1.0, abs=0.01)
    assert plan.predicted_fine >= 0.95 and plan.reason == ""
    assert {v.lift_m for v in plan.views} == {0.0, 1.35}
    # one sweep per height: the lift moves once
    lifts = [v.lift_m for v in plan.views]
    assert sum(a != b for a, b in zip(lifts, lifts[1:])) == 1
    # taken in the tour's order (``tour_order``): the lift moves once there too
    pending = list(views.pending)
    assert sorted(pending, key=plan.views.index) == list(plan.views)
    assert sum(a.lift_m != b.lift_m for a, b in zip(pending, pending[1:])) == 1
    nxt = build(NextView, views="{views}", goal="{goal}", tilt="{tilt}", lift="{lift}")
    nxt.tick_once()
    assert py_trees.blackboard.Blackboard.get("/lift") == pending[0].lift_m
    assert py_trees.blackboard.Blackboard.get("/goal") == (
        pending[0].x,
        pending[0].y,
        pending[0].yaw,
    )
    assert py_trees.blackboard.Blackboard.get("/views").plan is plan


def _order_cost(views, start, lift_m: float) -> float:
    """Seconds of legs (0.22 m/s, 1 rad/s) and lift travel (0.2 m/s) to take ``views`` in order."""
    from navigation.tour import leg_costs, tour_cost

    G = np.array([[v.x, v.y, v.yaw] for v in views])
    C = leg_costs(start, G, 0.22, 1.0)
    L = np.array([lift_m] + [v.lift_m for v in views])
    return tour_cost(C + np.abs(L[:, None] - L[None, :]) / 0.2, range(len(views)))


def test_a_faces_views_are_taken_in_the_order_that_costs_the_least_robot_time() -> None:
    from mapping.coverage import FaceSurface
    from mapping.viewplan import Viewpoint, base_pose

    # the views the planner gives a 1 x 3.1 m face with the head and a 1.35 m lift (PlanFaceViews'
    # ports), in its order: the low sweep, near the face last; the high sweep, then a step back
    face = FaceSurface(1, 2, (2.5, 0.0), (-1.0, 0.0), 1.0, 0.0, 3.1)
    mount_x = float(LIFT_SPEC.T_base_inspection()[0, 3])
    plan = [
        Viewpoint(*base_pose(face, d, s, mount_x), math.radians(t), d, s, 0.2, h)
        for d, s, t, h in [
            (1.2, 0.0, 10, 0.0),
            (0.8, 0.0, 25, 0.0),
            (1.2, 0.0, -10, 1.35),
            (1.2, 0.0, 30, 1.35),
            (1.8, -0.25, 20, 1.35),
        ]
    ]
    start = (0.0, 0.0, 0.0)  # 2.5 m out in front of the face, facing it
    for lift in (0.0, 1.35):
        got = tour_order(plan, start, lift, (0.22, 1.0), 0.2)
        assert sorted(got, key=plan.index) == plan  # every view, once
        assert _order_cost(got, start, lift) <= _order_cost(plan, start, lift) + 1e-9
    # the lift down: far to near at each height, no turn round to step back from 0.8 to 1.2 m
    got = tour_order(plan, start, 0.0, (0.22, 1.0), 0.2)
    assert [round(v.standoff_m, 1) for v in got] == [1.8, 1.2, 1.2, 1.2, 0.8]
    assert _order_cost(plan, start, 0.0) - _order_cost(got, start, 0.0) >= 5.0
    # the lift up where the last face ended: its height's views first, the lift moves once
    up = tour_order(plan, start, 1.35, (0.22, 1.0), 0.2)
    assert up[0].lift_m == 1.35
    assert sum(a.lift_m != b.lift_m for a, b in zip(up, up[1:])) == 1
    assert tour_order(plan[:1], start, 0.0, (0.22, 1.0), None) == plan[:1]


def test_navigate_to_pose_drives_there_and_refuses_a_tilted_camera() -> None:
    wm = world(pose=Pose2D(0.0, 0.0, 0.0))
    py_trees.blackboard.Blackboard.set("/goal", (1.0, 0.5, math.pi / 2))
    node = build(NavigateToPose, goal="{goal}")
    seq = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), node])
    tick_until(seq, status_is(node, Status.SUCCESS), max_ticks=300)
    p = wm.services.robot.true_pose
    assert math.hypot(p.x - 1.0, p.y - 0.5) <= wm.services.params.goal_xy_tol_m + 1e-9
    wm.services.robot.tilt = 0.3
    again = build(NavigateToPose, goal="{goal}")
    again.tick_once()
    assert again.status == Status.FAILURE and "level" in again.feedback_message


def test_capture_view_image_stores_one_full_resolution_image_with_its_sidecar() -> None:
    caps: list = []
    wm = world(pose=Pose2D(1.0, 0.0, 0.0), captures=caps)
    node = planner(face_height_m=1.5)
    tick_until(node, status_is(node, Status.SUCCESS), max_ticks=2)
    views = _views(node)
    v = views.plan.views[0]
    views.pending.pop(0)
    views.current = v
    wm.services.robot.true_pose = wm.perception.pose = Pose2D(
        v.x, v.y, v.yaw
    )  # driven there, camera tilted
    wm.services.robot.tilt = wm.services.robot.tilt_cmd = v.tilt_rad
    perceive = build(Perceive)
    cap = build(CaptureViewImage, target="{target}", views="{views}")
    seq = py_trees.composites.Sequence("s", memory=False, children=[perceive, cap])
    tick_until(seq, status_is(cap, Status.SUCCESS, Status.FAILURE), max_ticks=100)
    assert cap.status == Status.SUCCESS, cap.feedback_message
    assert len(caps) == 1 and wm.services.robot.captures == 1 and views.taken == 1
    _, meta = caps[0]
    assert meta["stream"] == "inspection" and meta["tilt_rad"] == pytest.approx(
        v.tilt_rad, abs=1e-5
    )
    assert meta["view"]["index"] == 0 and meta["goal"] == pytest.approx([v.x, v.y, v.yaw], abs=1e-4)
    # the camera pose is the base pose at the measured tilt; GSD and view angle at the image
    # centre from it and the planned face
    T = np.array(meta["T_map_cam"]).reshape(4, 4)
    np.testing.assert_allclose(
        T,
        camera_pose_on_floor(v.x, v.y, v.yaw, wm.services.robot.T_base_cam, v.tilt_rad),
        atol=1e-5,
    )
    K = CameraIntrinsics.from_hfov(*HD, math.radians(60))
    d = v.standoff_m / math.cos(v.tilt_rad)  # along the optical axis to the face
    assert meta["gsd_mm"] == pytest.approx(d / (K.fx * math.cos(v.tilt_rad)) * 1e3, rel=1e-3)
    assert meta["view_angle_deg"] == pytest.approx(math.degrees(v.tilt_rad), abs=0.01)
    assert meta["face_region"][2] < meta["face_region"][3]
    assert (1, 2) not in wm.faces.done  # the plan's end marks the face
    fin = build(FinishFaceViews, views="{views}")
    fin.tick_once()
    assert (1, 2) in wm.faces.done and wm.faces.view_plans[(1, 2)]["taken"] == 1


def test_image_on_face_is_none_when_the_camera_looks_away() -> None:
    face = box_faces(1, (3.0, 0.0), (1.0, 1.0), 0.0, 3.0)[2]
    K = CameraIntrinsics.from_hfov(*HD, math.radians(69))
    T = camera_pose_on_floor(1.5, 0.0, math.pi, TurtleBot3Spec.burger().camera.T_base_cam())
    on = image_on_face(T, K, face)
    assert on.gsd_mm is None and on.region is None


def test_perceive_holds_slam_while_the_camera_is_tilted() -> None:
    wm = world()
    perceive = build(Perceive)
    tick_until(perceive, lambda: wm.services.slam.calls >= 2, max_ticks=5)
    calls = wm.services.slam.calls
    wm.services.robot.set_tilt(0.5)
    for _ in range(8):  # up, and standing tilted
        wm.log.tick_index += 1
        perceive.tick_once()
        wm.services.robot.step(0.1)
    assert wm.services.slam.calls == calls + 1  # only the frame of the tick it was still level
    assert wm.perception.frame is not None and wm.perception.frame.t == pytest.approx(
        wm.services.robot.t - 0.1
    )
    wm.services.robot.set_tilt(0.0)
    for _ in range(8):
        wm.log.tick_index += 1
        perceive.tick_once()
        wm.services.robot.step(0.1)
    assert wm.services.slam.calls > calls + 1  # tracked again once level


def test_a_short_inspect_coverage_mission_with_fakes(tmp_path: Path) -> None:
    from executive.config import build as build_config
    from executive.mission.runner import run_mission

    robot = FakeRobot(
        pose=Pose2D(0.0, 0.0, 0.0),
        size=(80, 60),
        spec=TILT_SPEC,
        capture_size=(640, 480),
        frame_fn=column_frame,
    )

    def wm_factory(cfg, r):
        return make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=r)

    cfg = build_config(
        {"out": tmp_path, "progress": False, "segmenter": "oracle", "tree": "inspect_coverage"}
        | {"max_sim_time_s": 600}
    )
    s = run_mission(cfg, robot_factory=lambda c: (robot, None), world_model_factory=wm_factory)
    assert s.outcome == "completed" and s.collisions == 0
    assert s.faces_captured == 4
    plans = s.view_plans
    assert len(plans) == 4 and all(p["taken"] >= 1 for p in plans)
    caps = [json.loads(x) for x in (tmp_path / "captures.jsonl").read_text().splitlines()]
    assert len(caps) == sum(p["taken"] for p in plans) == s.images
    assert all(c["stream"] == "inspection" and c["intrinsics"]["width"] == 640 for c in caps)
    assert any(c["tilt_rad"] > 0 for c in caps)
    # no duplicate images, and the head was level whenever the robot drove
    assert len({(tmp_path / c["image"]).read_bytes() for c in caps}) == len(caps)
    assert robot.tilt == 0.0


def test_the_fine_band_keeps_a_gsd_margin_that_a_few_centimetres_of_pose_error_leave() -> None:
    from mapping.coverage import CoverageParams, camera_pose_on_floor, face_coverage
    from mapping.viewplan import lifted

    world(spec=LIFT_SPEC)
    node = planner(face_height_m=3.1)
    tick_until(node, status_is(node, Status.SUCCESS), max_ticks=2)
    views = _views(node)
    asked = CoverageParams()  # 2 mm/px, the bottom metre at 1 mm/px
    assert views.coverage is not None
    assert views.coverage.fine_gsd_m == pytest.approx(asked.fine_gsd_m * 0.95)
    assert views.coverage.target_gsd_m == asked.target_gsd_m  # the top of the face is not
    robot = node.world.services.robot
    T_bc = robot.T_base_inspection
    n = np.asarray(views.face.normal_xy)

    def scored(back_m: float) -> float:
        """The asked fine coverage with every view taken ``back_m`` farther out than planned."""
        caps = [
            CaptureView(
                camera_pose_on_floor(
                    v.x + n[0] * back_m,
                    v.y + n[1] * back_m,
                    v.yaw,
                    lifted(T_bc, v.lift_m),
                    v.tilt_rad,
                ),
                robot.capture_intrinsics(),
            )
            for v in views.plan.views
        ]
        return face_coverage(views.face, caps, asked).fine_covered

    assert scored(0.0) == pytest.approx(1.0, abs=0.005)
    # 6 cm farther out: still the whole bottom metre at 1 mm/px (planned at the limit, 96 %)
    assert scored(0.06) >= 0.995


@pytest.mark.parametrize("tilt_err_deg", [-0.5, 0.5])
def test_the_views_overlap_by_more_than_the_heads_tolerance_opens(tilt_err_deg: float) -> None:
    from mapping.coverage import CoverageParams, camera_pose_on_floor, face_coverage
    from mapping.viewplan import lifted

    world(spec=LIFT_SPEC)
    node = planner(face_height_m=3.1)
    tick_until(node, status_is(node, Status.SUCCESS), max_ticks=2)
    views = _views(node)
    robot = node.world.services.robot
    n = np.asarray(views.face.normal_xy)
    # every view taken with the head at the edge of its tolerance and 3 cm farther out
    caps = [
        CaptureView(
            camera_pose_on_floor(
                v.x + 0.03 * n[0],
                v.y + 0.03 * n[1],
                v.yaw,
                lifted(robot.T_base_inspection, v.lift_m),
                v.tilt_rad + math.radians(tilt_err_deg),
            ),
            robot.capture_intrinsics(),
        )
        for v in views.plan.views
    ]
    got = face_coverage(views.face, caps, CoverageParams())  # scored with a 2 px margin
    # planned edge to edge (2 px), +0.5 deg opens a row: 98.4 % of the face, 95 % fine
    assert got.covered == pytest.approx(1.0, abs=1e-9)
    assert got.fine_covered == pytest.approx(1.0, abs=1e-9)
