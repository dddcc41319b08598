"""Bridge-component segmentation on the CPU with onnxruntime, and the simulator's oracle.

The shipped network (``perception/models/tokaido_seg.onnx``) takes a reduced RGB image (its input
shape says which, e.g. 1x3x192x256, float32 in 0..255, normalised inside the graph) and returns
logits (1, C, h, w) at that resolution and their arg-max ``labels`` (1, h, w) uint8. ``Segmenter`` resizes the frame down, runs the network and
brings the labels back to the frame's resolution (nearest neighbour on the arg-max, which costs a
fraction of a millisecond where bilinear interpolation of C logit planes would cost several).

``SegmentationJob`` runs a frame's segmentation on the process's segmentation thread, beside
whatever the caller does meanwhile (the mission tracks the same frame with SLAM): onnxruntime
and most of OpenCV release the GIL, so on two cores the frame costs about the longer of the two
rather than their sum.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from core.camera import RgbdFrame
from core.labels import NUM_CLASSES, Label

MODEL_PATH = Path(__file__).resolve().parent.parent / "models" / "tokaido_seg.onnx"
"""The model shipped with the package."""


class FrameSegmenter(Protocol):
    """What the mission needs: a label image in Tokaido ids for a frame."""

    def segment(self, frame: RgbdFrame) -> np.ndarray: ...


def preprocess(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB to the network's (1, 3, height, width) float32 input (0..255).

    Area averaging when shrinking (no aliasing of thin rails), linear when enlarging. Training uses
    this same function so that what the network sees at run time is what it was trained on.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) RGB image, got shape {rgb.shape}")
    if rgb.shape[:2] != (height, width):
        shrink = rgb.shape[1] > width
        rgb = cv2.resize(
            rgb, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
        )
    return np.ascontiguousarray(rgb.transpose(2, 0, 1)[None], dtype=np.float32)


def logits_to_labels(logits: np.ndarray) -> np.ndarray:
    """(C, h, w) logits to (h, w) uint8 ids; ``unlabeled`` (id 0) is never predicted."""
    return (np.argmax(logits[1:], axis=0) + 1).astype(np.uint8)


class Segmenter:
    """The ONNX network on onnxruntime's CPU provider.

    ``threads`` is onnxruntime's intra-op thread count (2 matches the target machine).
    """

    def __init__(self, model_path: str | Path | None = None, threads: int = 2) -> None:
        import onnxruntime as ort

        path = Path(model_path) if model_path is not None else MODEL_PATH
        if not path.is_file():
            raise FileNotFoundError(f"{path}: segmentation model not found")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = max(1, int(threads))
        opts.inter_op_num_threads = 1
        # no busy-waiting between operators: spinning threads burn the cores that SLAM, the
        # local-BA worker and the renderer share with the network (about twice its CPU time)
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        try:
            self._session = ort.InferenceSession(
                str(path), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ValueError(f"{path}: not a loadable ONNX model ({exc})") from None
        inp = self._session.get_inputs()[0]
        shape = inp.shape
        if len(shape) != 4 or not all(isinstance(s, int) for s in shape[2:]) or shape[1] != 3:
            raise ValueError(f"{path}: input must be (1, 3, H, W) with fixed H, W; got {shape}")
        self.path = path
        self.input_name: str = inp.name
        self.input_height, self.input_width = int(shape[2]), int(shape[3])
        self.num_classes = NUM_CLASSES
        outputs = [o.name for o in self._session.get_outputs()]
        self._logits_name = "logits" if "logits" in outputs else outputs[0]
        self._labels_name = "labels" if "labels" in outputs else None
        meta = self._session.get_modelmeta().custom_metadata_map
        self.metadata: dict[str, str] = dict(meta)

    def logits(self, rgb: np.ndarray) -> np.ndarray:
        """(C, h, w) float32 logits at the network's resolution."""
        x = preprocess(rgb, self.input_width, self.input_height)
        out: Any = self._session.run([self._logits_name], {self.input_name: x})[0]
        return np.asarray(out[0], dtype=np.float32)

    def predict(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 RGB to (H, W) uint8 Tokaido ids at the image's resolution."""
        h, w = rgb.shape[:2]
        if self._labels_name is None:
            labels = logits_to_labels(self.logits(rgb))
        else:  # the arg-max is part of the graph: cheaper than numpy's over 9 planes
            x = preprocess(rgb, self.input_width, self.input_height)
            out: Any = self._session.run([self._labels_name], {self.input_name: x})[0]
            labels = np.asarray(out[0], dtype=np.uint8)
        if labels.shape != (h, w):
            labels = cv2.resize(labels, (w, h), interpolation=cv2.INTER_NEAREST)
        return labels

    def predict_proba(self, rgb: np.ndarray) -> np.ndarray:
        """(C, H, W) float32 class probabilities at the image's resolution (bilinear)."""
        h, w = rgb.shape[:2]
        z = self.logits(rgb)
        z = z - z.max(axis=0, keepdims=True)
        p = np.exp(z)
        p[Label.UNLABELED] = 0.0
        p /= p.sum(axis=0, keepdims=True)
        if p.shape[1:] != (h, w):
            hwc = cv2.resize(np.ascontiguousarray(p.transpose(1, 2, 0)), (w, h))
            p = np.ascontiguousarray(hwc.transpose(2, 0, 1))
        return p.astype(np.float32)

    def segment(self, frame: RgbdFrame) -> np.ndarray:
        """Label image of a frame's colour image."""
        return self.predict(frame.rgb)


_worker_lock = threading.Lock()
_worker: tuple[int, ThreadPoolExecutor] | None = None


def segmentation_thread() -> ThreadPoolExecutor:
    """The process's segmentation thread: one, so that frames are segmented one at a time and
    in order whatever the number of missions in the process. Made again in a forked child (the
    parent's thread does not exist there, and a job handed to it would never run)."""
    global _worker
    with _worker_lock:
        pid = os.getpid()
        if _worker is None or _worker[0] != pid:
            _worker = (pid, ThreadPoolExecutor(max_workers=1, thread_name_prefix="segmentation"))
        return _worker[1]


class SegmentationJob:
    """The label image of ``frame`` by ``segmenter``: on the segmentation thread from now on
    (``background``), so that it overlaps what the caller does until ``result()``; or, not in
    the background, computed by ``result()`` itself in the caller's thread, as a plain call
    would be. Either way the labels are the segmenter's for that frame, and ``result()``
    raises what ``segment`` raised."""

    def __init__(self, segmenter: FrameSegmenter, frame: RgbdFrame, background: bool = True):
        self._segmenter, self._frame = segmenter, frame
        self._future: Future[np.ndarray] | None = (
            segmentation_thread().submit(segmenter.segment, frame) if background else None
        )

    def result(self) -> np.ndarray:
        """The labels, waiting for them if they are still being computed."""
        if self._future is None:
            return self._segmenter.segment(self._frame)
        return self._future.result()

    def wait(self) -> None:
        """Return once the job has finished (the caller drops the frame; what ``segment``
        raised, if anything, is not raised here): the segmenter is idle afterwards."""
        if self._future is not None:
            self._future.exception()


class OracleSegmenter:
    """Ground truth from the simulator, for tests and for separating segmentation error in
    evaluation. Never the mission's default; fails on frames without ``gt_labels`` (a real robot)."""

    def segment(self, frame: RgbdFrame) -> np.ndarray:
        if frame.gt_labels is None:
            raise ValueError(
                "OracleSegmenter: frame has no gt_labels (only the simulator has them)"
            )
        return np.asarray(frame.gt_labels, dtype=np.uint8)


class NoSegmenter:
    """Labels nothing: every pixel ``Label.UNLABELED`` (0), which the label votes skip. With it
    the columns come from geometry alone (``mapping.geometry_cue``), as where the network is
    wrong on a camera it never saw."""

    def segment(self, frame: RgbdFrame) -> np.ndarray:
        h, w = np.asarray(frame.depth_m).shape[:2]
        return np.full((h, w), int(Label.UNLABELED), dtype=np.uint8)


def make_segmenter(kind: str = "model", **kw: Any) -> Segmenter | OracleSegmenter | NoSegmenter:
    """``"model"`` (the ONNX network, keyword arguments go to ``Segmenter``), ``"oracle"`` or
    ``"none"`` (no labels at all)."""
    if kind == "model":
        return Segmenter(**kw)
    if kind in ("oracle", "none"):
        if kw:
            raise ValueError(f"segmenter {kind!r} takes no options, got {', '.join(kw)}")
        return OracleSegmenter() if kind == "oracle" else NoSegmenter()
    raise ValueError(f"unknown segmenter kind {kind!r} (expected 'model', 'oracle' or 'none')")
