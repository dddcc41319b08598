"""perceive_step with the segmentation beside SLAM tracking: it overlaps, it gives what the
sequential step gives, and its errors are handled as the sequential step's are."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest

from behaviors.perception import perceive_step
from behaviors.testing import FakeRobot, make_world
from behaviors.world_model import World
from perception.slam.types import TrackingState


class _Handshake:
    """A SLAM and a segmenter that meet: ``track`` waits (up to ``timeout_s``) for ``segment``
    to have started, which it can only do when the two run at the same time."""

    def __init__(self, wm: World, timeout_s: float) -> None:
        self.started = threading.Event()
        self.met: list[bool] = []
        self.threads: dict[str, int] = {}
        self._track, self._segment = wm.services.slam.track, wm.services.segmenter.segment
        self.timeout_s = timeout_s

    def track(self, frame, odom=None):
        self.threads["slam"] = threading.get_ident()
        self.met.append(self.started.wait(self.timeout_s))
        return self._track(frame, odom)

    def segment(self, frame):
        self.threads["seg"] = threading.get_ident()
        self.started.set()
        return self._segment(frame)


def _handshake_world(timeout_s: float) -> tuple[World, _Handshake]:
    wm = make_world()
    h = _Handshake(wm, timeout_s)
    wm.services.slam.track = h.track  # type: ignore[method-assign]
    wm.services.segmenter.segment = h.segment  # type: ignore[method-assign]
    return wm, h


def test_the_segmentation_runs_while_slam_tracks_the_same_frame() -> None:
    wm, h = _handshake_world(timeout_s=10.0)
    wm.log.tick_index = 1
    assert perceive_step(wm, concurrent_segmentation=True)
    assert h.met == [True] and h.threads["seg"] != h.threads["slam"]
    assert wm.perception.tracking is TrackingState.OK and wm.perception.labels is not None


def test_the_sequential_step_segments_after_tracking_in_its_own_thread() -> None:
    wm, h = _handshake_world(timeout_s=0.05)
    assert perceive_step(wm, concurrent_segmentation=False)
    assert h.met == [False] and h.threads["seg"] == h.threads["slam"] == threading.get_ident()


def _raising_segmenter(wm: World) -> None:
    def broken(frame):
        time.sleep(0.01)  # still running when the tracking is done
        raise IndexError("index 480 is out of bounds")

    wm.services.segmenter.segment = broken  # type: ignore[method-assign]


@pytest.mark.parametrize("concurrent", [True, False])
def test_a_raising_segmenter_is_counted_as_a_perception_error(concurrent: bool) -> None:
    wm = make_world()
    wm.log.tick_index = 1
    assert perceive_step(wm, concurrent_segmentation=concurrent)  # a good frame first
    labels, frame_tick = wm.perception.labels, wm.perception.frame_tick
    _raising_segmenter(wm)
    for _ in range(3):
        wm.log.tick_index += 1
        assert not perceive_step(wm, concurrent_segmentation=concurrent)
    assert wm.log.stats["perception_errors"] == 3 and wm.log.stats["consecutive_errors"] == 3
    assert wm.perception.tracking is TrackingState.LOST
    assert wm.perception.labels is labels and wm.perception.frame_tick == frame_tick
    errors = [e.text for e in wm.log.timeline if e.text.startswith("segmentation raised")]
    assert errors and errors[0].startswith("segmentation raised IndexError")


def test_a_raising_slam_leaves_no_segmentation_running_behind_the_step() -> None:
    wm = make_world()
    done = threading.Event()
    segment = wm.services.segmenter.segment

    def slow(frame):
        time.sleep(0.05)
        try:
            return segment(frame)
        finally:
            done.set()

    def broken(frame, odom=None):
        raise ValueError("no keypoints")

    wm.services.segmenter.segment = slow  # type: ignore[method-assign]
    wm.services.slam.track = broken  # type: ignore[method-assign]
    assert not perceive_step(wm, concurrent_segmentation=True)
    assert done.is_set()  # the step waited for the segmentation it had started
    assert wm.log.stats["perception_errors"] == 1
    assert wm.log.timeline[0].text.startswith("SLAM raised ValueError")


def test_seg_ms_is_what_the_segmentation_took_not_the_wait_for_it() -> None:
    wm = make_world()
    segment, track = wm.services.segmenter.segment, wm.services.slam.track

    def slow_segment(frame):
        time.sleep(0.02)
        return segment(frame)

    def slow_track(frame, odom=None):
        time.sleep(0.2)
        return track(frame, odom)

    wm.services.segmenter.segment = slow_segment  # type: ignore[method-assign]
    wm.services.slam.track = slow_track  # type: ignore[method-assign]
    assert perceive_step(wm, concurrent_segmentation=True)
    assert 20.0 <= wm.log.stats["seg_ms"] < 150.0  # done long before the tracking


# --- the real SLAM and network: the same labels and the same track -----------------------------
def _real_world(robot: FakeRobot) -> World:
    from perception.segmentation.segmenter import Segmenter
    from perception.slam import Slam
    from perception.slam.types import SlamParams

    wm = make_world(robot=robot)
    slam = Slam(robot.intrinsics, SlamParams(ba_async=False), T_base_cam=robot.T_base_cam)
    services = dataclasses.replace(wm.services, slam=slam, segmenter=Segmenter(threads=2))
    return World(services)


def _room_robot() -> FakeRobot:
    from perception.slam.testing import render

    def frame(robot: FakeRobot):
        T = robot.true_pose.T() @ robot.T_base_cam
        return render(T, robot.intrinsics, t=robot.t)

    return FakeRobot(size=(320, 240), frame_fn=frame)


def _drive(wm: World, concurrent: bool, frames: int) -> list[dict]:
    robot = wm.services.robot
    robot.drive(0.1, 0.15)
    out = []
    for k in range(frames):
        wm.log.tick_index = k + 1
        assert perceive_step(wm, concurrent_segmentation=concurrent)
        per = wm.perception
        tr = per.track
        out.append(
            {
                "labels": np.array(per.labels),
                "T": None if tr.T_map_cam is None else np.array(tr.T_map_cam),
                "ids": np.array(tr.point_ids),
                "pixels": np.array(tr.pixels),
                "state": tr.state,
                "pose": (per.pose.x, per.pose.y, per.pose.yaw),
            }
        )
        robot.step(0.1)
    wm.services.slam.close()
    return out


def test_the_concurrent_step_gives_the_sequential_labels_and_track() -> None:
    pytest.importorskip("onnxruntime")
    a = _drive(_real_world(_room_robot()), concurrent=True, frames=6)
    b = _drive(_real_world(_room_robot()), concurrent=False, frames=6)
    assert all(f["state"] is TrackingState.OK for f in a)
    assert len(np.unique(a[-1]["labels"])) > 1  # the network labels the room, not one class
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa["labels"], fb["labels"])
        np.testing.assert_array_equal(fa["T"], fb["T"])
        np.testing.assert_array_equal(fa["ids"], fb["ids"])
        np.testing.assert_array_equal(fa["pixels"], fb["pixels"])
        assert fa["pose"] == fb["pose"]
