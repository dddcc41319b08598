"""Logit-offset calibration: the exact sweep, the chosen offset on hand-made margins, the folded
ONNX graph, and ``bridge-inspect seg calibrate`` end to end."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from core.labels import Label
from perception.segmentation import MODEL_PATH, Segmenter
from perception.segmentation.calibrate import (
    CalibrationConfig,
    calibrate,
    fold_offsets,
    labels_with_offsets,
    nearest_index_map,
    sweep_offset,
)
from perception.segmentation.metrics import confusion_matrix

onnx = pytest.importorskip("onnx")


def margins_view(column_margins: list[float], nonbridge_margins: list[float]) -> tuple:
    """One 1xN view: logit(column) - logit(nonbridge) = the given margins, other classes far
    below; ground truth column for the first list, nonbridge for the second."""
    m = np.array(column_margins + nonbridge_margins, np.float32)
    logits = np.full((9, 1, m.size), -10.0, np.float32)
    logits[Label.NONBRIDGE] = 0.0
    logits[Label.COLUMN] = m
    gt = np.array(
        [[Label.COLUMN] * len(column_margins) + [Label.NONBRIDGE] * len(nonbridge_margins)]
    )
    return logits, gt.astype(np.uint8)


def test_sweep_counts_hand_made_margins() -> None:
    view = margins_view([-1.01, 0.49, 0.99], [-0.31, -0.71])
    cms = sweep_offset([view], Label.COLUMN, np.zeros(9), np.array([-0.6, 0.0, 0.5, 1.02]))
    col, nb = Label.COLUMN, Label.NONBRIDGE
    # (TP, FN, FP) of column at each offset, counted by hand
    want = [(1, 2, 0), (2, 1, 0), (2, 1, 1), (3, 0, 2)]
    got = [(cm[col, col], cm[col, nb], cm[nb, col]) for cm in cms]
    assert got == want
    assert all(cm.sum() == 5 for cm in cms)


def test_sweep_equals_brute_force_with_upsampling() -> None:
    rng = np.random.default_rng(3)
    views = []
    for _ in range(3):
        logits = rng.normal(0, 1.5, (9, 6, 8)).astype(np.float32)
        gt = rng.integers(0, 9, (15, 20)).astype(np.uint8)  # 0 = unlabeled, ignored
        views.append((logits, gt))
    offsets = np.zeros(9)
    offsets[Label.BEAM] = 0.4
    candidates = np.array([-1.0, -0.3, 0.0, 0.7, 2.0])
    cms = sweep_offset(views, Label.COLUMN, offsets, candidates)
    for cm, t in zip(cms, candidates):
        b = offsets.copy()
        b[Label.COLUMN] = t
        want = np.zeros((9, 9), np.int64)
        for logits, gt in views:
            lab = cv2.resize(
                labels_with_offsets(logits, b), (20, 15), interpolation=cv2.INTER_NEAREST
            )
            want += confusion_matrix(gt, lab)
        np.testing.assert_array_equal(cm, want)
    idx = nearest_index_map((6, 8), (15, 20))
    assert idx.shape == (15, 20) and idx.min() == 0 and idx.max() == 47


def test_calibrate_picks_the_hand_computed_offset() -> None:
    # column IoU: b = 0 -> 2/3; (0.31, 0.71] -> 2/4; (0.71, 1.01] -> 2/5; > 1.01 -> 3/5
    view = margins_view([-1.01, 0.49, 0.99], [-0.31, -0.71])
    best_iou = calibrate([view], CalibrationConfig(step=0.02, max_offset=2.0))
    assert best_iou.offsets[Label.COLUMN] == pytest.approx(0.0)
    assert best_iou.after.iou[Label.COLUMN] == pytest.approx(2 / 3)
    full_recall = calibrate([view], CalibrationConfig(min_recall=1.0, step=0.02, max_offset=2.0))
    assert full_recall.offsets[Label.COLUMN] == pytest.approx(1.02)  # first grid value > 1.01
    assert full_recall.constraint_met
    assert full_recall.before.iou[Label.COLUMN] == pytest.approx(2 / 3)
    assert full_recall.after.iou[Label.COLUMN] == pytest.approx(3 / 5)
    assert full_recall.after.pixel_accuracy[Label.COLUMN] == pytest.approx(1.0)
    assert np.count_nonzero(full_recall.offsets) == 1
    # nothing reaches 100 % recall within +-0.5: the constraint is dropped and said so
    capped = calibrate([view], CalibrationConfig(min_recall=1.0, step=0.02, max_offset=0.5))
    assert not capped.constraint_met and capped.offsets[Label.COLUMN] == pytest.approx(0.0)


def tiny_model(h: int = 4, w: int = 5, seed: int = 0, kernel: int = 1, relu: bool = False) -> Any:
    """rgb (1,3,h,w) -> kernel x kernel conv (-> relu) -> logits (1,9,h,w); labels = argmax over
    ids 1.. + 1, uint8, the shipped model's output layout. A 3x3 kernel is not mirror-symmetric."""
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(seed)
    weight = numpy_helper.from_array(
        rng.normal(0, 0.02, (9, 3, kernel, kernel)).astype(np.float32), "W"
    )
    bias = numpy_helper.from_array(rng.normal(0, 1, 9).astype(np.float32), "B")
    consts = [
        numpy_helper.from_array(np.array([v], np.int64), n)
        for n, v in (("start", 1), ("end", 9), ("axis", 1))
    ]
    one = numpy_helper.from_array(np.array(1, np.int64), "one")
    nodes = [
        helper.make_node(
            "Conv", ["rgb", "W", "B"], ["feat" if relu else "logits"], pads=[kernel // 2] * 4
        ),
        *([helper.make_node("Relu", ["feat"], ["logits"])] if relu else []),
        helper.make_node("Slice", ["logits", "start", "end", "axis"], ["sliced"]),
        helper.make_node("ArgMax", ["sliced"], ["amax"], axis=1, keepdims=0),
        helper.make_node("Add", ["amax", "one"], ["ids"]),
        helper.make_node("Cast", ["ids"], ["labels"], to=TensorProto.UINT8),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny",
        [helper.make_tensor_value_info("rgb", TensorProto.FLOAT, [1, 3, h, w])],
        [
            helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 9, h, w]),
            helper.make_tensor_value_info("labels", TensorProto.UINT8, [1, h, w]),
        ],
        [weight, bias, *consts, one],
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])


def test_folded_model_is_argmax_of_offset_logits(tmp_path: Path) -> None:
    raw = tmp_path / "raw.onnx"
    onnx.save(tiny_model(), str(raw))
    b = np.array([0, 0.3, -0.2, 0, 1.5, 0, -0.7, 0, 0], np.float32)
    folded = tmp_path / "cal.onnx"
    onnx.save(fold_offsets(onnx.load(str(raw)), b), str(folded))
    seg0, seg1 = Segmenter(raw, threads=1), Segmenter(folded, threads=1)
    rgb = np.random.default_rng(1).integers(0, 256, (4, 5, 3)).astype(np.uint8)
    z0, z1 = seg0.logits(rgb), seg1.logits(rgb)
    np.testing.assert_allclose(z1 - z0, np.broadcast_to(b[:, None, None], z0.shape), atol=1e-6)
    want = labels_with_offsets(z0, b)
    np.testing.assert_array_equal(seg1.predict(rgb), want)
    assert not np.array_equal(seg0.predict(rgb), want)  # the offsets change some labels
    assert seg1.metadata["logit_offsets"].split(",")[4] == "1.5000"
    twice = fold_offsets(onnx.load(str(folded)), b)  # a second calibration adds to the first
    meta = {p.key: p.value for p in twice.metadata_props}
    assert meta["logit_offsets"].split(",")[4] == "3.0000"
    with pytest.raises(ValueError, match="no node produces 'scores'"):
        fold_offsets(tiny_model(), b, logits_name="scores")


def test_seg_calibrate_command(tmp_path: Path, capsys) -> None:
    from executive.cli import main

    data = tmp_path / "val"
    argv = ["seg", "dataset", "--worlds", "viaduct_2", "--out", str(data), "--frames", "3"]
    assert main([*argv, "--width", "160", "--height", "120", "--no-photometric"]) == 0
    out, report = tmp_path / "cal.onnx", tmp_path / "cal.json"
    argv = ["seg", "calibrate", "--data", str(data), "--model", str(MODEL_PATH), "--out", str(out)]
    assert main([*argv, "--step", "0.1", "--max-offset", "1", "--json", str(report)]) == 0
    r = json.loads(report.read_text())
    assert r["views"] == 3 and r["folders"] == ["viaduct_2"]
    assert r["check"]["argmax_agreement"] == 1.0 and r["check"]["sweep_matches_calibrated_model"]
    assert set(r["offsets"]) >= {"column"} and abs(r["offsets"]["column"]) <= 1.0
    assert r["after"]["iou"]["column"] >= r["before"]["iou"]["column"]
    assert Segmenter(out).metadata["calibration_folders"] == "viaduct_2"
    assert "offsets: " in capsys.readouterr().out


def test_train_can_calibrate_at_its_end(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from executive.cli import main

    data = tmp_path / "set"
    argv = ["seg", "dataset", "--worlds", "random", "viaduct_2", "--random-worlds", "1"]
    assert (
        main([*argv, "--out", str(data), "--frames", "4", "--width", "160", "--height", "120"]) == 0
    )
    out, history = tmp_path / "m.onnx", tmp_path / "h.json"
    argv = ["seg", "train", "--data", str(data), "--out", str(out), "--epochs", "1", "--batch", "2"]
    argv += ["--threads", "1", "--input-size", "128x96", "--crop", "none", "--val-fraction", "0.5"]
    argv += ["--channels", "8,8,16,16,24,16", "--history", str(history)]
    assert main([*argv, "--calibrate-min-recall", "0.97"]) == 0
    cal = json.loads(history.read_text())["calibration"]
    assert cal["check"]["argmax_agreement"] == 1.0
    seg = Segmenter(out, threads=1)
    assert seg.metadata["calibration_folders"] == "random_0000"
    offsets = [float(v) for v in seg.metadata["logit_offsets"].split(",")]
    assert offsets[Label.COLUMN] == pytest.approx(cal["offsets"]["column"], abs=1e-4)
