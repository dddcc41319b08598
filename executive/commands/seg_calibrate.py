"""``bridge-inspect seg calibrate``: per-class logit offsets chosen on validation views, folded
into the ONNX graph (``perception.segmentation.calibrate``).

    bridge-inspect seg calibrate --data VAL_DIR --model in.onnx --out out.onnx \
        [--classes column] [--criterion iou|miou] [--min-recall 0.97] [--json calib.json]

Validation views must come from training-side worlds (never the held-out benchmark worlds).
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, overload

import numpy as np


def register(sub: Any) -> None:
    """Add the ``calibrate`` subcommand to ``seg``'s subparsers."""
    p = sub.add_parser(
        "calibrate", help="choose per-class logit offsets on validation views, fold them into ONNX"
    )
    p.add_argument("--data", required=True, nargs="+", type=Path, help="validation TUM folder(s)")
    p.add_argument(
        "--folders",
        nargs="+",
        default=None,
        help="use only these sub-folders of --data (e.g. the training command's validation worlds)",
    )
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: shipped)")
    p.add_argument("--out", required=True, type=Path, help="the calibrated .onnx to write")
    p.add_argument("--classes", nargs="+", default=["column"], help="classes whose offset is swept")
    p.add_argument(
        "--target", default="column", help="class the criterion and --min-recall are about"
    )
    p.add_argument(
        "--criterion",
        choices=("iou", "miou"),
        default="iou",
        help="maximise the target's IoU, or the mean IoU",
    )
    p.add_argument(
        "--min-recall",
        type=float,
        default=None,
        help="only offsets with target recall (pixel accuracy) >= this on the validation views",
    )
    p.add_argument("--max-offset", type=float, default=4.0, help="sweep range +- (logits)")
    p.add_argument("--step", type=float, default=0.02, help="sweep step (logits)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", type=Path, default=None, help="write offsets, scores and curves")
    p.add_argument(
        "--real",
        type=Path,
        default=None,
        help="also count the validation split of real labelled photographs (SBCIV layout, "
        "640x480) in the criterion, pooled with the views of --data",
    )
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser(
        "tta", help="fold mirror test-time augmentation (mean with the flipped pass) into ONNX"
    )
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: shipped)")
    p.add_argument("--out", required=True, type=Path, help="the .onnx to write")
    p.add_argument(
        "--data", type=Path, default=None, help="check on the images of this TUM folder too"
    )
    p.add_argument("--threads", type=int, default=1)
    p.set_defaults(func=_cmd_tta)


class _ValidationViews(Sequence[tuple[np.ndarray, np.ndarray]]):
    """(logits, ground truth) of labelled views, the logits computed when asked (a sweep reads
    every view once; keeping 9 float planes per view would cost ~1.8 MB each)."""

    def __init__(self, seg: Any, folders: list[Path], real: Path | None = None) -> None:
        from executive.io.labelled import labelled_images, read_pair
        from perception.segmentation.realdata import list_real, read_real
        from perception.segmentation.segmenter import preprocess

        self._seg = seg
        self.inputs: list[np.ndarray] = []
        self.truth: list[np.ndarray] = []
        pairs = [read_pair(*p) for folder in folders for p in labelled_images(folder)]
        if real is not None:
            pairs += [read_real(it) for it in list_real(real) if it.split == "val"]
        for rgb, gt in pairs:
            x = preprocess(rgb, seg.input_width, seg.input_height)[0]
            self.inputs.append(x.transpose(1, 2, 0).astype(np.uint8))  # area-resized, lossless
            self.truth.append(gt)

    def __len__(self) -> int:
        return len(self.inputs)

    @overload
    def __getitem__(self, i: int) -> tuple[np.ndarray, np.ndarray]: ...
    @overload
    def __getitem__(self, i: slice) -> Sequence[tuple[np.ndarray, np.ndarray]]: ...
    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return self._seg.logits(self.inputs[i]), self.truth[i]


def verify_folded(
    original: Any, calibrated: Any, views: _ValidationViews, offsets: np.ndarray
) -> dict[str, Any]:
    """Run both sessions on the views: the calibrated graph's ``labels`` must equal
    ``argmax(logits + offsets)`` of the original; returns the agreement, the largest
    |logit difference - offset| and the calibrated model's confusion at full resolution."""
    import cv2

    from perception.segmentation.calibrate import labels_with_offsets
    from perception.segmentation.metrics import confusion_matrix

    agree, total, max_diff = 0, 0, 0.0
    cm = np.zeros((9, 9), np.int64)
    for x, gt in zip(views.inputs, views.truth):
        z0 = original.logits(x)
        z1 = calibrated.logits(x)
        max_diff = max(max_diff, float(np.abs(z1 - z0 - offsets[:, None, None]).max()))
        want = labels_with_offsets(z0, offsets)
        got = calibrated.predict(x)  # labels output of the graph at the network's resolution
        agree += int((got == want).sum())
        total += got.size
        full = cv2.resize(got, (gt.shape[1], gt.shape[0]), interpolation=cv2.INTER_NEAREST)
        cm += confusion_matrix(gt, full)
    return {"argmax_agreement": agree / max(total, 1), "max_abs_offset_error": max_diff, "cm": cm}


def run_calibration(
    model: Path | None,
    folders: list[Path],
    out: Path,
    cfg: Any,
    threads: int = 1,
    extra_metadata: dict[str, str] | None = None,
    log: Callable[[str], None] | None = None,
    real: Path | None = None,
) -> dict[str, Any]:
    """Calibrate ``model`` on ``folders``, write ``out`` and check it; returns a JSON-ready report.
    Raises ValueError when the written model does not reproduce argmax(logits + offsets)."""
    import onnx

    from core.labels import LABEL_NAMES
    from perception.segmentation import Segmenter
    from perception.segmentation.calibrate import calibrate, fold_offsets

    seg = Segmenter(model, threads=threads)
    views = _ValidationViews(seg, folders, real)
    if not len(views):
        raise ValueError(f"{folders[0]}: no labelled views")
    if log:
        log(f"{len(views)} validation views from {', '.join(f.name for f in folders)}")
    result = calibrate(views, cfg)
    proto = fold_offsets(onnx.load(str(seg.path)), result.offsets)
    entries = {p.key: p.value for p in proto.metadata_props}
    entries.update(extra_metadata or {})
    del proto.metadata_props[:]
    for key, value in entries.items():
        prop = proto.metadata_props.add()
        prop.key, prop.value = key, str(value)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    onnx.save(proto, str(tmp))
    tmp.replace(out)
    check = verify_folded(seg, Segmenter(out, threads=threads), views, result.offsets)
    if check["argmax_agreement"] < 1.0 or check["max_abs_offset_error"] > 1e-4:
        raise ValueError(
            f"{out}: calibrated graph disagrees with argmax(logits + offsets) "
            f"(agreement {check['argmax_agreement']:.6f}, |error| {check['max_abs_offset_error']:.2e})"
        )
    sweep_matches = bool(np.array_equal(check.pop("cm"), result.after.confusion))

    def named(v: np.ndarray) -> dict[str, float]:
        return {n: round(float(x), 4) for n, x in zip(LABEL_NAMES, v) if n != "unlabeled"}

    return {
        "model": str(seg.path),
        "out": str(out),
        "folders": [f.name for f in folders],
        "views": len(views),
        "config": {
            "classes": [LABEL_NAMES[c] for c in cfg.classes],
            "target": LABEL_NAMES[cfg.target],
            "criterion": cfg.criterion,
            "min_recall": cfg.min_recall,
            "max_offset": cfg.max_offset,
            "step": cfg.step,
        },
        "offsets": named(result.offsets),
        "constraint_met": result.constraint_met,
        "before": result.before.as_dict(),
        "after": result.after.as_dict(),
        "check": {**check, "sweep_matches_calibrated_model": sweep_matches},
        "curves": result.curves,
    }


def format_report(report: dict[str, Any]) -> str:
    """Offsets, and validation accuracy / IoU per class before and after."""
    lines = [
        f"offsets: {', '.join(f'{k} {v:+.2f}' for k, v in report['offsets'].items() if v)}"
        or "offsets: none",
        f"{'class':<14}{'acc before':>11}{'acc after':>11}{'IoU before':>12}{'IoU after':>11}",
    ]
    b, a = report["before"], report["after"]

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.2f}"

    for name in b["iou"]:
        if b["support"][name] == 0:
            continue
        lines.append(
            f"{name:<14}{pct(b['pixel_accuracy'][name]):>11}{pct(a['pixel_accuracy'][name]):>11}"
            f"{pct(b['iou'][name]):>12}{pct(a['iou'][name]):>11}"
        )
    lines.append(f"{'mIoU':<14}{'':>22}{pct(b['miou']):>12}{pct(a['miou']):>11}")
    c = report["check"]
    lines.append(
        f"check: labels == argmax(logits + offsets) on {100 * c['argmax_agreement']:.4f} % of "
        f"pixels, max |dlogit - offset| {c['max_abs_offset_error']:.1e}, sweep reproduces the "
        f"calibrated model's scores: {c['sweep_matches_calibrated_model']}"
    )
    if not report["constraint_met"]:
        lines.append("note: no offset reached --min-recall; the criterion was used unconstrained")
    return "\n".join(lines)


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from core.labels import label_by_name
    from executive.io.labelled import tum_folders
    from perception.segmentation.calibrate import CalibrationConfig

    folders = sorted({f for root in args.data for f in tum_folders(root)})
    if args.folders:
        missing = set(args.folders) - {f.name for f in folders}
        if missing:
            raise ValueError(f"--folders: not found under --data: {', '.join(sorted(missing))}")
        folders = [f for f in folders if f.name in set(args.folders)]
    cfg = CalibrationConfig(
        classes=tuple(int(label_by_name(c)) for c in args.classes),
        target=int(label_by_name(args.target)),
        criterion=args.criterion,
        min_recall=args.min_recall,
        max_offset=args.max_offset,
        step=args.step,
    )
    command = "bridge-inspect seg calibrate " + " ".join(shlex.quote(a) for a in sys.argv[3:])
    report = run_calibration(
        args.model,
        folders,
        args.out,
        cfg,
        threads=args.threads,
        extra_metadata={
            "calibration_command": command,
            "calibration_folders": ",".join(f.name for f in folders),
            **({} if args.real is None else {"calibration_real": f"{args.real.name} (val split)"}),
        },
        log=logging.getLogger(__name__).info,
        real=args.real,
    )
    report["command"] = command
    print(format_report(report))
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    print(f"{args.out}: {args.out.stat().st_size / 1e6:.2f} MB")
    return 0


def fold_flip_checked(
    model: Path | None,
    out: Path,
    images: Sequence[np.ndarray],
    threads: int = 1,
    extra_metadata: dict[str, str] | None = None,
) -> dict[str, float]:
    """Write ``model`` with the mirrored pass folded in (``perception.segmentation.tta``) to
    ``out`` and check that its logits equal the mean of the two passes run separately on
    ``images`` ((H, W, 3) uint8); raises ValueError (and writes nothing) when they do not.
    ``extra_metadata`` is added to the model's metadata (the command that made it)."""
    import onnx

    from perception.segmentation import Segmenter
    from perception.segmentation.segmenter import logits_to_labels, preprocess
    from perception.segmentation.tta import flip_reference, fold_flip

    seg = Segmenter(model, threads=threads)
    try:
        proto = fold_flip(onnx.load(str(seg.path)))
    except ValueError as exc:
        raise ValueError(f"{seg.path}: {exc}") from None
    for key, value in (extra_metadata or {}).items():
        prop = proto.metadata_props.add()
        prop.key, prop.value = key, str(value)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    onnx.save(proto, str(tmp))
    try:
        folded = Segmenter(tmp, threads=threads)
        max_diff, agree, total = 0.0, 0, 0
        for img in images:
            x = preprocess(img, seg.input_width, seg.input_height)[0]
            x = x.transpose(1, 2, 0).astype(np.uint8)
            want = flip_reference(seg.logits, x)
            max_diff = max(max_diff, float(np.abs(folded.logits(x) - want).max()))
            got = folded.predict(x)
            agree += int((got == logits_to_labels(want)).sum())
            total += got.size
        if max_diff > 1e-4 or agree != total:
            raise ValueError(
                f"{out}: folded graph disagrees with the two passes run separately "
                f"(max |dlogit| {max_diff:.2e}, arg-max agreement {agree / max(total, 1):.6f})"
            )
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(out)
    return {"images": len(images), "max_abs_logit_error": max_diff, "argmax_agreement": 1.0}


def _cmd_tta(args: argparse.Namespace) -> int:
    from executive.io.labelled import labelled_images, read_pair, tum_folders

    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (192, 256, 3), dtype=np.uint8) for _ in range(2)]
    if args.data is not None:
        for folder in tum_folders(args.data):
            images += [read_pair(r, lb)[0] for r, lb in labelled_images(folder)[:10]]
    command = "bridge-inspect seg tta " + " ".join(shlex.quote(a) for a in sys.argv[3:])
    check = fold_flip_checked(
        args.model, args.out, images, threads=args.threads, extra_metadata={"tta_command": command}
    )
    print(
        f"{args.out}: mirror pass folded in; logits match the two separate passes on "
        f"{check['images']} images (max |dlogit| {check['max_abs_logit_error']:.1e}, "
        f"arg-max agreement 100 %); {args.out.stat().st_size / 1e6:.2f} MB"
    )
    return 0
