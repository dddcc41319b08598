"""Bridge-component segmentation: the ONNX network on onnxruntime, the simulator's oracle, scores.

``Segmenter`` (default: the shipped ``perception/models/tokaido_seg.onnx``) returns Tokaido ids at
the frame's resolution; ``OracleSegmenter`` returns the simulator's ground truth (evaluation and
tests only); ``NoSegmenter`` labels nothing (columns from geometry alone). Training lives in ``perception.segmentation.train`` and is the only place torch is
imported.
"""

from perception.segmentation.metrics import SegScores, confusion_matrix, format_scores, score
from perception.segmentation.segmenter import (
    MODEL_PATH,
    FrameSegmenter,
    NoSegmenter,
    OracleSegmenter,
    Segmenter,
    make_segmenter,
)

__all__ = [
    "MODEL_PATH",
    "FrameSegmenter",
    "NoSegmenter",
    "OracleSegmenter",
    "SegScores",
    "Segmenter",
    "confusion_matrix",
    "format_scores",
    "make_segmenter",
    "score",
]
