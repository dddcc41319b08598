"""Mirror test-time augmentation folded into the ONNX graph (``perception.segmentation.tta``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from perception.segmentation import MODEL_PATH, Segmenter
from perception.segmentation.calibrate import fold_offsets
from perception.segmentation.tta import flip_reference, fold_flip

onnx = pytest.importorskip("onnx")

from tests.perception.segmentation.test_calibrate import tiny_model  # noqa: E402


def asymmetric_model() -> Any:
    """A 3x3 conv + relu model (two nodes up to logits; not mirror-symmetric)."""
    return tiny_model(h=6, w=8, seed=3, kernel=3, relu=True)


def test_folded_logits_are_the_mean_of_the_two_passes(tmp_path: Path) -> None:
    raw, folded = tmp_path / "raw.onnx", tmp_path / "flip.onnx"
    onnx.save(asymmetric_model(), str(raw))
    onnx.save(fold_flip(onnx.load(str(raw))), str(folded))
    seg0, seg1 = Segmenter(raw, threads=1), Segmenter(folded, threads=1)
    rgb = np.random.default_rng(1).integers(0, 256, (6, 8, 3)).astype(np.uint8)
    z0, z1 = seg0.logits(rgb), seg1.logits(rgb)
    mirrored = seg0.logits(np.ascontiguousarray(rgb[:, ::-1]))[:, :, ::-1]
    np.testing.assert_allclose(z1, 0.5 * (z0 + mirrored), atol=1e-5)
    np.testing.assert_allclose(z1, flip_reference(seg0.logits, rgb), atol=1e-5)
    assert not np.allclose(z0, mirrored, atol=1e-3)  # the model is not mirror-symmetric
    want = (np.argmax(z1[1:], axis=0) + 1).astype(np.uint8)
    np.testing.assert_array_equal(seg1.predict(rgb), want)  # the in-graph arg-max reads the mean
    assert "flip_tta" in seg1.metadata
    with pytest.raises(ValueError, match="already averages"):
        fold_flip(onnx.load(str(folded)))


def test_calibration_offsets_fold_on_top_of_the_mean(tmp_path: Path) -> None:
    folded = fold_flip(asymmetric_model())
    b = np.array([0, 0.4, 0, 0, -0.3, 0, 0, 0, 0], np.float32)
    both = tmp_path / "both.onnx"
    onnx.save(fold_offsets(folded, b), str(both))
    plain = tmp_path / "flip.onnx"
    onnx.save(folded, str(plain))
    rgb = np.random.default_rng(2).integers(0, 256, (6, 8, 3)).astype(np.uint8)
    z_plain = Segmenter(plain, threads=1).logits(rgb)
    z_both = Segmenter(both, threads=1).logits(rgb)
    np.testing.assert_allclose(
        z_both - z_plain, np.broadcast_to(b[:, None, None], z_plain.shape), atol=1e-5
    )


def test_seg_tta_command_folds_checks_and_refuses_a_second_fold(tmp_path: Path, capsys) -> None:
    from executive.cli import main

    raw, out = tmp_path / "raw.onnx", tmp_path / "flip.onnx"
    onnx.save(asymmetric_model(), str(raw))
    assert main(["seg", "tta", "--model", str(raw), "--out", str(out)]) == 0
    assert "mirror pass folded in" in capsys.readouterr().out
    meta = Segmenter(out, threads=1).metadata
    assert "flip_tta" in meta and "seg tta" in meta["tta_command"]
    again = tmp_path / "again.onnx"
    assert main(["seg", "tta", "--model", str(out), "--out", str(again)]) != 0
    err = capsys.readouterr().err
    assert str(out) in err and "already averages" in err
    assert not again.exists() and not list(tmp_path.glob(".again*"))


def test_the_shipped_model_averages_the_mirrored_pass() -> None:
    seg = Segmenter(MODEL_PATH, threads=1)
    assert "flip_tta" in seg.metadata and "seg tta" in seg.metadata["tta_command"]
