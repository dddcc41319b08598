"""Load the weights of an exported ONNX model back into the torch network of ``train.py``.

The shipped ONNX holds the weights, not a torch checkpoint: the export folded every BatchNorm
into the convolution before it (weight and bias changed), and ``seg tta`` / ``seg calibrate``
added a mirrored copy of the layers (same initialisers) and a logit offset. The torch module of a
``/net/<path>/Conv`` node is found from the node name (the exporter writes the module scope into
it). A folded convolution gets the folded weight, and its BatchNorm is set so that in eval mode
it adds the folded bias and nothing else, whatever running statistics it is given; its running
statistics are then set to those of the training images (``recalibrate_bn``, mean and variance of
each BN input over a batch), with gamma and beta adjusted to keep the function unchanged, so that
training mode (batch statistics) starts from the same network too.
The logit offsets are not loaded (they are chosen again after training); the mirrored copy is
ignored (it shares the original's weights).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def module_path(node_name: str) -> str | None:
    """``/net/glob/glob.0/block/block.0/block.0.0/Conv`` -> ``glob.0.block.0.0``; None for nodes
    outside the network or of the mirrored copy (``flip/...``)."""
    parts = node_name.strip("/").split("/")
    if len(parts) < 3 or parts[0] != "net" or parts[-1] != "Conv":
        return None
    scope = parts[1:-1]
    keep = [c for c, nxt in zip(scope, scope[1:] + [""]) if not nxt.startswith(c + ".")]
    return ".".join(keep)


def onnx_conv_weights(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
    """Torch module path -> (weight, bias) of every network convolution in the ONNX file."""
    import onnx
    from onnx import numpy_helper

    proto = onnx.load(str(path))
    inits = {i.name: numpy_helper.to_array(i) for i in proto.graph.initializer}
    out: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    for node in proto.graph.node:
        if node.op_type != "Conv":
            continue
        mod = module_path(node.name)
        if mod is None:
            continue
        w = inits[node.input[1]]
        b = inits[node.input[2]] if len(node.input) > 2 and node.input[2] else None
        out[mod] = (w, b)
    return out


def _next_bn(modules: dict[str, Any], conv_path: str) -> str | None:
    head, _, last = conv_path.rpartition(".")
    if not last.isdigit():
        return None
    cand = f"{head}.{int(last) + 1}" if head else str(int(last) + 1)
    return cand if type(modules.get(cand)).__name__ == "BatchNorm2d" else None


def load_onnx_weights(model: Any, path: str | Path) -> dict[str, int]:
    """Set every Conv2d (and its BatchNorm) of the torch ``model`` from the ONNX file; raises when
    a convolution is missing from the file or its shape differs. Returns counts for the log."""
    import torch

    weights = onnx_conv_weights(path)
    modules = dict(model.named_modules())
    convs = [n for n, m in modules.items() if isinstance(m, torch.nn.Conv2d)]
    missing = [n for n in convs if n not in weights]
    if missing:
        raise ValueError(f"{path}: no weights for {', '.join(missing[:4])} (another architecture?)")
    folded = 0
    with torch.no_grad():
        for name in convs:
            conv = modules[name]
            w, b = weights[name]
            if tuple(w.shape) != tuple(conv.weight.shape):
                raise ValueError(
                    f"{path}: {name} has shape {w.shape}, the network {tuple(conv.weight.shape)} "
                    "(use the model's --channels)"
                )
            conv.weight.copy_(torch.from_numpy(np.array(w)))
            bn_name = _next_bn(modules, name)
            if bn_name is None:
                if conv.bias is None or b is None:
                    raise ValueError(f"{path}: {name} has no BatchNorm and no bias to load")
                conv.bias.copy_(torch.from_numpy(np.array(b)))
                continue
            bn = modules[bn_name]
            bias = torch.zeros(w.shape[0]) if b is None else torch.from_numpy(np.array(b))
            bn.running_mean.zero_()
            bn.running_var.fill_(1.0 - bn.eps)
            bn.weight.fill_(1.0)
            bn.bias.copy_(bias)
            folded += 1
    return {"convolutions": len(convs), "batchnorms": folded}


def recalibrate_bn(model: Any, images: np.ndarray, batch: int = 32) -> None:
    """Give every BatchNorm the running statistics of its input over ``images`` (N, h, w, 3)
    uint8, keeping the eval-mode function unchanged (gamma = sqrt(var + eps) / sqrt(old var +
    eps) * old gamma, beta shifted to match)."""
    import torch

    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    sums: dict[int, list[Any]] = {id(m): [0.0, 0.0, 0] for m in bns}

    def hook(mod: Any, inp: tuple[Any, ...], _out: Any) -> None:
        x = inp[0].detach().double()
        acc = sums[id(mod)]
        acc[0] = acc[0] + x.sum(dim=(0, 2, 3))
        acc[1] = acc[1] + (x * x).sum(dim=(0, 2, 3))
        acc[2] += x.shape[0] * x.shape[2] * x.shape[3]

    handles = [m.register_forward_hook(hook) for m in bns]
    model.eval()
    with torch.no_grad():
        for s in range(0, len(images), batch):
            x = torch.from_numpy(images[s : s + batch].astype(np.float32)).permute(0, 3, 1, 2)
            model(x)
    for h in handles:
        h.remove()
    with torch.no_grad():
        for m in bns:
            s1, s2, n = sums[id(m)]
            run_mean, run_var = m.running_mean, m.running_var
            assert run_mean is not None and run_var is not None  # track_running_stats is on
            mean = (s1 / n).float()
            var = (s2 / n - (s1 / n) ** 2).clamp_min(1e-6).float()
            old_std = torch.sqrt(run_var + m.eps)
            new_std = torch.sqrt(var + m.eps)
            # y = g (x - mu) / std + b must be unchanged: g' = g new_std / old_std,
            # b' = b + g (mean - mu) / old_std
            m.bias.add_(m.weight * (mean - run_mean) / old_std)
            m.weight.mul_(new_std / old_std)
            run_mean.copy_(mean)
            run_var.copy_(var)
