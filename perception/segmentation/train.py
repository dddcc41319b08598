"""Training the segmentation network with torch (the ``train`` extra), and its ONNX export.

torch is imported lazily inside the functions of this module and nowhere else in the project, so
the rest of the package (and the mission) runs on onnxruntime alone.

The network is a compact Fast-SCNN / LR-ASPP-like design trained from scratch:
- learning-to-downsample: conv s2 -> depthwise-separable s2 (1/4, kept as a skip) -> DS s2 (1/8);
- global features: inverted-residual (MobileNetV2) blocks down to 1/32, then an LR-ASPP head
  (features x sigmoid(1x1 conv of their global average));
- fusion at 1/8 (upsampled global + projected 1/8 features), refinement at 1/4 with the skip (thin
  rails and sleepers live there), classifier, bilinear up to the input resolution.
Input normalisation is part of the graph: the ONNX input is float32 RGB in 0..255.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.labels import NUM_CLASSES, Label
from perception.segmentation.metrics import (
    BRIDGE_IDS,
    binary_scores,
    confusion_matrix,
    scores_from_confusion,
)

MEAN_RGB = (0.485 * 255, 0.456 * 255, 0.406 * 255)
STD_RGB = (0.229 * 255, 0.224 * 255, 0.225 * 255)


@dataclass(frozen=True)
class TrainConfig:
    """Recipe of one training run; everything that changes the weights is here."""

    input_width: int = 256
    """Network input width in pixels (frames are area-resized to it)."""
    input_height: int = 192
    epochs: int = 30
    batch_size: int = 16
    lr: float = 4e-3
    """Peak AdamW learning rate (one-cycle schedule: warm-up, then cosine to ~0)."""
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2
    """torch intra-op threads."""
    class_weight_power: float = 0.5
    """Class weight = (median frequency / frequency) ** power, clipped to ``class_weight_max``."""
    class_weight_max: float = 10.0
    ohem_fraction: float = 0.25
    """Half the loss is the mean of the hardest this fraction of pixels (OHEM), half plain CE."""
    zoom_max: float = 1.6
    """Random zoom-in crops up to this factor (camera distance augmentation)."""
    crop: tuple[int, int] | None = (192, 144)
    """Train on random (width, height) crops of the input-size images (None = whole images)."""
    max_minutes: float | None = None
    """Wall-clock guard: stop after the epoch that passes it (the history says where it stopped)."""
    width: tuple[int, ...] = (16, 32, 48, 64, 96, 64)
    """Channels: stem, 1/4, 1/8, 1/16, 1/32, fusion."""
    ema_decay: float = 0.0
    """Keep an exponential moving average of the weights and BN statistics with this per-step
    decay (0 = off); validation, model selection and the result use the average. BN running
    statistics follow the last ~10 batches, so validation scores of the raw weights jump by a
    point from epoch to epoch even when the learning rate is near zero; the average does not."""
    zoom_out_prob: float = 0.0
    """Probability of a zoom-out (the image shrunk by up to ``zoom_max`` and padded with
    ``unlabeled``, which the loss ignores): objects farther than in the data."""
    camera_aug: bool = False
    """Apply ``augment.camera`` (milder photometric changes, JPEG) to each training sample."""
    lr_pct_start: float = 0.1
    """Fraction of the one-cycle schedule spent warming up."""
    real_beam_or_slab: bool = False
    """On real photographs (``train(real_mask=...)``) a beam pixel is right when it is called beam
    or slab: the pixel's loss is -log(p_beam + p_slab). The real beams are mostly steel girders;
    taught as "beam" they made the network call the simulator's concrete beams (which look like
    the deck's soffit) slab. Simulator views keep the exact beam target."""
    column_iou_weight: float = 0.0
    """Weight of a soft-IoU (Jaccard) term of the column class over the batch's labelled pixels,
    1 - sum(p t) / sum(p + t - p t) with p the column probability and t the column mask: it
    pushes on the figure the mission and the targets use (column IoU) rather than on per-pixel
    likelihood, where a thin column edge and a large background weigh by their pixel counts."""
    log: Callable[[str], None] | None = field(default=None, compare=False, repr=False)


def build_model(cfg: TrainConfig, num_classes: int = NUM_CLASSES) -> Any:
    """The torch module (imports torch)."""
    import torch
    from torch import nn
    from torch.nn import functional as F

    def cbr(cin: int, cout: int, k: int = 3, s: int = 1, groups: int = 1) -> nn.Sequential:
        return nn.Sequential(
            nn.Conv2d(cin, cout, k, s, k // 2, groups=groups, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
        )

    def ds(cin: int, cout: int, s: int = 1) -> nn.Sequential:
        return nn.Sequential(cbr(cin, cin, 3, s, groups=cin), cbr(cin, cout, 1))

    class InvertedResidual(nn.Module):
        def __init__(self, cin: int, cout: int, stride: int, expand: int = 4) -> None:
            super().__init__()
            mid = cin * expand
            self.use_res = stride == 1 and cin == cout
            self.block = nn.Sequential(
                cbr(cin, mid, 1),
                cbr(mid, mid, 3, stride, groups=mid),
                nn.Conv2d(mid, cout, 1, bias=False),
                nn.BatchNorm2d(cout),
            )

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            y = self.block(x)
            return x + y if self.use_res else y

    c_stem, c4, c8, c16, c32, cf = cfg.width

    class SegNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.mean: torch.Tensor
            self.std: torch.Tensor
            self.register_buffer("mean", torch.tensor(MEAN_RGB).view(1, 3, 1, 1))
            self.register_buffer("std", torch.tensor(STD_RGB).view(1, 3, 1, 1))
            self.stem = cbr(3, c_stem, 3, 2)  # 1/2
            self.down4 = ds(c_stem, c4, 2)  # 1/4
            self.down8 = ds(c4, c8, 2)  # 1/8
            self.glob = nn.Sequential(
                InvertedResidual(c8, c16, 2),  # 1/16
                InvertedResidual(c16, c16, 1),
                InvertedResidual(c16, c32, 2),  # 1/32
                InvertedResidual(c32, c32, 1),
                InvertedResidual(c32, c32, 1),
            )
            self.aspp_feat = cbr(c32, cf, 1)
            self.aspp_gate = nn.Conv2d(c32, cf, 1)
            self.fuse8 = cbr(c8, cf, 1)
            self.refine8 = ds(cf, cf)
            self.skip4 = cbr(c4, cf, 1)
            self.refine4 = nn.Sequential(ds(cf, cf), ds(cf, cf))
            self.classifier = nn.Conv2d(cf, num_classes, 1)

        def forward(self, rgb: torch.Tensor) -> torch.Tensor:
            x = (rgb - self.mean) / self.std
            x4 = self.down4(self.stem(x))
            x8 = self.down8(x4)
            g = self.glob(x8)
            gate = torch.sigmoid(self.aspp_gate(F.adaptive_avg_pool2d(g, 1)))
            g = self.aspp_feat(g) * gate
            g = F.interpolate(g, size=x8.shape[2:], mode="bilinear", align_corners=False)
            y = self.refine8(F.relu(g + self.fuse8(x8)))
            y = F.interpolate(y, size=x4.shape[2:], mode="bilinear", align_corners=False)
            y = self.refine4(F.relu(y + self.skip4(x4)))
            y = self.classifier(y)
            return F.interpolate(y, size=rgb.shape[2:], mode="bilinear", align_corners=False)

    return SegNet()


def class_weights(
    labels: np.ndarray, cfg: TrainConfig, num_classes: int = NUM_CLASSES
) -> np.ndarray:
    """(C,) float32 median-frequency-balancing weights; id 0 and absent classes weigh 0."""
    counts = np.bincount(labels.ravel(), minlength=num_classes).astype(np.float64)[:num_classes]
    counts[0] = 0
    present = counts > 0
    w = np.zeros(num_classes)
    freq = counts[present] / counts.sum()
    w[present] = np.clip(
        (np.median(freq) / freq) ** cfg.class_weight_power, 0.0, cfg.class_weight_max
    )
    return w.astype(np.float32)


def _augment_batch(
    images: np.ndarray, labels: np.ndarray, rng: np.random.Generator, cfg: TrainConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Random flips, zoom-in crops and brightness/contrast jitter on a uint8 batch (B, h, w, 3)."""
    import cv2

    out_x = np.empty(images.shape, np.float32)
    out_y = np.empty(labels.shape, np.int64)
    from perception.segmentation.augment import camera

    h, w = labels.shape[1:]
    for i in range(len(images)):
        img, lab = images[i], labels[i]
        zoom = rng.uniform(1.0, cfg.zoom_max) if rng.uniform() < 0.5 else 1.0
        if zoom == 1.0 and rng.uniform() < cfg.zoom_out_prob:
            s = rng.uniform(1.0 / cfg.zoom_max, 1.0)
            sw, sh = int(round(w * s)), int(round(h * s))
            y0, x0 = int(rng.integers(0, h - sh + 1)), int(rng.integers(0, w - sw + 1))
            small = cv2.resize(img, (sw, sh), interpolation=cv2.INTER_AREA)
            img = np.zeros_like(img)
            img[:] = small.reshape(-1, 3).mean(axis=0).astype(np.uint8)
            img[y0 : y0 + sh, x0 : x0 + sw] = small
            small_lab = cv2.resize(lab, (sw, sh), interpolation=cv2.INTER_NEAREST)
            lab = np.zeros_like(lab)
            lab[y0 : y0 + sh, x0 : x0 + sw] = small_lab
        if cfg.camera_aug:
            img = camera(np.ascontiguousarray(img), rng)
        if zoom > 1.0:
            ch, cw = int(round(h / zoom)), int(round(w / zoom))
            y0, x0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
            img = cv2.resize(
                img[y0 : y0 + ch, x0 : x0 + cw], (w, h), interpolation=cv2.INTER_LINEAR
            )
            lab = cv2.resize(
                lab[y0 : y0 + ch, x0 : x0 + cw], (w, h), interpolation=cv2.INTER_NEAREST
            )
        if rng.uniform() < 0.5:
            img, lab = img[:, ::-1], lab[:, ::-1]
        x = img.astype(np.float32)
        x = (x - x.mean()) * rng.uniform(0.8, 1.2) + x.mean() * rng.uniform(0.75, 1.25)
        out_x[i] = np.clip(x, 0, 255)
        out_y[i] = lab
    if cfg.crop is not None and (cfg.crop[1], cfg.crop[0]) != (h, w):
        cw, ch = min(cfg.crop[0], w), min(cfg.crop[1], h)
        y0, x0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
        return (
            np.ascontiguousarray(out_x[:, y0 : y0 + ch, x0 : x0 + cw]),
            np.ascontiguousarray(out_y[:, y0 : y0 + ch, x0 : x0 + cw]),
        )
    return out_x, out_y


def batch_loss(
    logits: Any,
    y: Any,
    weights: Any,
    cfg: TrainConfig,
    real: Any = None,
) -> Any:
    """The training loss of one batch (torch tensors): logits (B, C, h, w), targets y (B, h, w)
    int64 with 0 ignored, class weights (C,), ``real`` (B,) bool marks real photographs.

    Half the weighted cross entropy's mean, half the mean of its hardest ``ohem_fraction`` of
    pixels; with ``real_beam_or_slab`` a real photograph's beam pixel costs -log(p_beam + p_slab);
    plus ``column_iou_weight`` x (1 - soft column IoU). None when no pixel is labelled."""
    import torch
    from torch.nn import functional as F

    logp = F.log_softmax(logits, dim=1)
    pix = F.nll_loss(logp, y, weight=weights, ignore_index=0, reduction="none")
    if cfg.real_beam_or_slab and real is not None and bool(real.any()):
        either = -torch.logsumexp(logp[:, [int(Label.BEAM), int(Label.SLAB)]], dim=1)
        mask = (y == int(Label.BEAM)) & real.view(-1, 1, 1)
        pix = torch.where(mask, either * weights[int(Label.BEAM)], pix)
    valid = y != 0
    flat = pix[valid]
    if flat.numel() == 0:
        return None
    k = max(1, int(cfg.ohem_fraction * flat.numel()))
    loss = 0.5 * flat.mean() + 0.5 * torch.topk(flat, k, sorted=False).values.mean()
    if cfg.column_iou_weight > 0:
        p = logp[:, int(Label.COLUMN)].exp()[valid]
        t = (y[valid] == int(Label.COLUMN)).to(p.dtype)
        inter = (p * t).sum()
        union = (p + t - p * t).sum().clamp_min(1e-6)
        loss = loss + cfg.column_iou_weight * (1.0 - inter / union)
    return loss


def selection_score(entry: dict[str, Any]) -> float:
    """Checkpoint choice with real photographs: the mean of the real validation column IoU and
    bridge-vs-background IoU, and (when there is a simulator validation set) its column accuracy
    and mIoU, so that neither domain is given up for the other."""
    keys = ["val_real_column_iou", "val_real_bridge_iou", "val_column_acc", "val_miou"]
    vals = [float(entry[k]) for k in keys if k in entry and not math.isnan(float(entry[k]))]
    return float(np.mean(vals)) if vals else float("nan")


def evaluate_torch(model: Any, images: np.ndarray, labels: np.ndarray, batch: int = 32) -> Any:
    """Scores of the torch model on uint8 arrays (N, h, w, 3) / (N, h, w)."""
    import torch

    cm = np.zeros((NUM_CLASSES, NUM_CLASSES), np.int64)
    model.eval()
    with torch.no_grad():
        for s in range(0, len(images), batch):
            x = torch.from_numpy(images[s : s + batch].astype(np.float32)).permute(0, 3, 1, 2)
            logits = model(x).numpy()
            pred = np.argmax(logits[:, 1:], axis=1) + 1
            cm += confusion_matrix(labels[s : s + batch], pred)
    return scores_from_confusion(cm)


class _WeightAverage:
    """Exponential moving average of a model's floating-point state (weights and BN statistics);
    integer buffers (BN's batch counters) are copied. ``model`` is the averaged copy."""

    def __init__(self, model: Any, decay: float) -> None:
        import copy

        self.decay = decay
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)

    def update(self, model: Any) -> None:
        import torch

        with torch.no_grad():
            src = model.state_dict()
            for k, v in self.model.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(self.decay).add_(src[k].detach(), alpha=1.0 - self.decay)
                else:
                    v.copy_(src[k])


def train(
    images: np.ndarray,
    labels: np.ndarray,
    cfg: TrainConfig,
    val_images: np.ndarray | None = None,
    val_labels: np.ndarray | None = None,
    *,
    repeats: np.ndarray | None = None,
    real_val: tuple[np.ndarray, np.ndarray] | None = None,
    init_onnx: str | Path | None = None,
    real_mask: np.ndarray | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Train on uint8 arrays at the network input size; returns (model, history).

    ``repeats`` (N,) ints: how many times each sample is drawn per epoch (oversampling the real
    photographs). ``init_onnx``: start from the weights of an exported model of the same
    channels (``warmstart``), BN statistics recalibrated on the training images. ``real_mask``
    (N,) bool: which samples are real photographs (for ``cfg.real_beam_or_slab``).
    Keeps the weights of the epoch with the best validation score, else the last epoch's: the
    simulator validation mIoU, or with ``real_val`` (real photographs) ``selection_score``.
    Seeded: the same data and config give the same weights.
    """
    import torch

    n, h, w = labels.shape
    if images.shape != (n, h, w, 3) or (h, w) != (cfg.input_height, cfg.input_width):
        raise ValueError(
            f"training arrays must be (N, {cfg.input_height}, {cfg.input_width}[, 3]); "
            f"got {images.shape} and {labels.shape}"
        )
    if real_mask is not None and np.shape(real_mask) != (n,):
        raise ValueError(f"real_mask must be ({n},); got {np.shape(real_mask)}")
    is_real = np.zeros(n, bool) if real_mask is None else np.asarray(real_mask, bool)
    log = cfg.log or (lambda s: None)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    # channels-last runs the depthwise convolutions about 1.3x faster on the CPU; same arithmetic
    model = build_model(cfg)
    if init_onnx is not None:
        from perception.segmentation.warmstart import load_onnx_weights, recalibrate_bn

        log(f"initial weights from {init_onnx}: {load_onnx_weights(model, init_onnx)}")
        pick = np.random.default_rng(cfg.seed + 1).permutation(n)[:256]
        recalibrate_bn(model, images[np.sort(pick)])
    model = model.to(memory_format=torch.channels_last)
    ema = _WeightAverage(model, cfg.ema_decay) if cfg.ema_decay > 0 else None
    weights = torch.from_numpy(class_weights(labels, cfg))
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    pool = np.arange(n) if repeats is None else np.repeat(np.arange(n), np.asarray(repeats))
    steps_per_epoch = max(1, len(pool) // cfg.batch_size)
    total = steps_per_epoch * cfg.epochs
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt,
        max_lr=cfg.lr,
        total_steps=total,
        pct_start=cfg.lr_pct_start,
        div_factor=10,
        final_div_factor=100,
    )
    history: dict[str, Any] = {
        "config": {k: v for k, v in asdict(cfg).items() if k != "log"},
        "class_weights": weights.tolist(),
        "epochs": [],
    }
    best_state, best_miou = None, -1.0
    t0 = time.monotonic()
    for epoch in range(cfg.epochs):
        model.train()
        order = rng.permutation(pool)
        loss_sum = 0.0
        for step in range(steps_per_epoch):
            idx = np.sort(order[step * cfg.batch_size : (step + 1) * cfg.batch_size])
            xb, yb = _augment_batch(images[idx], labels[idx], rng, cfg)
            # (B, h, w, 3) permuted is already channels-last in memory
            x = torch.from_numpy(xb).permute(0, 3, 1, 2)
            y = torch.from_numpy(yb)
            logits = model(x)
            loss = batch_loss(logits, y, weights, cfg, torch.from_numpy(is_real[idx]))
            if loss is None:
                continue
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            if ema is not None:
                ema.update(model)
            loss_sum += float(loss.detach())
        entry: dict[str, Any] = {
            "epoch": epoch + 1,
            "loss": loss_sum / steps_per_epoch,
            "elapsed_s": round(time.monotonic() - t0, 1),
        }
        scored = ema.model if ema is not None else model
        sel = None
        if val_images is not None and val_labels is not None and len(val_images):
            sc = evaluate_torch(scored, val_images, val_labels)
            entry["val_miou"] = sel = sc.miou
            entry["val_column_acc"] = float(sc.pixel_accuracy[4])
        if real_val is not None:
            rs = evaluate_torch(scored, *real_val)
            entry["val_real_column_iou"] = float(rs.iou[4])
            entry["val_real_bridge_iou"] = binary_scores(rs.confusion, BRIDGE_IDS)["iou"]
            entry["val_real_miou"] = rs.miou
            sel = selection_score(entry)
            entry["val_selection"] = sel
        if sel is not None:
            if sel > best_miou:
                best_miou = sel
                best_state = {k: v.detach().clone() for k, v in scored.state_dict().items()}
                entry["best"] = True
        history["epochs"].append(entry)
        stop = cfg.max_minutes is not None and time.monotonic() - t0 > 60 * cfg.max_minutes
        if stop:
            entry["stopped_by_time_guard"] = True
        log(
            "epoch {epoch:3d}  loss {loss:.4f}  {rest}  ({elapsed_s:.0f} s)".format(
                rest="  ".join(
                    f"{k} {v:.4f}"
                    for k, v in entry.items()
                    if k.startswith("val") and not math.isnan(v)
                ),
                **entry,
            )
        )
        if stop:
            break
    if best_state is not None:
        model.load_state_dict(best_state)
    elif ema is not None:
        model.load_state_dict(ema.model.state_dict())
    model = model.to(memory_format=torch.contiguous_format)
    model.eval()
    history["train_seconds"] = round(time.monotonic() - t0, 1)
    return model, history


def export_onnx(
    model: Any, path: str | Path, cfg: TrainConfig, metadata: dict[str, str] | None = None
) -> Path:
    """Write the model as ONNX (opset 17): fixed 1x3xHxW float32 input ``rgb``, outputs ``logits``
    (1, C, H, W) and ``labels`` (1, H, W) uint8, the arg-max over ids 1.. (0 is never predicted)."""
    import onnx
    import torch

    class WithLabels(torch.nn.Module):
        def __init__(self, net: Any) -> None:
            super().__init__()
            self.net = net

        def forward(self, rgb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            logits = self.net(rgb)
            labels = (torch.argmax(logits[:, 1:], dim=1) + 1).to(torch.uint8)
            return logits, labels

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.eval()
    dummy = torch.zeros(1, 3, cfg.input_height, cfg.input_width)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.onnx.export(
        WithLabels(model).eval(),
        (dummy,),
        str(tmp),
        input_names=["rgb"],
        output_names=["logits", "labels"],
        opset_version=17,
        dynamo=False,
    )
    proto = onnx.load(str(tmp))
    meta = {"input": f"rgb float32 (1,3,{cfg.input_height},{cfg.input_width}) 0..255 RGB"}
    meta.update(metadata or {})
    for key, value in meta.items():
        prop = proto.metadata_props.add()
        prop.key, prop.value = key, str(value)
    onnx.save(proto, str(tmp))
    tmp.replace(path)
    return path


def check_onnx(
    model: Any, path: str | Path, images: np.ndarray, threads: int = 2
) -> dict[str, float]:
    """Compare onnxruntime with torch on uint8 images (N, h, w, 3); raises when they disagree.

    Returns the largest absolute logit difference and the fraction of pixels whose arg-max agrees.
    """
    import onnxruntime as ort
    import torch

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    sess = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    model.eval()
    max_diff, agree, total = 0.0, 0, 0
    with torch.no_grad():
        for img in images:
            x = img.astype(np.float32).transpose(2, 0, 1)[None].copy()
            ref = model(torch.from_numpy(x)).numpy()
            got = sess.run(["logits"], {"rgb": x})[0]
            max_diff = max(max_diff, float(np.abs(ref - got).max()))
            agree += int((ref[0, 1:].argmax(0) == got[0, 1:].argmax(0)).sum())
            total += ref.shape[2] * ref.shape[3]
    result = {"max_abs_logit_diff": max_diff, "argmax_agreement": agree / max(total, 1)}
    if max_diff > 1e-2 or result["argmax_agreement"] < 0.999:
        raise ValueError(f"{path}: onnxruntime disagrees with torch ({result})")
    return result
