"""Loading an exported ONNX model's weights back into the torch network (needs torch)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")

from perception.segmentation.train import TrainConfig, build_model, export_onnx, train  # noqa: E402
from perception.segmentation.tta import fold_flip  # noqa: E402
from perception.segmentation.warmstart import (  # noqa: E402
    load_onnx_weights,
    module_path,
    recalibrate_bn,
)

H, W = 48, 64
CFG = TrainConfig(input_width=W, input_height=H, width=(8, 16, 16, 24, 32, 16), threads=1)


def random_net(seed: int) -> object:
    """A network whose BatchNorms hold non-trivial statistics and affine terms, so that the export
    really folds something."""
    torch.manual_seed(seed)
    net = build_model(CFG)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.3, 0.3)
    return net.eval()


def images(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(n, H, W, 3)).astype(np.uint8)


def logits(net: object, x: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        t = torch.from_numpy(x.astype(np.float32)).permute(0, 3, 1, 2)
        return net(t).numpy()  # type: ignore[operator]


def test_module_path_from_the_exporters_node_names() -> None:
    assert module_path("/net/glob/glob.0/block/block.0/block.0.0/Conv") == "glob.0.block.0.0"
    assert module_path("/net/stem/stem.0/Conv") == "stem.0"
    assert module_path("/net/aspp_gate/Conv") == "aspp_gate"
    assert module_path("flip//net/stem/stem.0/Conv") is None
    assert module_path("/net/Add") is None


def test_exported_weights_load_back_exactly(tmp_path: Path) -> None:
    src = random_net(0)
    path = export_onnx(src, tmp_path / "m.onnx", CFG)
    # the mirrored copy of seg tta shares the weights and is skipped
    flipped = tmp_path / "flip.onnx"
    onnx.save(fold_flip(onnx.load(str(path))), str(flipped))
    x = images(3, 1)
    for p in (path, flipped):
        dst = build_model(CFG)
        counts = load_onnx_weights(dst, p)
        assert counts["convolutions"] == 31 and counts["batchnorms"] == 29
        dst.eval()
        np.testing.assert_allclose(logits(dst, x), logits(src, x), atol=1e-4)
        # recalibrated statistics: the same function in eval mode, and in training mode
        # (batch statistics of these images) too
        recalibrate_bn(dst, x)
        np.testing.assert_allclose(logits(dst, x), logits(src, x), atol=1e-3)
        dst.train()
        np.testing.assert_allclose(logits(dst, x), logits(src, x), atol=2e-2)


def test_other_channels_are_refused(tmp_path: Path) -> None:
    path = export_onnx(random_net(0), tmp_path / "m.onnx", CFG)
    other = build_model(TrainConfig(input_width=W, input_height=H, width=(8, 16, 16, 24, 32, 24)))
    with pytest.raises(ValueError, match="m.onnx: .* has shape"):
        load_onnx_weights(other, path)


def test_train_starts_from_the_onnx_weights(tmp_path: Path) -> None:
    """With init_onnx and a learning rate of ~0, training returns the initial network."""
    src = random_net(2)
    path = export_onnx(src, tmp_path / "m.onnx", CFG)
    x = images(8, 3)
    y = np.ones((8, H, W), np.uint8)
    cfg = TrainConfig(
        **{**CFG.__dict__, "epochs": 1, "batch_size": 4, "lr": 1e-12, "zoom_max": 1.0}
    )
    model, _ = train(x, y, cfg, init_onnx=path)
    np.testing.assert_allclose(logits(model, x), logits(src, x), atol=2e-2)
