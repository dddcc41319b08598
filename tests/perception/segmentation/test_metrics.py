"""Confusion matrix, per-class pixel accuracy and IoU on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.segmentation.metrics import (
    confusion_matrix,
    format_scores,
    score,
    scores_from_confusion,
)


def test_confusion_matrix_counts_and_ignores_unlabeled() -> None:
    gt = np.array([[4, 4, 4, 1], [1, 0, 0, 6]])
    pred = np.array([[4, 4, 1, 1], [4, 4, 5, 6]])
    cm = confusion_matrix(gt, pred)
    assert cm.shape == (9, 9)
    assert cm[4, 4] == 2 and cm[4, 1] == 1
    assert cm[1, 1] == 1 and cm[1, 4] == 1
    assert cm[6, 6] == 1
    assert cm[0].sum() == 0  # unlabeled truth counts nowhere
    assert cm.sum() == 6


def test_scores_hand_computed() -> None:
    gt = np.array([4, 4, 4, 4, 1, 1, 7, 0])
    pred = np.array([4, 4, 4, 1, 1, 4, 1, 4])
    s = score(gt, pred)
    # column: TP 3, FN 1, FP 1 (the nonbridge pixel predicted column; the unlabeled one is ignored)
    assert s.pixel_accuracy[4] == pytest.approx(3 / 4)
    assert s.iou[4] == pytest.approx(3 / 5)
    # nonbridge: TP 1, FN 1, FP 2 (one column, one sleeper pixel)
    assert s.pixel_accuracy[1] == pytest.approx(1 / 2)
    assert s.iou[1] == pytest.approx(1 / 4)
    # sleeper: never right
    assert s.pixel_accuracy[7] == 0.0 and s.iou[7] == 0.0
    assert s.overall_accuracy == pytest.approx(4 / 7)
    assert s.miou == pytest.approx((3 / 5 + 1 / 4 + 0.0) / 3)
    assert math.isnan(s.pixel_accuracy[6])  # rail absent
    assert s.as_dict()["pixel_accuracy"]["rail"] is None


def test_scores_accumulate_over_confusions() -> None:
    a = confusion_matrix(np.array([4, 4]), np.array([4, 1]))
    b = confusion_matrix(np.array([4, 2]), np.array([4, 2]))
    s = scores_from_confusion(a + b)
    assert s.pixel_accuracy[4] == pytest.approx(2 / 3)
    assert s.pixel_accuracy[2] == 1.0


def test_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="pixels"):
        confusion_matrix(np.zeros((2, 2)), np.zeros((2, 3)))


def test_format_scores_lists_every_class() -> None:
    text = format_scores(score(np.array([4, 1, 2]), np.array([4, 1, 1])), "t")
    for name in (
        "nonbridge",
        "slab",
        "beam",
        "column",
        "nonstructural",
        "rail",
        "sleeper",
        "other",
    ):
        assert name in text
    assert "confusion matrix" in text
    assert "100.00" in text  # column


def test_bridge_vs_background_hand_computed() -> None:
    from perception.segmentation.metrics import BRIDGE_IDS, binary_scores, class_scores

    # truth: 1 nonbridge, 4 column, 3 beam, 2 slab, 0 unlabeled (ignored)
    gt = np.array([[1, 1, 4, 4], [3, 3, 2, 0]])
    pred = np.array([[1, 3, 4, 1], [4, 7, 1, 4]])
    cm = confusion_matrix(gt, pred)
    # bridge truth at (0,2) (0,3) (1,0) (1,1) (1,2); predicted bridge at (0,1) (0,2) (1,0) (1,1)
    # (the ignored (1,3) counts nowhere): TP = 3 ((0,2), (1,0), (1,1)), FN = 2, FP = 1
    b = binary_scores(cm, BRIDGE_IDS)
    assert b["iou"] == pytest.approx(3 / 6)
    assert b["recall"] == pytest.approx(3 / 5)
    assert b["precision"] == pytest.approx(3 / 4)
    # the column alone: truth (0,2) (0,3), predicted (0,2) (1,0): TP 1, FN 1, FP 1
    c = class_scores(cm, 4)
    assert (c["iou"], c["recall"], c["precision"]) == pytest.approx((1 / 3, 1 / 2, 1 / 2))
    empty = binary_scores(np.zeros((9, 9), np.int64), BRIDGE_IDS)
    assert np.isnan(empty["iou"]) and np.isnan(empty["precision"])
