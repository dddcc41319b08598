"""Segmentation scores: confusion matrix, per-class pixel accuracy (the paper's Table 3), IoU, mIoU.

Class 0 (``unlabeled``) is ignored in ground truth, as in the Tokaido benchmark: pixels whose true
label is 0 count nowhere. Pixel accuracy of a class is its recall, TP / (TP + FN), which is what the
paper reports per class; IoU is TP / (TP + FN + FP).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels import LABEL_NAMES, NUM_CLASSES

IGNORE_ID = 0
"""Ground-truth id that is excluded from every score."""

BRIDGE_IDS: tuple[int, ...] = (2, 3, 4, 5, 6, 7)
"""slab, beam, column, nonstructural, rail, sleeper: the "bridge" side of bridge-vs-background
(every other id that is not ignored, nonbridge and other, is background)."""


def confusion_matrix(
    gt: np.ndarray, pred: np.ndarray, num_classes: int = NUM_CLASSES, ignore_id: int = IGNORE_ID
) -> np.ndarray:
    """(C, C) int64 counts, rows = ground truth, columns = prediction; ``ignore_id`` rows dropped."""
    gt = np.asarray(gt).ravel().astype(np.int64)
    pred = np.asarray(pred).ravel().astype(np.int64)
    if gt.shape != pred.shape:
        raise ValueError(f"ground truth has {gt.size} pixels, prediction {pred.size}")
    keep = (gt != ignore_id) & (gt >= 0) & (gt < num_classes) & (pred >= 0) & (pred < num_classes)
    idx = gt[keep] * num_classes + pred[keep]
    return np.bincount(idx, minlength=num_classes * num_classes).reshape(num_classes, num_classes)


@dataclass(frozen=True)
class SegScores:
    """Scores of one confusion matrix; NaN for a class that never occurs (and is never predicted)."""

    confusion: np.ndarray
    """(C, C) int64, rows = ground truth, columns = prediction."""
    pixel_accuracy: np.ndarray
    """(C,) recall per class, TP / (TP + FN); NaN where the class has no ground-truth pixel."""
    iou: np.ndarray
    """(C,) TP / (TP + FN + FP); NaN where the class is absent from both truth and prediction."""
    overall_accuracy: float
    """Correct labelled pixels / labelled pixels."""
    support: np.ndarray
    """(C,) ground-truth pixels per class."""

    @property
    def miou(self) -> float:
        """Mean IoU over classes present in the ground truth (ignored id excluded)."""
        present = self.support > 0
        present[IGNORE_ID] = False
        return float(np.mean(self.iou[present])) if present.any() else float("nan")

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary keyed by class name."""

        def clean(x: float) -> float | None:
            return None if np.isnan(x) else round(float(x), 5)

        return {
            "pixel_accuracy": {
                n: clean(a) for n, a in zip(LABEL_NAMES, self.pixel_accuracy) if n != "unlabeled"
            },
            "iou": {n: clean(a) for n, a in zip(LABEL_NAMES, self.iou) if n != "unlabeled"},
            "support": {n: int(s) for n, s in zip(LABEL_NAMES, self.support) if n != "unlabeled"},
            "miou": clean(self.miou),
            "overall_accuracy": clean(self.overall_accuracy),
            "confusion": self.confusion.tolist(),
        }


def scores_from_confusion(cm: np.ndarray) -> SegScores:
    """Per-class accuracy and IoU of a confusion matrix (rows = truth)."""
    cm = np.asarray(cm, dtype=np.int64)
    tp = np.diag(cm).astype(np.float64)
    support = cm.sum(axis=1)
    predicted = cm.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        acc = np.where(support > 0, tp / np.maximum(support, 1), np.nan)
        union = support + predicted - tp
        iou = np.where(union > 0, tp / np.maximum(union, 1), np.nan)
    total = support.sum()
    overall = float(tp.sum() / total) if total > 0 else float("nan")
    return SegScores(cm, acc, iou, overall, support)


def binary_scores(cm: np.ndarray, positive: tuple[int, ...]) -> dict[str, float]:
    """IoU, recall and precision of the union of ``positive`` ids against everything else, from a
    (C, C) confusion matrix (rows = truth); NaN where undefined. With ``BRIDGE_IDS`` this is the
    bridge-vs-background score: a pier called girder still counts as bridge."""
    cm = np.asarray(cm, dtype=np.int64)
    pos = np.zeros(cm.shape[0], bool)
    pos[list(positive)] = True
    tp = float(cm[np.ix_(pos, pos)].sum())
    fn = float(cm[np.ix_(pos, ~pos)].sum())
    fp = float(cm[np.ix_(~pos, pos)].sum())

    def ratio(a: float, b: float) -> float:
        return a / b if b > 0 else float("nan")

    return {
        "iou": ratio(tp, tp + fn + fp),
        "recall": ratio(tp, tp + fn),
        "precision": ratio(tp, tp + fp),
    }


def class_scores(cm: np.ndarray, class_id: int) -> dict[str, float]:
    """IoU, recall and precision of one class from a (C, C) confusion matrix (rows = truth)."""
    return binary_scores(cm, (class_id,))


def score(gt: np.ndarray, pred: np.ndarray, num_classes: int = NUM_CLASSES) -> SegScores:
    """Scores of one label image (or a stack) against its ground truth."""
    return scores_from_confusion(confusion_matrix(gt, pred, num_classes))


def format_scores(scores: SegScores, title: str = "") -> str:
    """A plain-text table: pixel accuracy and IoU per class, mIoU, then the confusion matrix."""
    names = [n for i, n in enumerate(LABEL_NAMES) if i != IGNORE_ID]
    lines = [title] if title else []
    lines.append(f"{'class':<14}{'pixel acc %':>12}{'IoU %':>9}{'pixels':>12}")

    def pct(x: float) -> str:
        return "     -" if np.isnan(x) else f"{100 * x:6.2f}"

    for i, name in enumerate(names, start=1):
        lines.append(
            f"{name:<14}{pct(scores.pixel_accuracy[i]):>12}{pct(scores.iou[i]):>9}"
            f"{int(scores.support[i]):>12}"
        )
    lines.append(f"{'mIoU':<14}{'':>12}{pct(scores.miou):>9}")
    lines.append(f"{'overall acc':<14}{pct(scores.overall_accuracy):>12}")
    lines.append("")
    lines.append("confusion matrix (rows = truth, columns = prediction, % of row):")
    short = [n[:6] for n in names]
    lines.append(" " * 14 + "".join(f"{s:>8}" for s in short))
    cm = scores.confusion[1:, 1:].astype(np.float64)
    rows = scores.confusion[1:].sum(axis=1, keepdims=True).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(rows > 0, cm / np.maximum(rows, 1), 0.0)
    for name, row, n in zip(names, frac, rows[:, 0]):
        cells = "".join(f"{100 * v:8.1f}" if n > 0 else f"{'-':>8}" for v in row)
        lines.append(f"{name:<14}{cells}")
    return "\n".join(lines)
