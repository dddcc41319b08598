"""FrameAssembler: colour/depth(/labels) pairing by stamp, without DDS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from robots.ros2.convert import depth_to_image, labels_to_image, rgb_to_image, s_to_stamp
from robots.ros2.frames import FrameAssembler

K = CameraIntrinsics.from_hfov(8, 6, math.radians(60.0))


def colour(t: float, value: int = 0, w: int = 8, h: int = 6):  # noqa: ANN201
    return rgb_to_image(np.full((h, w, 3), value, np.uint8), s_to_stamp(t), "cam")


def depth(t: float, metres: float = 1.0, w: int = 8, h: int = 6):  # noqa: ANN201
    return depth_to_image(np.full((h, w), metres, np.float32), s_to_stamp(t), "cam")


def test_pairs_in_either_order_and_hands_each_frame_out_once() -> None:
    fa = FrameAssembler()
    fa.set_intrinsics(K)
    assert fa.add("colour", colour(1.0, 10)) is None  # depth not there yet
    frame = fa.add("depth", depth(1.0, 2.5))
    assert frame is not None and frame.t == 1.0 and frame.rgb[0, 0, 0] == 10
    assert frame.depth_m[0, 0] == pytest.approx(2.5) and frame.intrinsics == K
    fa.add("depth", depth(2.0))
    fa.add("colour", colour(2.0, 20))
    taken = fa.take()
    assert taken is not None and taken.t == 2.0, "the newest frame wins"
    assert fa.take() is None
    assert (fa.paired, fa.returned) == (2, 1)


def test_tolerance_and_lost_partners() -> None:
    fa = FrameAssembler(tolerance_s=0.015)
    fa.set_intrinsics(K)
    fa.add("colour", colour(1.000))
    assert fa.add("depth", depth(1.020)) is None  # 20 ms apart: not one frame
    assert fa.add("depth", depth(1.010)) is not None  # 10 ms: one frame
    # colour 2.0 lost; depth 2.0 waits, then colour 2.033 pairs with depth 2.033 only
    fa.add("depth", depth(2.0))
    fa.add("depth", depth(2.033))
    frame = fa.add("colour", colour(2.033))
    assert frame is not None and frame.t == pytest.approx(2.033)


def test_labels_are_waited_for_when_asked() -> None:
    fa = FrameAssembler(with_labels=True)
    fa.set_intrinsics(K)
    fa.add("colour", colour(1.0))
    assert fa.add("depth", depth(1.0)) is None
    labels = labels_to_image(np.full((6, 8), 4, np.uint8), s_to_stamp(1.0), "cam")
    frame = fa.add("labels", labels)
    assert frame is not None and frame.gt_labels is not None and int(frame.gt_labels[2, 2]) == 4


def test_no_frame_before_camera_info_and_size_mismatch_is_rejected() -> None:
    fa = FrameAssembler()
    fa.add("colour", colour(1.0))
    assert fa.add("depth", depth(1.0)) is None  # no intrinsics yet
    fa.set_intrinsics(K)
    fa.add("colour", colour(2.0, w=8, h=6))
    assert fa.add("depth", depth(2.0, w=4, h=3)) is None
    assert fa.rejected == 1 and "depth 4x3" in fa.last_reject
    assert fa.camera_age_s() < 1.0
