"""Image quality figures on synthetic RGB-D frames with known answers, and CaptureImages'
retake / give-up logic."""

from __future__ import annotations

import math

import cv2
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.capture import CaptureImages, QualityLimits, check_quality, image_quality, sharpness
from behaviors.perception import Perceive
from behaviors.testing import FakeColumn, FakeRobot, build, make_world, status_is, tick_until
from behaviors.world_model import Target
from perception.camera import CameraIntrinsics, RgbdFrame
from perception.labels import Label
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


def test_capture_retakes_failing_images_and_marks_the_face_done() -> None:
    good, blurred = plane_frame(0.96), plane_frame(0.96, blur=4)
    wm, caps = _capture_world([good, good, good, good, blurred, blurred, good, good])
    cap = build(CaptureImages, target="{target}", count=3, settle_s=0.3)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.SUCCESS), max_ticks=30)
    # frames 1-3 pass while settling (0.3 s), 4 is taken, 5-6 are blurred (retakes), 7-8 taken
    assert len(caps) == 3 and [m["retakes"] for _, m in caps] == [0, 2, 0]
    meta = caps[0][1]
    assert (
        meta["column"] == 1 and meta["face"] == 2 and meta["goal"] == pytest.approx([1.5, 0.0, 0.0])
    )
    assert meta["quality"]["distance_m"] == pytest.approx(0.96, abs=1e-3)
    assert (1, 2) in wm.faces_done


def test_capture_fails_after_max_retakes_so_the_tree_can_realign() -> None:
    wm, caps = _capture_world([plane_frame(0.96, math.radians(40))])
    cap = build(CaptureImages, target="{target}", max_retakes=2)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    tick_until(tree, status_is(cap, Status.FAILURE), max_ticks=30)
    assert caps == [] and "view_angle" in cap.feedback_message and (1, 2) not in wm.faces_done


def test_capture_gives_up_when_no_frame_arrives() -> None:
    robot = FakeRobot(pose=Pose2D(1.5, 0.0, 0.0), frame_fn=lambda r: None)  # camera blackout
    make_world(columns=[FakeColumn(1, (3.0, 0.0))], robot=robot)
    py_trees.blackboard.Blackboard.set("/target", Target(1, 2))
    cap = build(CaptureImages, target="{target}", timeout_s=2.0)
    tree = py_trees.composites.Sequence("s", memory=False, children=[build(Perceive), cap])
    n = tick_until(tree, status_is(cap, Status.FAILURE), max_ticks=50)
    assert n == 21 and "no usable frame" in cap.feedback_message  # t = 2.0 s (+ round-off)
