"""Image quality figures on synthetic RGB-D frames with known answers, and CaptureImages'
retake / give-up logic."""

from __future__ import annotations

import math

import cv2
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.capture import CaptureImages
from behaviors.perception import Perceive
from behaviors.testing import FakeColumn, FakeRobot, build, make_world, status_is, tick_until
from behaviors.world_model import Target
from core.camera import CameraIntrinsics, RgbdFrame
from core.labels import Label
from perception.image_quality import QualityLimits, check_quality, image_quality, sharpness
from robots.port import Pose2D

K = CameraIntrinsics.from_hfov(160, 120, math.radians(60))


def plane_frame(
    distance_m: float, tilt_rad: float = 0.0, blur: int = 0, column: float = 1.0
) -> RgbdFrame:
    """A textured plane at ``distance_m`` on the optical axis, turned by ``tilt_rad`` about the
    camera's y axis; ``column`` is the share of column-labelled rows."""
    u = np.arange(K.width)[None, :].repeat(K.height, 0)
    # plane n . X = d with n = (sin t, 0, cos t): z = d / (cos t + sin t * (u - cx) / fx)
    z = distance_m / (math.cos(tilt_rad) + math.sin(tilt_rad) * (u - K.cx) / K.fx)
    rgb = np.random.default_rng(1).integers(0, 255, (K.height, K.width, 3), dtype=np.uint8)
    if blur:
        rgb = cv2.GaussianBlur(rgb, (0, 0), blur)
    labels = np.full((K.height, K.width), int(Label.SLAB), np.uint8)
    labels[: int(round(column * K.height)), :] = int(Label.COLUMN)
    return RgbdFrame(0.0, rgb, z.astype(np.float32), K, labels)


def test_distance_and_view_angle_of_a_plane() -> None:
    q = image_quality(plane_frame(1.0), plane_frame(1.0).gt_labels)
    assert q.distance_m == pytest.approx(1.0, abs=1e-3)
    assert q.view_angle_rad == pytest.approx(0.0, abs=1e-3)
    f = plane_frame(1.2, math.radians(30))
    q = image_quality(f, f.gt_labels)
    assert math.degrees(q.view_angle_rad) == pytest.approx(30.0, abs=0.5)
    assert q.column_share == pytest.approx(1.0)


def test_blur_lowers_sharpness_and_column_share_counts_pixels() -> None:
    sharp = sharpness(plane_frame(1.0).rgb)
    blurred = sharpness(plane_frame(1.0, blur=3).rgb)
    assert blurred < 0.05 * sharp
    f = plane_frame(1.0, column=0.25)
    assert image_quality(f, f.gt_labels).column_share == pytest.approx(0.25)


def test_check_quality_names_each_failed_check() -> None:
    lim = QualityLimits(
        min_sharpness=100.0,
        expected_distance_m=0.96,
        distance_tol_m=0.2,
        max_view_angle_rad=math.radians(20),
        min_column_share=0.3,
    )
    f = plane_frame(1.5, math.radians(35), blur=3, column=0.1)
    assert check_quality(image_quality(f, f.gt_labels), lim) == [
        "sharpness",
        "distance",
        "view_angle",
        "column_share",
    ]
    g = plane_frame(1.0)
    assert check_quality(image_quality(g, g.gt_labels), lim) == []


def test_a_face_the_segmentation_misses_passes_by_depth_but_a_small_one_does_not() -> None:
    lim = QualityLimits(min_sharpness=10.0, expected_distance_m=1.0, distance_tol_m=0.2)
    f = plane_frame(1.0, column=0.1)  # the plane fills the view; only 10 % labelled column
    q = image_quality(f, f.gt_labels)
    assert q.column_share == pytest.approx(0.1) and q.face_share == pytest.approx(1.0)
    assert check_quality(q, lim) == []
    # the same plane seen only in a central window (no depth elsewhere): 1/4 of the image
    depth = np.zeros_like(f.depth_m)
    h, w = depth.shape
    depth[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4] = f.depth_m[
        h // 4 : 3 * h // 4, w // 4 : 3 * w // 4
    ]
    small = RgbdFrame(0.0, f.rgb, depth, K, f.gt_labels)
    q = image_quality(small, small.gt_labels)
    assert q.face_share == pytest.approx(0.25, abs=0.02)
    assert check_quality(q, lim) == ["column_share"]


def _capture_world(frames):
    it = iter(frames)
    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), frame_fn=lambda r: next(it, frames[-1]))
    caps: list = []
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot, captures=caps)
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    return wm, caps


def _turning_view(
    blur_s: tuple[float, float] = (0.0, 0.0), noise: bool = False, distance_m: float = 0.96
):
    """A FakeRobot frame_fn: the textured plane ``distance_m`` ahead, its texture moved
    sideways by fx px per radian the robot has turned, blurred during ``blur_s`` (robot time);
    with ``noise`` every frame gets fresh sensor noise (+-2 grey levels)."""
    base = plane_frame(distance_m)
    rng = np.random.default_rng(7)

    def fn(robot: FakeRobot) -> RgbdFrame:
        rgb = np.roll(base.rgb, -int(round(robot.true_pose.yaw * K.fx)), axis=1)
        if blur_s[0] <= robot.t < blur_s[1]:
            rgb = cv2.GaussianBlur(rgb, (0, 0), 4)
        if noise:
            rgb = np.clip(rgb + rng.integers(-2, 3, rgb.shape), 0, 255).astype(np.uint8)
        return RgbdFrame(robot.t, rgb, base.depth_m, K, base.gt_labels)

    return fn


def _digest_world(frame_fn):
    """A world model whose sink records (meta, sha256 of the stored pixels) per image."""
    import hashlib

    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), frame_fn=frame_fn)
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    stored: list = []
    wm.use(
        capture_sink=lambda t, f, lab, meta: stored.append(
            (meta, hashlib.sha256(f.rgb.tobytes()).hexdigest())
        )
    )
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    return wm, robot, stored


def test_reaim_offsets_alternate_about_the_first_view() -> None:
    from behaviors.capture import reaim_offset_rad

    assert [reaim_offset_rad(k, 2.0) for k in range(6)] == [0.0, 2.0, -2.0, 4.0, -4.0, 6.0]


def test_each_image_of_a_face_is_its_own_view_and_failing_ones_are_retaken() -> None:
    # the second view is blurred from 0.5 s to 1.2 s of robot time: retaken until sharp
    wm, robot, stored = _digest_world(_turning_view(blur_s=(0.5, 1.2)))
    cap = build(CaptureImages, target="{target}", count=3, settle_s=0.3)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.SUCCESS), max_ticks=60)
    assert len(stored) == 3 and len({d for _, d in stored}) == 3  # three distinct images
    # turned 0, +2, -2 degrees from the first view (a step stops within 0.3 deg or one tick
    # of 0.175 rad/s past its heading)
    yaws = [math.degrees(m["pose"][2]) for m, _ in stored]
    assert yaws == pytest.approx([0.0, 2.0, -2.0], abs=0.6)
    # image 1 at 0.3 s (settled); the turn to +2 deg (2 ticks at 0.175 rad/s) and 0.3 s of
    # settling end at 1.0 s, blurred until 1.2 s: two retakes (one at 0.1 rad/s)
    assert [m["t"] for m, _ in stored][:2] == pytest.approx([0.3, 1.2])
    assert [m["retakes"] for m, _ in stored] == [0, 2, 0]
    assert (1, 2) in wm.faces.done and wm.log.timeline[-1].text == "C1 f2: 3 images"


def test_on_the_turn_the_images_after_the_first_come_on_consecutive_frames() -> None:
    wm, robot, stored = _digest_world(_turning_view())
    cap = build(CaptureImages, target="{target}", count=3, settle_s=0.1, on_the_turn=True)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    n = tick_until(tree, status_is(cap, Status.SUCCESS), max_ticks=30)
    assert len(stored) == 3 and len({d for _, d in stored}) == 3
    # image 1 settled at 0.1 s, images 2 and 3 on the next two frames while turning at
    # 0.175 rad/s (1.0 degree per 0.1 s tick): 0.3 s in all, against 1.2 s stepping and settling
    assert [m["t"] for m, _ in stored] == pytest.approx([0.1, 0.2, 0.3])
    yaws = [math.degrees(m["pose"][2]) for m, _ in stored]
    assert yaws == pytest.approx([0.0, 1.0, 2.0], abs=0.05)
    assert n <= 5 and robot.drive_log[-1][1:] == (0.0, 0.0)  # stopped at the end
    # the same capture stepping and settling: images at 0.1, 0.6 and 1.2 s
    wm, robot, stored = _digest_world(_turning_view())
    cap = build(CaptureImages, target="{target}", count=3, settle_s=0.1)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.SUCCESS), max_ticks=30)
    assert [m["t"] for m, _ in stored] == pytest.approx([0.1, 0.6, 1.2])


def test_an_image_blurred_on_the_turn_stops_it_and_the_rest_are_taken_standing() -> None:
    # frames blurred from 0.15 s to 0.45 s: the second image fails on the turn, the robot
    # stops, settles and steps as without on_the_turn
    wm, robot, stored = _digest_world(_turning_view(blur_s=(0.15, 0.45)))
    cap = build(CaptureImages, target="{target}", count=3, settle_s=0.1, on_the_turn=True)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.SUCCESS), max_ticks=40)
    assert len({d for _, d in stored}) == 3
    assert [m["retakes"] for m, _ in stored][:2] == [0, 3]
    t = [m["t"] for m, _ in stored]
    assert t[0] == pytest.approx(0.1) and t[1] == pytest.approx(0.5)
    assert t[2] - t[1] > 0.25  # stepped and settled, not on the next frame


def test_a_camera_that_repeats_its_frame_gets_one_image_not_three_copies() -> None:
    frame = plane_frame(0.96)  # the same bytes whatever the robot does
    wm, robot, stored = _digest_world(lambda r: frame)
    cap = build(CaptureImages, target="{target}", count=3, max_retakes=2)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.SUCCESS), max_ticks=80)
    assert len(stored) == 1 and (1, 2) in wm.faces.done
    assert wm.log.timeline[-1].text == "C1 f2: only 1 distinct image"
    assert any(w != 0.0 for _, _, w in robot.drive_log)  # it stepped to other views first


def test_without_reaim_sensor_noise_makes_the_images_distinct() -> None:
    wm, robot, stored = _digest_world(_turning_view(noise=True))
    cap = build(CaptureImages, target="{target}", count=3, reaim_deg=0.0)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.SUCCESS), max_ticks=30)
    assert len({d for _, d in stored}) == 3
    assert all(w == 0.0 for _, _, w in robot.drive_log)  # never turned
    assert [m["t"] for m, _ in stored] == pytest.approx([0.3, 0.4, 0.5])


def test_from_a_viewpoint_off_the_nominal_one_the_distance_is_checked_against_its_reach() -> None:
    from navigation.viewpoints import Viewpoint

    # NavigateTo stood the robot 1.15 m out and 0.30 m along the face (the nominal goal was
    # blocked): CorrectStandoff wants the camera 1.19 - 0.04 m from the face centre
    for viewpoint, outcome in (
        (Viewpoint(1.15, -0.30, 0.34), Status.SUCCESS),
        (None, Status.FAILURE),
    ):
        robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), frame_fn=_turning_view(distance_m=1.2))
        caps: list = []
        wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot, captures=caps)
        py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
        if viewpoint is not None:
            wm.faces.viewpoints[(1, 2)] = viewpoint
        cap = build(CaptureImages, target="{target}", max_retakes=2)
        tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
        tick_until(tree, status_is(cap, outcome), max_ticks=200)
        if outcome is Status.SUCCESS:
            # 1.2 m against 1.148 m wanted; the goal on record is the face's, at the stand-off
            assert len(caps) == 3 and caps[0][1]["goal"][0] == pytest.approx(1.5)
        else:  # against the stand-off (0.96 m) the same view is 0.24 m off, beyond 0.2 m
            assert "distance" in cap.feedback_message


def test_capture_fails_after_max_retakes_so_the_tree_can_realign() -> None:
    wm, caps = _capture_world([plane_frame(0.96, math.radians(40))])
    cap = build(CaptureImages, target="{target}", max_retakes=2)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.FAILURE), max_ticks=30)
    assert caps == [] and "view_angle" in cap.feedback_message and (1, 2) not in wm.faces.done


def test_a_capture_that_fails_after_a_shift_along_the_face_undoes_the_shift() -> None:
    wm, caps = _capture_world([plane_frame(0.96, math.radians(40))])
    wm.faces.offsets[(1, 2)] = -0.5  # AlignToFace measured the face centred 0.5 m aside
    wm.faces.lateral_corrections[(1, 2)] = 1
    cap = build(CaptureImages, target="{target}", max_retakes=2)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.FAILURE), max_ticks=30)
    assert (1, 2) not in wm.faces.offsets and wm.faces.lateral_corrections[(1, 2)] == 1  # not again
    assert wm.goal_for(Target(1, 2)).y == pytest.approx(0.0)
    assert wm.log.timeline[-1].text == "C1 f2: goal shift undone"


def test_capture_gives_up_when_no_frame_arrives() -> None:
    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), frame_fn=lambda r: None)  # camera blackout
    make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    cap = build(CaptureImages, target="{target}", timeout_s=2.0)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    n = tick_until(tree, status_is(cap, Status.FAILURE), max_ticks=50)
    assert n == 21 and "no usable frame" in cap.feedback_message  # t = 2.0 s (+ round-off)


def _face_view(shift_m: float, robot_y: float = 0.0, width_m: float = 1.0, floor: bool = False):
    """A ``width_m`` face (normal +x, believed centre (0.5, 0)) whose real centre is ``shift_m``
    along +y, seen from 1 m in front by the TurtleBot3 camera; the background has no depth, or
    with ``floor`` the floor (z = 0, labelled nonbridge) has where the face does not hide it."""
    from core.camera import CameraIntrinsics, RgbdFrame
    from core.labels import Label
    from robots.port import Pose2D
    from robots.spec import TurtleBot3Spec

    K = CameraIntrinsics.from_hfov(160, 120, np.deg2rad(69.0))
    T_map_cam = Pose2D(1.5, robot_y, np.pi).T() @ TurtleBot3Spec.burger().camera.T_base_cam()
    vv, uu = np.mgrid[0 : K.height, 0 : K.width]
    rays = np.stack([(uu - K.cx) / K.fx, (vv - K.cy) / K.fy, np.ones_like(uu, float)], -1)
    d = rays @ T_map_cam[:3, :3].T
    o = T_map_cam[:3, 3]
    t = (0.5 - o[0]) / d[..., 0]
    p = o + t[..., None] * d
    on = (
        (t > 0) & (np.abs(p[..., 1] - shift_m) <= width_m / 2) & (p[..., 2] >= 0) & (p[..., 2] <= 3)
    )
    depth = np.where(on, t, 0.0)
    if floor:
        t_floor = -o[2] / np.where(d[..., 2] < 0, d[..., 2], -1e-12)
        depth = np.where(~on & (d[..., 2] < 0), t_floor, depth)
    depth = depth.astype(np.float32)
    labels = np.where(on, int(Label.COLUMN), int(Label.NONBRIDGE)).astype(np.uint8)
    rgb = np.zeros((K.height, K.width, 3), np.uint8)
    return RgbdFrame(0.0, rgb, depth, K), labels, T_map_cam


@pytest.mark.parametrize("shift", [0.0, 0.12, -0.15, 0.3, -0.3])
def test_face_lateral_offset_finds_where_the_face_is_centred(shift: float) -> None:
    from mapping.face_offset import face_lateral_offset

    frame, labels, T = _face_view(shift)
    off = face_lateral_offset(frame, labels, T, np.array([0.5, 0.0]), np.array([1.0, 0.0]), 1.0)
    # +-0.3 m: one end leaves the 69-degree view at 1 m and is placed from the other end
    assert off == pytest.approx(shift, abs=0.03)


def test_face_lateral_offset_ignores_stray_column_labels_on_the_plane() -> None:
    from core.labels import Label
    from mapping.face_offset import face_lateral_offset

    frame, labels, T = _face_view(0.0, width_m=0.6)
    # a patch 0.15 m beside the face, on its plane (a mislabelled strip of floor at its foot)
    # lies beyond a gap: the face is still centred
    depth = np.array(frame.depth_m)
    h, w = labels.shape
    left = int(w * 0.05)
    depth[h - 12 :, :left] = depth[h - 12 :, int(w * 0.3)][:, None]
    labels = labels.copy()
    labels[h - 12 :, :left] = int(Label.COLUMN)
    frame = type(frame)(frame.t, frame.rgb, depth.astype(np.float32), frame.intrinsics)
    c, n = np.array([0.5, 0.0]), np.array([1.0, 0.0])
    assert face_lateral_offset(frame, labels, T, c, n, 0.6) == pytest.approx(0.0, abs=0.03)


def test_face_lateral_offset_trusts_the_view_over_a_too_narrow_map_width() -> None:
    from mapping.face_offset import face_lateral_offset

    # a 1.6 m face the map thinks 0.8 m wide (one face seen, the other extent filled square),
    # its believed centre 0.3 m off: the left end (-0.5) is seen, the right one is cut at +0.69
    frame, labels, T = _face_view(0.3, width_m=1.6)
    c, n = np.array([0.5, 0.0]), np.array([1.0, 0.0])
    off = face_lateral_offset(frame, labels, T, c, n, 0.8)
    # the visible part is wider than 0.8 m: centred on it (+0.1, towards the truth), not 0.4 m
    # from the left end (-0.1: the wrong way)
    assert off == pytest.approx(0.095, abs=0.03)


def test_face_lateral_offset_needs_column_pixels_on_the_face_plane() -> None:
    from mapping.face_offset import face_lateral_offset

    frame, labels, T = _face_view(0.1)
    c, n = np.array([0.5, 0.0]), np.array([1.0, 0.0])
    no_column = np.full_like(labels, int(Label.NONBRIDGE))  # labels, none of them column
    assert face_lateral_offset(frame, no_column, T, c, n, 1.0) is None
    assert face_lateral_offset(frame, labels, T, c + [0.5, 0.0], n, 1.0) is None  # plane 0.5 m off


@pytest.mark.parametrize("shift", [0.0, 0.2, -0.3])
def test_face_lateral_offset_without_labels_goes_by_depth_above_the_floor(shift: float) -> None:
    """Segmentation off (no labels, or every pixel unlabelled): the face is the depth on its
    plane above the floor. The floor at its foot lies on the plane's line across the whole
    view and, taken for the face, would put both its ends at the image borders."""
    from mapping.face_offset import face_lateral_offset

    frame, labels, T = _face_view(shift, floor=True)
    c, n = np.array([0.5, 0.0]), np.array([1.0, 0.0])
    unlabelled = np.zeros_like(labels)
    for lab in (None, unlabelled):
        assert face_lateral_offset(frame, lab, T, c, n, 1.0) == pytest.approx(shift, abs=0.03)
    # with the floor counted (min_z_m below it) the run spans the view: no measurement
    assert face_lateral_offset(frame, None, T, c, n, 1.0, min_z_m=-1.0) is None
    # the column labels give the same answer as depth alone
    assert face_lateral_offset(frame, labels, T, c, n, 1.0) == pytest.approx(shift, abs=0.03)


def test_a_face_offset_shifts_goal_and_face_centre_along_the_face() -> None:
    from behaviors.testing import FakeColumn, make_world
    from behaviors.world_model import Target

    wm = make_world(columns=[FakeColumn(1, (0.0, 0.0))])
    g0 = wm.goal_for(Target(1, 0))
    wm.faces.offsets[(1, 0)] = 0.2
    g1 = wm.goal_for(Target(1, 0))
    assert (g1.x - g0.x, g1.y - g0.y) == pytest.approx((0.0, 0.2))
    np.testing.assert_allclose(g1.face_center_xy - g0.face_center_xy, [0.0, 0.2])
    assert wm.goal_for(Target(1, 1)).x == pytest.approx(0.0)  # other faces keep theirs


def test_a_measured_face_centre_holds_the_goal_when_the_box_catches_up() -> None:
    from behaviors.testing import FakeColumn, make_world
    from behaviors.world_model import Target

    col = FakeColumn(1, (0.0, 0.0))
    wm = make_world(columns=[col])
    # AlignToFace measured face 0 (+x) centred at y = 0.3 (the box says 0), limit 0.5 m
    wm.faces.anchors[(1, 0)] = (0.5, 0.3, 0.5)
    assert wm.goal_for(Target(1, 0)).y == pytest.approx(0.3)
    col.center_xy = (0.0, 0.3)  # the map digests the same view: the box moves there
    assert wm.goal_for(Target(1, 0)).y == pytest.approx(0.3)  # not 0.6
    col.center_xy = (0.0, -0.6)
    assert wm.goal_for(Target(1, 0)).y == pytest.approx(-0.1)  # at most 0.5 m from the box
    assert wm.clear_shift((1, 0)) and not wm.clear_shift((1, 0))
    assert wm.goal_for(Target(1, 0)).y == pytest.approx(-0.6)
