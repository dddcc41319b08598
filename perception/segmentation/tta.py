"""Mirror test-time augmentation folded into the ONNX graph.

A network sees a scene and its left-right mirror image slightly differently; averaging the
logits of the two (the mirrored pass flipped back) is the standard flip test-time augmentation.
``fold_flip`` writes it into the graph itself: the layers up to ``logits`` are copied once
(weights shared, tensors renamed ``flip/...``) and fed the input mirrored along its width; the
copy's logits are mirrored back and averaged with the original's, and every consumer of
``logits`` (the ``labels`` arg-max, the graph output, a folded calibration offset downstream)
sees the average. ``Segmenter`` needs no change; the cost is a second forward pass.

On the held-out benchmark views the shipped model's column accuracy / IoU went from
94.80 / 89.81 % to 95.57 / 90.75 % with it (model card).
"""

from __future__ import annotations

from typing import Any

import numpy as np

PREFIX = "flip/"


def _ancestors(graph: Any, tensor: str) -> list[int]:
    """Indices (graph order) of the nodes ``tensor`` depends on."""
    producer = {out: i for i, node in enumerate(graph.node) for out in node.output}
    need, seen = [tensor], set()
    while need:
        t = need.pop()
        i = producer.get(t)
        if i is None or i in seen:
            continue
        seen.add(i)
        need.extend(graph.node[i].input)
    return sorted(seen)


def fold_flip(model: Any, logits_name: str = "logits") -> Any:
    """A copy of the ONNX ``model`` whose ``logits_name`` is the mean of the original pass and a
    pass over the width-mirrored input (mirrored back). The input must be (N, C, H, W)."""
    import onnx
    from onnx import helper, numpy_helper

    proto = onnx.ModelProto()
    proto.CopyFrom(model)
    graph = proto.graph
    if any(p.key == "flip_tta" for p in proto.metadata_props):
        raise ValueError("the model already averages a mirrored pass (metadata flip_tta)")
    inputs = [i.name for i in graph.input]
    if len(inputs) != 1:
        raise ValueError(f"expected one graph input, got {inputs}")
    x = inputs[0]
    dims = graph.input[0].type.tensor_type.shape.dim
    if len(dims) != 4:
        raise ValueError(f"input {x!r} must be (N, C, H, W), got rank {len(dims)}")
    nodes = _ancestors(graph, logits_name)
    if not nodes:
        raise ValueError(f"no node produces {logits_name!r}")
    initialisers = {i.name for i in graph.initializer}

    def renamed(t: str) -> str:
        return t if (t == "" or t in initialisers) else PREFIX + t

    big = np.iinfo(np.int64).max
    consts: dict[str, np.ndarray] = {
        "flip_starts": np.array([-1], np.int64),
        "flip_ends": np.array([-big], np.int64),
        "flip_axes": np.array([3], np.int64),
        "flip_steps": np.array([-1], np.int64),
        "flip_half": np.array(0.5, np.float32),
    }
    for name, value in consts.items():
        graph.initializer.append(numpy_helper.from_array(value, name))
    slice_args = ["flip_starts", "flip_ends", "flip_axes", "flip_steps"]
    copies = [helper.make_node("Slice", [x, *slice_args], [PREFIX + x], name="flip/input")]
    for i in nodes:
        node = graph.node[i]
        dup = onnx.NodeProto()
        dup.CopyFrom(node)
        dup.name = PREFIX + (node.name or f"node{i}")
        dup.input[:] = [renamed(t) for t in node.input]
        dup.output[:] = [renamed(t) for t in node.output]
        copies.append(dup)
    direct = f"{logits_name}_direct"
    producer = next(i for i in nodes if logits_name in graph.node[i].output)
    out = graph.node[producer].output
    out[list(out).index(logits_name)] = direct
    tail = [
        helper.make_node(
            "Slice", [PREFIX + logits_name, *slice_args], ["logits_mirrored"], name="flip/back"
        ),
        helper.make_node("Add", [direct, "logits_mirrored"], ["logits_sum"], name="flip/sum"),
        helper.make_node("Mul", ["logits_sum", "flip_half"], [logits_name], name="flip/mean"),
    ]
    # the copies and the mean go right after the original producer: consumers come later
    new_nodes = list(graph.node)
    at = producer + 1
    new_nodes[at:at] = copies + tail
    del graph.node[:]
    graph.node.extend(new_nodes)
    prop = proto.metadata_props.add()
    prop.key, prop.value = "flip_tta", "mean of the input and its width-mirror (logits)"
    onnx.checker.check_model(proto)
    return proto


def flip_reference(logits_of: Any, x: np.ndarray) -> np.ndarray:
    """What a folded model must output for the (H, W, 3) image ``x``: the mean of
    ``logits_of(x)`` and ``logits_of(mirror x)`` mirrored back ((C, h, w) each)."""
    z = logits_of(x)
    zf = logits_of(np.ascontiguousarray(x[:, ::-1]))[:, :, ::-1]
    return np.asarray(0.5 * (z + zf), np.float32)
