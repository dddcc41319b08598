"""Training on a tiny synthetic set, ONNX export, and torch/onnxruntime agreement (needs torch)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("onnx")

from perception.segmentation.segmenter import Segmenter  # noqa: E402
from perception.segmentation.train import (  # noqa: E402
    TrainConfig,
    check_onnx,
    class_weights,
    export_onnx,
    train,
)

H, W = 48, 64


def toy_set(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Grey 'nonbridge' background with a red 'column' bar at a random place."""
    rng = np.random.default_rng(seed)
    images = np.empty((n, H, W, 3), np.uint8)
    labels = np.full((n, H, W), 1, np.uint8)
    for i in range(n):
        images[i] = rng.integers(90, 140, size=(H, W, 3))
        x0 = int(rng.integers(0, W - 16))
        images[i, :, x0 : x0 + 16] = (200, 40, 40)
        labels[i, :, x0 : x0 + 16] = 4
        labels[i, :2] = 0  # an unlabeled strip, ignored by the loss
    return images, labels


def test_class_weights_balance_frequencies() -> None:
    labels = np.array([1] * 90 + [4] * 10 + [0] * 50, np.uint8)
    w = class_weights(labels, TrainConfig(class_weight_power=1.0))
    assert w[0] == 0.0 and w[2] == 0.0  # ignored and absent
    # median frequency is 0.5: weight(1) = 0.5 / 0.9, weight(4) = 0.5 / 0.1
    assert w[1] == pytest.approx(0.5 / 0.9, rel=1e-5)
    assert w[4] == pytest.approx(5.0, rel=1e-5)


def test_train_export_and_onnx_agree(tmp_path: Path) -> None:
    images, labels = toy_set(24, seed=1)
    val_x, val_y = toy_set(6, seed=2)
    cfg = TrainConfig(
        input_width=W,
        input_height=H,
        epochs=12,
        batch_size=8,
        lr=1e-2,
        zoom_max=1.0,
        seed=3,
        threads=1,
    )
    model, history = train(images, labels, cfg, val_x, val_y)
    losses = [e["loss"] for e in history["epochs"]]
    assert losses[-1] < 0.5 * losses[0]
    assert max(e["val_column_acc"] for e in history["epochs"]) > 0.9

    path = export_onnx(model, tmp_path / "toy.onnx", cfg, {"seed": "3"})
    agreement = check_onnx(model, path, val_x[:2])
    assert agreement["max_abs_logit_diff"] < 1e-3
    assert agreement["argmax_agreement"] > 0.999

    seg = Segmenter(path, threads=1)
    assert (seg.input_width, seg.input_height) == (W, H)
    assert seg.metadata["seed"] == "3"
    # a frame twice the network's size comes back at its own size
    big = np.repeat(np.repeat(val_x[0], 2, axis=0), 2, axis=1)
    pred = seg.predict(big)
    assert pred.shape == (2 * H, 2 * W) and pred.dtype == np.uint8
    truth = np.repeat(np.repeat(val_y[0], 2, axis=0), 2, axis=1)
    keep = truth != 0
    assert (pred[keep] == truth[keep]).mean() > 0.9
    proba = seg.predict_proba(big)
    assert proba.shape == (9, 2 * H, 2 * W)
    np.testing.assert_allclose(proba.sum(axis=0), 1.0, atol=1e-4)
    assert np.all(proba[0] == 0.0)


def test_train_is_seeded() -> None:
    images, labels = toy_set(8, seed=4)
    cfg = TrainConfig(input_width=W, input_height=H, epochs=1, batch_size=4, seed=5, threads=1)
    a, _ = train(images, labels, cfg)
    b, _ = train(images, labels, cfg)
    for (ka, va), (_, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert np.array_equal(va.numpy(), vb.numpy()), ka


def test_wrong_input_size_is_an_error() -> None:
    images, labels = toy_set(4, seed=0)
    with pytest.raises(ValueError, match="training arrays"):
        train(images, labels, TrainConfig(input_width=32, input_height=24, epochs=1))


def test_weight_average_is_validated_and_kept() -> None:
    """With ema_decay the returned model is the average: it differs from the raw weights, learns
    the toy task, and is what validation scored (the best epoch's average is returned)."""
    images, labels = toy_set(24, seed=1)
    val_x, val_y = toy_set(6, seed=2)
    common = dict(
        input_width=W,
        input_height=H,
        epochs=10,
        batch_size=8,
        lr=1e-2,
        zoom_max=1.0,
        seed=3,
        threads=1,
    )
    raw, _ = train(images, labels, TrainConfig(**common))  # type: ignore[arg-type]
    avg, history = train(images, labels, TrainConfig(ema_decay=0.9, **common), val_x, val_y)  # type: ignore[arg-type]
    diffs = [
        float(np.abs(va.numpy() - vb.numpy()).max())
        for (k, va), (_, vb) in zip(raw.state_dict().items(), avg.state_dict().items())
        if va.dtype.is_floating_point
    ]
    assert max(diffs) > 1e-4
    best = max(history["epochs"], key=lambda e: e["val_miou"])
    assert best["val_column_acc"] > 0.9
    from perception.segmentation.train import evaluate_torch

    again = evaluate_torch(avg, val_x, val_y)
    assert again.miou == pytest.approx(best["val_miou"], abs=1e-9)
