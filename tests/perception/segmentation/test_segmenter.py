"""Segmenter (onnxruntime), OracleSegmenter and make_segmenter; the shipped model on a sim view."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from core.camera import CameraIntrinsics, RgbdFrame
from perception.segmentation import (
    MODEL_PATH,
    OracleSegmenter,
    Segmenter,
    make_segmenter,
)
from perception.segmentation.segmenter import logits_to_labels, preprocess

shipped = pytest.mark.skipif(not MODEL_PATH.is_file(), reason="shipped model not built yet")
K = CameraIntrinsics.from_hfov(64, 48, math.radians(60))


def frame(labels: np.ndarray | None) -> RgbdFrame:
    return RgbdFrame(0.0, np.zeros((48, 64, 3), np.uint8), np.ones((48, 64), np.float32), K, labels)


def test_preprocess_resizes_to_network_input() -> None:
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[:, 320:] = 255
    x = preprocess(rgb, 256, 192)
    assert x.shape == (1, 3, 192, 256) and x.dtype == np.float32
    assert x[0, 0, 0, 0] == 0.0 and x[0, 0, 0, -1] == 255.0
    assert preprocess(rgb[:192, :256], 256, 192).shape == (1, 3, 192, 256)
    with pytest.raises(ValueError, match="RGB"):
        preprocess(np.zeros((4, 4)), 4, 4)


def test_logits_to_labels_never_predicts_unlabeled() -> None:
    z = np.zeros((9, 1, 2), np.float32)
    z[0] = 10.0  # unlabeled strongest everywhere
    z[4, 0, 0] = 1.0
    z[6, 0, 1] = 2.0
    assert logits_to_labels(z).tolist() == [[4, 6]]


def test_oracle_returns_ground_truth_and_refuses_without_it() -> None:
    gt = np.full((48, 64), 4, np.uint8)
    np.testing.assert_array_equal(OracleSegmenter().segment(frame(gt)), gt)
    with pytest.raises(ValueError, match="gt_labels"):
        OracleSegmenter().segment(frame(None))


def test_make_segmenter_kinds(tmp_path: Path) -> None:
    assert isinstance(make_segmenter("oracle"), OracleSegmenter)
    with pytest.raises(ValueError, match="unknown segmenter kind"):
        make_segmenter("magic")
    with pytest.raises(FileNotFoundError, match="missing.onnx"):
        make_segmenter("model", model_path=tmp_path / "missing.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ValueError, match="bad.onnx"):
        Segmenter(bad)


@shipped
def test_shipped_model_is_small_and_described() -> None:
    assert MODEL_PATH.stat().st_size <= 10e6
    seg = Segmenter(threads=1)
    assert seg.path == MODEL_PATH
    assert "command" in seg.metadata and "seed" in seg.metadata
    assert (MODEL_PATH.parent / "MODEL_CARD.md").is_file()


@shipped
def test_shipped_model_segments_a_held_out_sim_view() -> None:
    """A close-up of a column face of viaduct_6 with unseen textures: the column is found."""
    from robots.port import Pose2D
    from robots.spec import CameraMount
    from sim.render import RaycastRenderer
    from sim.scene import build_scene
    from sim.textures import build_atlas
    from sim.world import load_world

    world = load_world("viaduct_6")
    Kv = CameraIntrinsics.from_hfov(320, 240, world.camera.hfov_rad)
    renderer = RaycastRenderer(build_scene(world), build_atlas(777), Kv, threads=1)
    col = world.columns[0]  # C1 at (3, -2.5); look at its -x face from 1.5 m
    T = Pose2D(col.x - 0.5 - 1.5, col.y + 0.3, 0.0).T() @ CameraMount(x_m=0.0).T_base_cam()
    rgb, _, gt = renderer.render(T)
    seg = make_segmenter("model", threads=2)
    pred = seg.predict(rgb)
    assert pred.shape == gt.shape and pred.dtype == np.uint8
    column = gt == 4
    assert column.mean() > 0.2
    # the shipped model: 78.3 % column accuracy pooled on the held-out worlds (MODEL_CARD.md,
    # short of the 97 %); this guards against regressions below that
    assert (pred[column] == 4).mean() > 0.7
    labelled = gt > 0
    assert (pred[labelled] == gt[labelled]).mean() > 0.4
    p = seg.predict_proba(rgb)
    assert p.shape == (9, 240, 320)
    np.testing.assert_allclose(p.sum(axis=0), 1.0, atol=1e-4)
    assert (p.argmax(axis=0) == pred).mean() > 0.95  # bilinear vs nearest differ at edges only
    seg_frame = seg.segment(RgbdFrame(0.0, rgb, np.zeros(gt.shape, np.float32), Kv, None))
    np.testing.assert_array_equal(seg_frame, pred)


@shipped
def test_shipped_model_metadata_names_no_machine_paths() -> None:
    """The commands in the metadata are the card's: relative folders, no absolute paths."""
    meta = Segmenter(threads=1).metadata
    for key, value in meta.items():
        assert "/tmp/" not in value and "/work/" not in value and "../" not in value, key
    assert "--real data/sbciv_dev" in meta["command"] and "--init" in meta["command"]


def test_network_threads_sleep_between_operators() -> None:
    """No busy-waiting: on two shared cores spinning threads doubled the network's CPU time and
    took it from SLAM and the local-BA worker (benchmarks/perception_speed.py)."""
    opts = Segmenter(threads=2)._session.get_session_options()
    assert opts.get_session_config_entry("session.intra_op.allow_spinning") == "0"


# --- SegmentationJob: the segmentation beside other work -----------------------------------------
class _Recording:
    """Labels from the frame's ground truth; records the thread of each call."""

    def __init__(self) -> None:
        self.threads: list[int] = []

    def segment(self, f: RgbdFrame) -> np.ndarray:
        import threading

        self.threads.append(threading.get_ident())
        if f.gt_labels is None:
            raise ValueError("no labels in this frame")
        return f.gt_labels


def test_a_background_job_gives_the_plain_call_s_labels_on_another_thread() -> None:
    import threading

    from perception.segmentation.segmenter import SegmentationJob

    labels = np.arange(48 * 64, dtype=np.uint8).reshape(48, 64)
    seg = _Recording()
    background = SegmentationJob(seg, frame(labels)).result()
    inline = SegmentationJob(seg, frame(labels), background=False).result()
    np.testing.assert_array_equal(background, inline)
    assert seg.threads[0] != threading.get_ident() and seg.threads[1] == threading.get_ident()


def test_a_job_raises_at_result_what_segment_raised_and_wait_does_not() -> None:
    from perception.segmentation.segmenter import SegmentationJob

    job = SegmentationJob(_Recording(), frame(None))
    job.wait()
    with pytest.raises(ValueError, match="no labels"):
        job.result()
    seg = _Recording()
    SegmentationJob(seg, frame(None), background=False).wait()
    assert seg.threads == []  # not in the background: nothing runs until result()


def test_the_segmentation_thread_is_made_again_in_a_forked_child() -> None:
    import os

    from perception.segmentation.segmenter import SegmentationJob, segmentation_thread

    labels = np.ones((48, 64), np.uint8)
    SegmentationJob(_Recording(), frame(labels)).result()  # the parent's thread exists
    parent = segmentation_thread()
    pid = os.fork()
    if pid == 0:  # the child: a job must run (a thread of the parent's pool would never)
        code = 1
        try:
            ok = segmentation_thread() is not parent
            fut = segmentation_thread().submit(np.ones, 3)
            code = 0 if ok and fut.result(timeout=10).sum() == 3 else 1
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    assert segmentation_thread() is parent
