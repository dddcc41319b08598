"""The training loss: plain terms, the real photographs' beam-or-slab targets and the soft column
IoU term (needs torch)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from core.labels import Label  # noqa: E402
from perception.segmentation.train import TrainConfig, batch_loss  # noqa: E402

C = 9


def confident(pred: np.ndarray, margin: float = 8.0) -> torch.Tensor:
    """Logits (B, C, H, W) that put ``margin`` on the class of each pixel of ``pred``."""
    logits = np.zeros((pred.shape[0], C, *pred.shape[1:]), np.float32)
    for c in range(C):
        logits[:, c][pred == c] = margin
    return torch.from_numpy(logits)


def weights() -> torch.Tensor:
    w = torch.ones(C)
    w[0] = 0.0
    return w


def test_default_loss_is_half_ce_half_ohem() -> None:
    rng = np.random.default_rng(0)
    logits = torch.from_numpy(rng.normal(size=(2, C, 6, 8)).astype(np.float32))
    y = torch.from_numpy(rng.integers(1, 8, size=(2, 6, 8)))
    y[0, 0] = 0  # unlabeled pixels are ignored
    loss = batch_loss(logits, y, weights(), TrainConfig())
    pix = torch.nn.functional.cross_entropy(logits, y, ignore_index=0, reduction="none")
    pix = pix[y != 0]
    k = int(0.25 * pix.numel())
    want = 0.5 * pix.mean() + 0.5 * torch.topk(pix, k).values.mean()
    assert float(loss) == pytest.approx(float(want), rel=1e-6)


def test_real_beam_called_slab_costs_nothing_only_when_asked() -> None:
    y = torch.full((2, 4, 4), int(Label.BEAM))
    logits = confident(np.full((2, 4, 4), int(Label.SLAB)))
    real = torch.tensor([True, True])
    plain = batch_loss(logits, y, weights(), TrainConfig(), real=real)
    either = batch_loss(logits, y, weights(), TrainConfig(real_beam_or_slab=True), real=real)
    assert float(plain) > 5.0  # beam called slab is wrong by default
    assert float(either) < 1e-2  # beam or slab on a real photograph: right
    # a simulator view keeps the exact beam target
    sim = batch_loss(
        logits, y, weights(), TrainConfig(real_beam_or_slab=True), real=torch.tensor([False, False])
    )
    assert float(sim) == pytest.approx(float(plain), rel=1e-6)
    # and a real beam called column is still wrong
    wrong = batch_loss(
        confident(np.full((2, 4, 4), int(Label.COLUMN))),
        y,
        weights(),
        TrainConfig(real_beam_or_slab=True),
        real=real,
    )
    assert float(wrong) > 5.0


def test_column_iou_term_follows_the_overlap() -> None:
    y = np.full((1, 8, 8), int(Label.NONBRIDGE))
    y[:, :, :4] = int(Label.COLUMN)
    cfg = TrainConfig(column_iou_weight=1.0)
    base = TrainConfig()
    yt = torch.from_numpy(y)
    right = confident(y)
    half = y.copy()
    half[:, :, :2] = int(Label.NONBRIDGE)  # half the column missed: IoU 1/2
    half_l = confident(half)
    extra_right = float(
        batch_loss(right, yt, weights(), cfg) - batch_loss(right, yt, weights(), base)
    )
    extra_half = float(
        batch_loss(half_l, yt, weights(), cfg) - batch_loss(half_l, yt, weights(), base)
    )
    assert extra_right == pytest.approx(0.0, abs=1e-2)
    assert extra_half == pytest.approx(0.5, abs=2e-2)


def test_all_unlabeled_batch_has_no_loss() -> None:
    y = torch.zeros((1, 4, 4), dtype=torch.int64)
    assert batch_loss(torch.zeros((1, C, 4, 4)), y, weights(), TrainConfig()) is None


def test_train_applies_beam_or_slab_to_the_real_samples_only() -> None:
    """The same look labelled slab in the simulator and beam in real photographs: with the
    flag and the real mask the network can be right on both (slab), without it it cannot."""
    from perception.segmentation.train import train

    rng = np.random.default_rng(0)
    images = rng.integers(100, 130, size=(16, 32, 32, 3)).astype(np.uint8)
    labels = np.full((16, 32, 32), int(Label.SLAB), np.uint8)
    labels[8:] = int(Label.BEAM)
    real = np.arange(16) >= 8
    kw = dict(input_width=32, input_height=32, epochs=20, batch_size=4, lr=2e-2, zoom_max=1.0)
    kw.update(crop=None, threads=1, seed=0, width=(8, 8, 8, 8, 8, 8), class_weight_power=0.0)
    _, with_flag = train(images, labels, TrainConfig(real_beam_or_slab=True, **kw), real_mask=real)
    _, without = train(images, labels, TrainConfig(**kw), real_mask=real)
    assert with_flag["epochs"][-1]["loss"] < 0.3
    assert without["epochs"][-1]["loss"] > 0.6  # ~log 2: half the look is beam, half slab
    with pytest.raises(ValueError, match="real_mask"):
        train(images, labels, TrainConfig(**kw), real_mask=real[:3])
