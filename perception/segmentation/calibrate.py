"""Per-class logit offsets (prior / decision-threshold calibration) chosen on validation views.

A network trained with class weights and crops has its decision boundaries where training put
them, not where a given score is best. Adding a constant ``b_c`` to class ``c``'s logit before
the arg-max moves the boundary of that class alone. ``calibrate`` chooses the offsets on labelled
validation views (coordinate ascent, one class at a time, an exact sweep of all candidate values
per class), and ``fold_offsets`` writes them into the ONNX graph as one ``Add`` on the logits, so
the calibrated model's ``labels`` output is ``argmax(logits + b)`` and nothing else changes.

Scores are counted at the ground truth's resolution, with the network's labels brought up by
nearest neighbour exactly as ``Segmenter.predict`` does, so they match ``seg eval``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from core.labels import LABEL_NAMES, NUM_CLASSES, Label
from perception.segmentation.metrics import IGNORE_ID, SegScores, scores_from_confusion

CRITERIA = ("iou", "miou")


@dataclass(frozen=True)
class CalibrationConfig:
    """What the offsets are chosen for, and over which values."""

    classes: tuple[int, ...] = (Label.COLUMN,)
    """Classes whose offset is swept; the others keep offset 0."""
    target: int = Label.COLUMN
    """Class whose IoU (criterion ``iou``) and recall (``min_recall``) the criterion reads."""
    criterion: str = "iou"
    """``iou``: the target class's IoU; ``miou``: mean IoU over the classes present."""
    min_recall: float | None = None
    """Only offsets whose target-class recall (pixel accuracy) is at least this qualify; when no
    offset reaches it, the constraint is dropped (the result says so)."""
    max_offset: float = 4.0
    """Candidate offsets span [-max_offset, +max_offset] (logit units)."""
    step: float = 0.02
    """Spacing of the candidate offsets (logit units)."""
    rounds: int = 3
    """Coordinate-ascent passes over ``classes`` (one is enough for a single class)."""


@dataclass(frozen=True)
class CalibrationResult:
    """Chosen offsets and the validation scores before and after them."""

    offsets: np.ndarray
    """(C,) float32 logit offsets; 0 for classes that were not swept."""
    before: SegScores
    after: SegScores
    constraint_met: bool
    """Whether the chosen offsets satisfy ``min_recall`` on the validation views (True if None)."""
    curves: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    """Per swept class (last round): candidate offset, target recall, target IoU, mIoU."""


def nearest_index_map(src_hw: tuple[int, int], dst_hw: tuple[int, int]) -> np.ndarray:
    """(H, W) int64 flat index into a (h, w) image of the pixel that ``cv2.resize`` with
    INTER_NEAREST copies to each destination pixel (how ``Segmenter.predict`` upsamples)."""
    h, w = src_hw
    idx = np.arange(h * w, dtype=np.float32).reshape(h, w)  # exact below 2**24 pixels
    if (h, w) == tuple(dst_hw):
        return idx.astype(np.int64)
    up = cv2.resize(idx, (dst_hw[1], dst_hw[0]), interpolation=cv2.INTER_NEAREST)
    return up.astype(np.int64)


def labels_with_offsets(logits: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(C, h, w) logits to (h, w) uint8 ids of ``argmax(logits + offsets)`` over ids 1..C-1."""
    z = logits[1:] + np.asarray(offsets, np.float32)[1:, None, None]
    return (np.argmax(z, axis=0) + 1).astype(np.uint8)


def sweep_offset(
    samples: Sequence[tuple[np.ndarray, np.ndarray]],
    cls: int,
    offsets: np.ndarray,
    candidates: np.ndarray,
) -> np.ndarray:
    """(K, C, C) confusion matrices with class ``cls``'s offset set to each of the K sorted
    ``candidates`` and the other classes' offsets as in ``offsets``, in one pass over the views.

    ``samples`` are (logits (C, h, w), ground truth (H, W) uint8) pairs. A pixel goes to ``cls``
    when its margin m = z_cls - max_{k != cls} (z_k + b_k) plus the candidate is > 0, to its best
    other class otherwise; so a histogram of margins by (truth, best other class) gives every
    candidate's confusion matrix exactly.
    """
    candidates = np.asarray(candidates, np.float64)
    if np.any(np.diff(candidates) <= 0):
        raise ValueError("candidates must be strictly increasing")
    c = NUM_CLASSES
    k = len(candidates)
    hist = np.zeros((k + 1) * c * c, np.int64)
    maps: dict[tuple[tuple[int, int], tuple[int, int]], np.ndarray] = {}
    for logits, gt in samples:
        n_cls, h, w = logits.shape
        if n_cls != c:
            raise ValueError(f"expected {c} logit planes, got {n_cls}")
        key = ((h, w), gt.shape[:2])
        if key not in maps:
            maps[key] = nearest_index_map(*key)
        z = logits.astype(np.float32) + np.asarray(offsets, np.float32)[:, None, None]
        z[IGNORE_ID] = -np.inf
        z_cls = logits[cls].astype(np.float32)  # its own offset is the candidate
        z[cls] = -np.inf
        other = np.argmax(z, axis=0).ravel()
        margin = (z_cls - np.max(z, axis=0)).ravel()
        src = maps[key].ravel()
        g = gt.ravel().astype(np.int64)
        keep = (g != IGNORE_ID) & (g < c)
        src, g = src[keep], g[keep]
        # candidates[j:] send the pixel to cls: j = number of candidates <= -margin
        j = np.searchsorted(candidates, -margin[src].astype(np.float64), side="right")
        hist += np.bincount((j * c + g) * c + other[src], minlength=(k + 1) * c * c)
    by_j = hist.reshape(k + 1, c, c)  # [j, truth, best other class]
    to_cls = np.cumsum(by_j.sum(axis=2), axis=0)[:k]  # (K, C): pixels with j <= k, by truth
    stay = np.cumsum(by_j[::-1], axis=0)[::-1][1:]  # (K, C, C): pixels with j > k
    cms = stay.copy()
    cms[:, :, cls] += to_cls
    return cms


def _objective(s: SegScores, cfg: CalibrationConfig) -> float:
    value = s.iou[cfg.target] if cfg.criterion == "iou" else s.miou
    return -np.inf if np.isnan(value) else float(value)


def _pick(scores: list[SegScores], cfg: CalibrationConfig, prefer: int) -> tuple[int, bool]:
    """Index of the best candidate (ties: the one closest to ``prefer``) and whether it meets
    ``min_recall``."""
    obj = np.array([_objective(s, cfg) for s in scores])
    ok = np.ones(len(scores), bool)
    if cfg.min_recall is not None:
        recall = np.array([s.pixel_accuracy[cfg.target] for s in scores])
        ok = np.nan_to_num(recall, nan=0.0) >= cfg.min_recall
    met = bool(ok.any())
    if not met:
        ok[:] = True
    obj = np.where(ok, obj, -np.inf)
    best = np.flatnonzero(obj == obj.max())
    return int(best[np.argmin(np.abs(best - prefer))]), met


def calibrate(
    samples: Sequence[tuple[np.ndarray, np.ndarray]], cfg: CalibrationConfig | None = None
) -> CalibrationResult:
    """Offsets for ``cfg.classes`` that maximise ``cfg.criterion`` on the validation ``samples``
    (logits (C, h, w), ground truth (H, W)) subject to ``cfg.min_recall`` on ``cfg.target``."""
    cfg = cfg or CalibrationConfig()
    if cfg.criterion not in CRITERIA:
        raise ValueError(f"criterion: expected one of {', '.join(CRITERIA)}, got {cfg.criterion!r}")
    if not cfg.classes or any(not 1 <= c < NUM_CLASSES for c in cfg.classes):
        raise ValueError(f"classes: expected ids 1..{NUM_CLASSES - 1}, got {cfg.classes}")
    if cfg.step <= 0 or cfg.max_offset <= 0:
        raise ValueError("step and max_offset must be > 0")
    n = int(round(cfg.max_offset / cfg.step))
    candidates = np.arange(-n, n + 1) * cfg.step
    zero = n  # index of offset 0
    offsets = np.zeros(NUM_CLASSES, np.float64)
    before: SegScores | None = None
    curves: dict[str, dict[str, list[float]]] = {}
    met = cfg.min_recall is None
    for _ in range(max(1, cfg.rounds if len(cfg.classes) > 1 else 1)):
        changed = False
        for cls in cfg.classes:
            cms = sweep_offset(samples, cls, offsets, candidates)
            scores = [scores_from_confusion(cm) for cm in cms]
            if before is None:
                before = scores[zero]
            current = int(np.argmin(np.abs(candidates - offsets[cls])))
            best, met = _pick(scores, cfg, prefer=current)
            if not np.isclose(candidates[best], offsets[cls]):
                changed = True
            offsets[cls] = candidates[best]
            curves[LABEL_NAMES[cls]] = {
                "offset": [round(float(v), 6) for v in candidates],
                "target_recall": [float(s.pixel_accuracy[cfg.target]) for s in scores],
                "target_iou": [float(s.iou[cfg.target]) for s in scores],
                "miou": [float(s.miou) for s in scores],
            }
            after = scores[best]
        if not changed:
            break
    assert before is not None
    return CalibrationResult(offsets.astype(np.float32), before, after, met, curves)


def fold_offsets(model: Any, offsets: np.ndarray, logits_name: str = "logits") -> Any:
    """A copy of the ONNX ``model`` whose ``logits_name`` tensor is the original plus ``offsets``
    (one ``Add`` right after the node that made it), so every consumer (the ``labels`` arg-max,
    the graph output) sees calibrated logits. Offsets of an already calibrated model add up."""
    import onnx
    from onnx import helper, numpy_helper

    proto = onnx.ModelProto()
    proto.CopyFrom(model)
    graph = proto.graph
    producer = next((i for i, node in enumerate(graph.node) if logits_name in node.output), None)
    if producer is None:
        raise ValueError(f"no node produces {logits_name!r}")
    b = np.asarray(offsets, np.float32).reshape(1, -1, 1, 1)
    used = {t for node in graph.node for t in (*node.input, *node.output)}
    used |= {i.name for i in graph.initializer}
    suffix = 0
    while f"{logits_name}_uncalibrated{suffix or ''}" in used:
        suffix += 1
    raw = f"{logits_name}_uncalibrated{suffix or ''}"
    const = f"{logits_name}_offsets{suffix or ''}"
    node = graph.node[producer]
    node.output[list(node.output).index(logits_name)] = raw
    graph.initializer.append(numpy_helper.from_array(b, const))
    add = helper.make_node(
        "Add", [raw, const], [logits_name], name=f"calibration_offsets{suffix or ''}"
    )
    graph.node.insert(producer + 1, add)
    total = b.ravel()
    for prop in proto.metadata_props:
        if prop.key == "logit_offsets":
            total = total + np.array([float(v) for v in prop.value.split(",")], np.float32)
    entries = {p.key: p.value for p in proto.metadata_props}
    entries["logit_offsets"] = ",".join(f"{v:.4f}" for v in total)
    del proto.metadata_props[:]
    for key, value in entries.items():
        prop = proto.metadata_props.add()
        prop.key, prop.value = key, value
    onnx.checker.check_model(proto)
    return proto
