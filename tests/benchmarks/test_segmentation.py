"""benchmarks.segmentation: interleaved timing and the issue's targets per model."""

from __future__ import annotations

import json

import numpy as np

from benchmarks.segmentation import targets, time_interleaved


class FakeSeg:
    def __init__(self, name: str, calls: list[str]) -> None:
        self.name, self.calls = name, calls

    def predict(self, rgb: np.ndarray) -> np.ndarray:
        self.calls.append(self.name)
        return np.zeros(rgb.shape[:2], np.uint8)


def test_models_are_timed_in_turns() -> None:
    calls: list[str] = []
    segs = [FakeSeg("a", calls), FakeSeg("b", calls)]
    out = time_interleaved(segs, np.zeros((4, 4, 3), np.uint8), n=25, block=10)  # type: ignore[arg-type]
    timed = calls[20:]  # after 10 warm-up frames each
    assert timed == ["a"] * 10 + ["b"] * 10 + ["a"] * 10 + ["b"] * 10 + ["a"] * 5 + ["b"] * 5
    assert [t["n"] for t in out] == [25, 25]
    assert all(t["min_ms"] <= t["median_ms"] for t in out)


class Scores:
    def __init__(self, column_acc: float) -> None:
        self.pixel_accuracy = np.array([0, 0, 0, 0, column_acc, 0, 0, 0, 0])


def test_targets_read_the_right_figures() -> None:
    r = {
        "real": {"column": {"iou": 0.601}, "bridge": {"iou": 0.79}},
        "pooled": Scores(0.9699),
        # the frame's latency with both cores is what counts, not the CPU across them
        "timing": {"median_ms": 13.2, "cpu_ms_median": 21.5},
    }
    t = targets(r)
    assert list(t.values()) == [True, False, False, True]
    json.dumps(t)  # plain bools: the results JSON is written from them
    r["timing"] = {"median_ms": 15.4, "cpu_ms_median": 14.0}
    assert list(targets(r).values())[3] is False
    r["real"] = None
    assert list(targets(r).values())[:2] == [None, None]
