"""``bridge-inspect seg``: segmentation data sets, training, prediction and evaluation.

- ``seg dataset --worlds random viaduct_2 ... --out DIR --frames N`` renders domain-randomised
  views (random worlds, textures, clutter, camera height/pitch, photometric changes) as TUM
  folders with labels, one per world, under DIR;
- ``seg train --data DIR --out model.onnx`` trains the network (needs the ``train`` extra: torch);
- ``seg predict DIR --out OUT`` writes a label PNG for every image of a TUM folder;
- ``seg eval DIR`` prints per-class pixel accuracy (the paper's Table 3), IoU, mIoU, confusion;
- ``seg tta --out out.onnx`` folds mirror test-time augmentation into the graph (``perception.segmentation.tta``);
- ``seg calibrate --data VAL --model in.onnx --out out.onnx`` chooses per-class logit offsets on
  validation views and folds them into the graph (``executive/commands/seg_calibrate.py``).
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from executive.commands import seg_calibrate
from executive.io.labelled import labelled_images, read_pair, tum_folders


def register(subparsers: Any) -> None:
    seg = subparsers.add_parser("seg", help="segmentation: data sets, training, prediction, scores")
    sub = seg.add_subparsers(dest="seg_command", metavar="SUBCOMMAND")
    seg.set_defaults(func=lambda args: (seg.print_help(), 1)[1])

    p = sub.add_parser("dataset", help="render domain-randomised labelled views (TUM layout)")
    p.add_argument(
        "--worlds",
        nargs="+",
        default=["random"],
        help="shipped world names or files; 'random' adds --random-worlds generated worlds",
    )
    p.add_argument("--random-worlds", type=int, default=24, help="how many random worlds")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--frames", type=int, default=1200, help="frames in all, spread over worlds")
    p.add_argument("--seed", type=int, default=0, help="seed of worlds, views and augmentation")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument(
        "--texture-seed-offset",
        type=int,
        default=None,
        help="re-seed the shipped worlds' textures with seed+offset (held-out appearance)",
    )
    p.add_argument("--elevated", type=float, default=0.15, help="fraction of views above the deck")
    p.add_argument("--no-photometric", action="store_true", help="render clean images")
    p.set_defaults(func=_cmd_dataset)

    p = sub.add_parser("train", help="train the network and export it to ONNX (needs torch)")
    p.add_argument("--data", required=True, nargs="+", type=Path, help="folder(s) from seg dataset")
    p.add_argument("--out", required=True, type=Path, help="the .onnx file to write")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=4e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--input-size", default="256x192", help="network input WxH")
    p.add_argument("--crop", default="192x144", help="training crop WxH, or 'none'")
    p.add_argument(
        "--val-fraction", type=float, default=0.1, help="folders held out for validation"
    )
    p.add_argument(
        "--class-weight-power",
        type=float,
        default=0.5,
        help="class weight = (median freq / freq) ** power; 0 = unweighted",
    )
    p.add_argument(
        "--channels",
        default="16,32,48,64,96,64",
        help="network channels: stem,1/4,1/8,1/16,1/32,fusion (comma-separated)",
    )
    p.add_argument("--max-minutes", type=float, default=None, help="wall-clock guard")
    p.add_argument(
        "--ema-decay",
        type=float,
        default=0.0,
        help="per-step decay of an average of the weights that is validated and kept (0 = off)",
    )
    p.add_argument("--history", type=Path, default=None, help="write the training log as JSON")
    p.add_argument(
        "--real",
        type=Path,
        default=None,
        help="also train on the 'train' split of real labelled photographs (SBCIV layout: "
        "images/, labels/, index.csv) and choose the epoch on their 'val' split as well",
    )
    p.add_argument(
        "--real-repeat", type=int, default=2, help="draws of each real photograph per epoch"
    )
    p.add_argument(
        "--init", type=Path, default=None, help="start from the weights of this ONNX model"
    )
    p.add_argument(
        "--camera-aug",
        action="store_true",
        help="per-sample camera augmentation (colour, exposure, blur, noise, JPEG)",
    )
    p.add_argument(
        "--zoom-out-prob", type=float, default=0.0, help="probability of a zoom-out (scale < 1)"
    )
    p.add_argument(
        "--warmup", type=float, default=0.1, help="fraction of the schedule spent warming up"
    )
    p.add_argument(
        "--real-beam-or-slab",
        action="store_true",
        help="on the real photographs a beam pixel is right when called beam or slab "
        "(their steel girders otherwise teach the network to call concrete beams slab)",
    )
    p.add_argument(
        "--column-iou-weight",
        type=float,
        default=0.0,
        help="weight of a soft column-IoU (Jaccard) term in the loss (0 = off)",
    )
    p.add_argument(
        "--calibrate-min-recall",
        type=float,
        default=None,
        help="after export, run seg calibrate (column offset, best column IoU with at least this "
        "column recall) on the validation folders and overwrite --out with the calibrated model",
    )
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("predict", help="label PNGs (uint8 ids) for every image of a TUM folder")
    p.add_argument("folder", type=Path)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: shipped)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--color", action="store_true", help="also write colour previews")
    p.set_defaults(func=_cmd_predict)

    p = sub.add_parser("eval", help="per-class pixel accuracy, IoU, mIoU, confusion matrix")
    p.add_argument(
        "folder", type=Path, nargs="?", help="a TUM folder with labels/, or a folder of them"
    )
    p.add_argument(
        "--real",
        type=Path,
        default=None,
        help="also score real labelled photographs (SBCIV layout), resized to 640x480",
    )
    p.add_argument(
        "--split",
        choices=("val", "train", "all"),
        default="val",
        help="which split of --real to score (default: the validation split)",
    )
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: shipped)")
    p.add_argument("--pred", type=Path, default=None, help="score label PNGs from seg predict")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", type=Path, default=None, help="also write the scores as JSON")
    p.set_defaults(func=_cmd_eval)

    seg_calibrate.register(sub)


# ---------------------------------------------------------------------------------------------
# helpers shared with benchmarks/segmentation.py


def evaluate_folders(
    folders: list[Path], predict: Any, log: Any = None
) -> tuple[Any, dict[str, Any], list[float]]:
    """Pooled scores, scores per folder, and per-frame predict() milliseconds."""
    from perception.segmentation.metrics import confusion_matrix, scores_from_confusion

    total = None
    per: dict[str, Any] = {}
    ms: list[float] = []
    for folder in folders:
        cm = None
        for rgb_path, label_path in labelled_images(folder):
            rgb, gt = read_pair(rgb_path, label_path)
            t0 = time.perf_counter()
            pred = predict(rgb, rgb_path)
            ms.append(1000 * (time.perf_counter() - t0))
            c = confusion_matrix(gt, pred)
            cm = c if cm is None else cm + c
        if cm is None:
            continue
        per[folder.name] = scores_from_confusion(cm)
        total = cm if total is None else total + cm
        if log:
            log(f"{folder.name}: column acc {100 * per[folder.name].pixel_accuracy[4]:.2f} %")
    if total is None:
        raise FileNotFoundError(f"{folders[0]}: no labelled images")
    return scores_from_confusion(total), per, ms


def evaluate_real(folder: Path, predict: Any, split: str = "val") -> dict[str, Any]:
    """Scores on real photographs (``realdata`` layout) at 640x480: pooled per-class scores, the
    column's IoU / recall / precision, bridge-vs-background IoU / recall / precision, the number
    of images and per-frame predict() milliseconds. ``split``: val, train or all."""
    from perception.segmentation.metrics import (
        BRIDGE_IDS,
        binary_scores,
        class_scores,
        confusion_matrix,
        scores_from_confusion,
    )
    from perception.segmentation.realdata import list_real, read_real

    items = [it for it in list_real(folder) if split == "all" or it.split == split]
    if not items:
        raise FileNotFoundError(f"{folder}: no images in the {split!r} split")
    cm = np.zeros((9, 9), np.int64)
    ms = []
    for item in items:
        rgb, gt = read_real(item)
        t0 = time.perf_counter()
        pred = predict(rgb, item.image)
        ms.append(1000 * (time.perf_counter() - t0))
        cm += confusion_matrix(gt, pred)
    return {
        "split": split,
        "images": len(items),
        "scores": scores_from_confusion(cm),
        "column": class_scores(cm, 4),
        "bridge": binary_scores(cm, BRIDGE_IDS),
        "ms": ms,
    }


def format_real(r: dict[str, Any], title: str) -> str:
    """The headline lines of ``evaluate_real``: column and bridge-vs-background figures."""
    c, b = r["column"], r["bridge"]
    return (
        f"{title}: {r['images']} real photographs ({r['split']} split), 640x480\n"
        f"column IoU {100 * c['iou']:.2f} %  recall {100 * c['recall']:.2f} %  "
        f"precision {100 * c['precision']:.2f} %\n"
        f"bridge-vs-background IoU {100 * b['iou']:.2f} %  recall {100 * b['recall']:.2f} %  "
        f"precision {100 * b['precision']:.2f} %"
    )


def real_as_dict(r: dict[str, Any]) -> dict[str, Any]:
    """JSON-ready ``evaluate_real`` result."""
    return {
        "split": r["split"],
        "images": r["images"],
        "column": r["column"],
        "bridge_vs_background": r["bridge"],
        "pooled": r["scores"].as_dict(),
    }


# ---------------------------------------------------------------------------------------------
# data sets: worlds, views, rendering


def resolve_worlds(names: list[str], n_random: int, seed: int, out: Path) -> list[Any]:
    """Worlds by name or file; ``random`` adds ``n_random`` generated ones (saved in out/worlds/)."""
    import yaml

    from perception.segmentation.worldgen import random_world_spec
    from sim.world import WorldError, load_world, parse_world

    worlds = []
    for name in names:
        if name != "random":
            worlds.append(load_world(name))
            continue
        (out / "worlds").mkdir(parents=True, exist_ok=True)
        for i in range(n_random):
            wseed = seed * 1000 + i
            for attempt in range(30):
                spec = random_world_spec(wseed, attempt=attempt)
                text = yaml.safe_dump(spec, sort_keys=False)
                path = out / "worlds" / f"{spec['name']}.yaml"
                try:
                    world = parse_world(text, str(path), path)
                except WorldError:
                    continue
                path.write_text(text)
                worlds.append(world)
                break
            else:
                raise ValueError(f"random world {wseed}: 30 draws rejected by sim.world")
    return worlds


def _blocked(world: Any, xy: np.ndarray, clearance_m: float) -> bool:
    from sim.world import point_in_polygon, rect_corners

    for col in world.columns:
        poly = rect_corners(
            col.x, col.y, col.width + 2 * clearance_m, col.depth + 2 * clearance_m, col.yaw_rad
        )
        if point_in_polygon(xy, poly):
            return True
    for cl in world.clutter:
        if cl.type == "cylinder":
            if np.hypot(*(xy - [cl.x, cl.y])) < cl.size[0] / 2 + clearance_m:
                return True
        elif point_in_polygon(
            xy,
            rect_corners(
                cl.x, cl.y, cl.size[0] + 2 * clearance_m, cl.size[1] + 2 * clearance_m, cl.yaw_rad
            ),
        ):
            return True
    return False


def sample_view(world: Any, rng: np.random.Generator, elevated: bool) -> np.ndarray:
    """A random camera pose T_world_cam (4, 4): a ground robot's view (a close-up of a column
    face, a view aimed at a column, or any heading) at a jittered height and pitch, or, with
    ``elevated``, a view from above the deck looking down on it (the only way to see rails)."""
    from robots.port import Pose2D
    from robots.spec import CameraMount
    from sim.world import column_faces

    d = world.deck
    c, s = np.cos(d.yaw_rad), np.sin(d.yaw_rad)
    R = np.array([[c, -s], [s, c]])
    centre = np.array([d.x, d.y])
    if elevated:
        top = d.soffit + d.thickness
        lx = rng.uniform(-d.length / 2, d.length / 2)
        ly = rng.choice([-1.0, 1.0]) * rng.uniform(0.0, d.width / 2 + 6.0)
        z = top + rng.uniform(1.0, 6.0)
        xy = R @ [lx, ly] + centre
        target = R @ [lx + rng.uniform(-4, 4), rng.uniform(-1.0, 1.0)] + centre
        dist = max(float(np.hypot(*(target - xy))), 0.5)
        yaw = float(np.arctan2(*(target - xy)[::-1])) if dist > 0.6 else rng.uniform(-np.pi, np.pi)
        pitch = float(np.clip(-np.arctan2(z - top, dist) + rng.uniform(-0.15, 0.15), -1.3, -0.15))
    else:
        mode = rng.uniform()
        for _ in range(200):
            if mode < 0.3:  # close-up of a face, as the mission takes them
                col = world.columns[int(rng.integers(len(world.columns)))]
                _, fc, n = column_faces(col)[int(rng.integers(4))]
                t = np.array([-n[1], n[0]])
                xy = fc + n * rng.uniform(0.35, 2.5) + t * rng.uniform(-0.8, 0.8)
                yaw = float(np.arctan2(-n[1], -n[0]) + rng.uniform(-0.5, 0.5))
            else:
                lx = rng.uniform(-d.length / 2 - 2.2, d.length / 2 + 2.2)
                ly = rng.uniform(-d.width / 2 - 6.0, d.width / 2 + 6.0)
                xy = R @ [lx, ly] + centre
                if mode < 0.7:
                    col = world.columns[int(rng.integers(len(world.columns)))]
                    yaw = float(np.arctan2(col.y - xy[1], col.x - xy[0]) + rng.uniform(-0.6, 0.6))
                else:
                    yaw = rng.uniform(-np.pi, np.pi)
            if not _blocked(world, xy, 0.25):
                break
        z = rng.uniform(0.12, 0.45) if rng.uniform() < 0.7 else rng.uniform(0.45, 1.6)
        pitch = rng.uniform(-0.15, 0.5)
    roll = rng.uniform(-0.06, 0.06)
    Rz = np.eye(4)
    Rz[:2, :2] = [[np.cos(roll), -np.sin(roll)], [np.sin(roll), np.cos(roll)]]
    mount = CameraMount(x_m=0.0, y_m=0.0, z_m=float(z), pitch_rad=float(pitch))
    return Pose2D(float(xy[0]), float(xy[1]), float(yaw)).T() @ mount.T_base_cam() @ Rz


def render_dataset(
    worlds: list[Any],
    out: Path,
    frames: int,
    seed: int,
    width: int = 640,
    height: int = 480,
    elevated_fraction: float = 0.15,
    photometric: bool = True,
    texture_seed_offset: int | None = None,
    log: Any = None,
) -> dict[str, Any]:
    """Render ``frames`` labelled views spread over ``worlds`` into out/<world>/ TUM folders."""
    import dataclasses
    import math

    from core.camera import CameraIntrinsics, RgbdFrame
    from executive.io.tum import TumWriter
    from perception.segmentation.augment import photometric as augment
    from sim.render import RaycastRenderer
    from sim.scene import build_scene
    from sim.textures import build_atlas

    out.mkdir(parents=True, exist_ok=True)
    manifest: dict[str, Any] = {
        "worlds": [],
        "frames": 0,
        "seed": seed,
        "width": width,
        "height": height,
        "elevated_fraction": elevated_fraction,
        "photometric": photometric,
        "texture_seed_offset": texture_seed_offset,
    }
    for wi, world in enumerate(worlds):
        if texture_seed_offset is not None:
            world = dataclasses.replace(world, seed=world.seed + texture_seed_offset)
        n = frames // len(worlds) + (1 if wi < frames % len(worlds) else 0)
        rng = np.random.default_rng([seed, wi, 77])
        K = CameraIntrinsics.from_hfov(width, height, world.camera.hfov_rad)
        renderer = RaycastRenderer(build_scene(world), build_atlas(world.seed), K, threads=1)
        folder = out / world.name.replace("-", "_")
        written = 0
        with TumWriter(folder, K) as writer:
            tries = 0
            while written < n and tries < 4 * n + 20:
                tries += 1
                T = sample_view(world, rng, elevated=rng.uniform() < elevated_fraction)
                rgb, depth, labels = renderer.render(T)
                if np.mean(labels > 0) < 0.25:  # mostly sky: little to learn
                    continue
                if photometric and rng.uniform() < 0.85:
                    rgb = augment(rgb, rng)
                writer.write(RgbdFrame(written / 30.0, rgb, depth, K, labels), T)
                written += 1
        manifest["worlds"].append(
            {
                "name": world.name,
                "folder": folder.name,
                "seed": world.seed,
                "low_texture": world.low_texture,
                "frames": written,
                "file": None if world.path is None else str(world.path),
            }
        )
        manifest["frames"] += written
        if log:
            log(f"{folder.name}: {written} frames (texture seed {world.seed})")
    manifest["hfov_deg"] = math.degrees(worlds[0].camera.hfov_rad) if worlds else None
    return manifest


# ---------------------------------------------------------------------------------------------
# handlers


def _cmd_dataset(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise ValueError(f"--frames: must be >= 1, got {args.frames}")
    worlds = resolve_worlds(args.worlds, args.random_worlds, args.seed, args.out)
    manifest = render_dataset(
        worlds,
        args.out,
        frames=args.frames,
        seed=args.seed,
        width=args.width,
        height=args.height,
        elevated_fraction=args.elevated,
        photometric=not args.no_photometric,
        texture_seed_offset=args.texture_seed_offset,
        log=logging.getLogger(__name__).info,
    )
    manifest["command"] = "bridge-inspect seg dataset " + " ".join(
        shlex.quote(a) for a in sys.argv[3:]
    )
    (args.out / "dataset.json").write_text(json.dumps(manifest, indent=2) + "\n")
    print(f"{manifest['frames']} frames from {len(manifest['worlds'])} worlds in {args.out}")
    return 0


def _parse_size(text: str, what: str = "--input-size", multiple: int = 32) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"{what}: expected WxH such as 256x192, got {text!r}") from None
    if w % multiple or h % multiple or w <= 0 or h <= 0:
        raise ValueError(f"{what}: width and height must be multiples of {multiple}, got {text}")
    return w, h


def _parse_channels(text: str) -> tuple[int, ...]:
    try:
        channels = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(
            f"--channels: expected six integers such as 16,32,48,64,96,64, got {text!r}"
        ) from None
    if len(channels) != 6 or min(channels) <= 0:
        raise ValueError(f"--channels: expected six positive integers, got {text!r}")
    return channels


def load_training_arrays(
    folders: list[Path], width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """All labelled images of the folders at the network's input size (uint8)."""
    import cv2

    from perception.segmentation.segmenter import preprocess

    xs, ys = [], []
    for folder in folders:
        for rgb_path, label_path in labelled_images(folder):
            rgb, lab = read_pair(rgb_path, label_path)
            xs.append(preprocess(rgb, width, height)[0].transpose(1, 2, 0).astype(np.uint8))
            ys.append(cv2.resize(lab, (width, height), interpolation=cv2.INTER_NEAREST))
    return np.stack(xs), np.stack(ys)


def _cmd_train(args: argparse.Namespace) -> int:
    try:
        from perception.segmentation.train import TrainConfig, check_onnx, export_onnx, train
    except ModuleNotFoundError as exc:
        raise ValueError(f"seg train needs the training extra ({exc.name} is missing)") from None
    width, height = _parse_size(args.input_size)
    channels = _parse_channels(args.channels)
    folders = sorted({f for root in args.data for f in tum_folders(root)})
    n_val = int(round(args.val_fraction * len(folders))) if len(folders) > 1 else 0
    # validation folders: every k-th, so that they span the world generator's range
    val = folders[:: max(1, len(folders) // n_val)][:n_val] if n_val else []
    tr = [f for f in folders if f not in val]
    log = logging.getLogger(__name__).info
    log(f"loading {len(tr)} training and {len(val)} validation folders ...")
    x, y = load_training_arrays(tr, width, height)
    vx, vy = load_training_arrays(val, width, height) if val else (None, None)
    log(f"{len(x)} training frames, {0 if vx is None else len(vx)} validation frames")
    repeats, real_val, real_mask = None, None, None
    real_names: dict[str, list[str]] = {"train": [], "val": []}
    if args.real is not None:
        from perception.segmentation.realdata import load_real_arrays

        rx, ry, real_names["train"] = load_real_arrays(args.real, "train", width, height)
        rvx, rvy, real_names["val"] = load_real_arrays(args.real, "val", width, height)
        real_val = (rvx, rvy)
        repeats = np.concatenate(
            [np.ones(len(x), np.int64), np.full(len(rx), max(1, args.real_repeat), np.int64)]
        )
        real_mask = np.concatenate([np.zeros(len(x), bool), np.ones(len(rx), bool)])
        x, y = np.concatenate([x, rx]), np.concatenate([y, ry])
        log(
            f"+ {len(rx)} real training photographs (x{args.real_repeat}), {len(rvx)} real validation"
        )
    cfg = TrainConfig(
        input_width=width,
        input_height=height,
        epochs=args.epochs,
        batch_size=args.batch,
        lr=args.lr,
        seed=args.seed,
        threads=args.threads,
        max_minutes=args.max_minutes,
        ema_decay=args.ema_decay,
        class_weight_power=args.class_weight_power,
        crop=None if args.crop == "none" else _parse_size(args.crop, "--crop", 16),
        width=channels,
        camera_aug=args.camera_aug,
        zoom_out_prob=args.zoom_out_prob,
        lr_pct_start=args.warmup,
        real_beam_or_slab=args.real_beam_or_slab,
        column_iou_weight=args.column_iou_weight,
        log=log,
    )
    model, history = train(
        x,
        y,
        cfg,
        vx,
        vy,
        repeats=repeats,
        real_val=real_val,
        init_onnx=args.init,
        real_mask=real_mask,
    )
    command = "bridge-inspect seg train " + " ".join(shlex.quote(a) for a in sys.argv[3:])
    meta = {
        "command": command,
        "seed": str(args.seed),
        "epochs": str(args.epochs),
        "train_frames": str(len(x)),
        "channels": ",".join(str(c) for c in channels),
        "train_folders": ",".join(f.name for f in tr),
        "classes": "unlabeled,nonbridge,slab,beam,column,nonstructural,rail,sleeper,other",
    }
    if args.real is not None:
        meta["real_train_images"] = str(len(real_names["train"]))
        meta["real_val_images"] = ",".join(real_names["val"])
    if args.init is not None:
        meta["init"] = args.init.name
    path = export_onnx(model, args.out, cfg, meta)
    check = check_onnx(model, path, (vx if vx is not None else x)[:4], threads=args.threads)
    history.update(
        {
            "onnx_check": check,
            "train_folders": [str(f) for f in tr],
            "val_folders": [str(f) for f in val],
            "real_train": real_names["train"],
            "real_val": real_names["val"],
        }
    )
    if args.calibrate_min_recall is not None:
        if not val:
            raise ValueError("--calibrate-min-recall needs validation folders (--val-fraction)")
        from perception.segmentation.calibrate import CalibrationConfig

        cal_cfg = CalibrationConfig(min_recall=args.calibrate_min_recall)
        cal = seg_calibrate.run_calibration(
            path,
            val,
            path,
            cal_cfg,
            threads=args.threads,
            extra_metadata={"calibration_folders": ",".join(f.name for f in val)},
            log=log,
        )
        log(seg_calibrate.format_report(cal))
        history["calibration"] = {k: cal[k] for k in ("offsets", "before", "after", "check")}
    if args.history:
        args.history.write_text(json.dumps(history, indent=2) + "\n")
    size_mb = path.stat().st_size / 1e6
    print(
        f"{path}: {size_mb:.2f} MB, onnxruntime vs torch max |dlogit| {check['max_abs_logit_diff']:.2e}"
    )
    return 0


def _cmd_predict(args: argparse.Namespace) -> int:
    import cv2

    from core.labels import colorize
    from executive.io.tum import _read_list
    from perception.segmentation import Segmenter

    seg = Segmenter(args.model, threads=args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    entries = _read_list(args.folder / "rgb.txt")
    for _, rel in entries:
        bgr = cv2.imread(str(args.folder / rel), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileNotFoundError(f"{args.folder / rel}: missing or not an image")
        labels = seg.predict(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        name = Path(rel).name
        cv2.imwrite(str(args.out / name), labels)
        if args.color:
            preview = cv2.cvtColor(colorize(labels), cv2.COLOR_RGB2BGR)
            cv2.imwrite(str(args.out / f"{Path(name).stem}_color.png"), preview)
    print(f"{len(entries)} label images in {args.out}")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    import cv2

    from perception.segmentation import Segmenter
    from perception.segmentation.metrics import format_scores

    if args.folder is None and args.real is None:
        raise ValueError("seg eval: give a TUM folder, --real DIR, or both")
    if args.pred is not None and args.real is not None:
        raise ValueError("seg eval: --pred scores a TUM folder only, not --real")
    folders = tum_folders(args.folder) if args.folder is not None else []
    if args.pred is not None:

        def predict(rgb: np.ndarray, rgb_path: Path) -> np.ndarray:
            path = args.pred / rgb_path.name
            lab = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if lab is None or lab.shape != rgb.shape[:2]:
                raise FileNotFoundError(f"{path}: missing, unreadable or not the image's size")
            return lab

    else:
        seg = Segmenter(args.model, threads=args.threads)

        def predict(rgb: np.ndarray, rgb_path: Path) -> np.ndarray:
            return seg.predict(rgb)

    out: dict[str, Any] = {}
    if folders:
        pooled, per, ms = evaluate_folders(folders, predict)
        print(format_scores(pooled, f"{args.folder}: {len(ms)} frames in {len(folders)} folder(s)"))
        if args.pred is None:
            print(f"\npredict(): median {np.median(ms):.2f} ms per frame ({args.threads} threads)")
        out = {
            "pooled": pooled.as_dict(),
            "per_folder": {k: v.as_dict() for k, v in per.items()},
            "predict_ms_median": float(np.median(ms)),
        }
    if args.real is not None:
        real = evaluate_real(args.real, predict, args.split)
        if folders:
            print()
        print(format_scores(real["scores"], f"{args.real}: real photographs"))
        print()
        print(format_real(real, str(args.real)))
        out["real"] = real_as_dict(real)
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0
