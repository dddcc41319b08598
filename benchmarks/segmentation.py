"""Segmentation on held-out worlds: per-class pixel accuracy (Table 3) and IoU, and speed.

Renders labelled 640x480 views of the shipped viaduct_6, skewed_6, lowtexture_6 and cluttered_6
with texture seeds and view seeds that training never used (the shipped model is trained on
generated ``random-*`` worlds only), scores the shipped ONNX model per world and pooled (ground
robot views and views from above the deck, where the rails are, separately too), and times
``Segmenter.predict`` on 640x480 frames with 2 onnxruntime threads (resize included).

With ``--real DIR`` (real labelled photographs in the SBCIV layout, ``perception.segmentation.
realdata``) every model is also scored on the photographs' validation split at 640x480: column
IoU / recall / precision and bridge-vs-background IoU, beside the simulator's figures.
``--results DIR`` writes ``segmentation.json`` and ``segmentation.md`` there (``docs/results``)
with the command, the commit and the machine, and which of issue 25's targets each model meets.

Timing: every model is timed in the same run, interleaved in blocks of frames (model A, B, A,
B, ...), so that a load change on the shared machine falls on all of them alike; the process CPU
time per frame is reported beside the wall clock, and each model's CPU time as a ratio to the
first model's.

    .venv/bin/python -m benchmarks.segmentation [--frames 60] [--out out/bench/segmentation]
        [--model M.onnx] [--compare OTHER.onnx ...]   # several models on the same views
        [--real DIR] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from core.labels import LABEL_NAMES
from executive.commands.seg import (
    evaluate_real,
    format_real,
    labelled_images,
    read_pair,
    real_as_dict,
    render_dataset,
    resolve_worlds,
)
from executive.io.provenance import provenance, write_result
from executive.io.tum import read_trajectory
from perception.segmentation import Segmenter
from perception.segmentation.metrics import (
    SegScores,
    confusion_matrix,
    format_scores,
    scores_from_confusion,
)

ROOT = Path(__file__).resolve().parent.parent

WORLDS = ("viaduct_6", "skewed_6", "lowtexture_6", "cluttered_6")
TEXTURE_SEED_OFFSET = 500
"""Shipped seeds 0/1 become 500/501: textures never seen in training (random worlds use 10000+)."""
VIEW_SEED = 7
PAPER = {
    "column": 90.19,
    "beam": 92.33,
    "slab": 74.78,
    "nonbridge": 81.50,
    "nonstructural": 83.27,
    "rail": 0.11,
    "sleeper": 0.00,
}


def heldout_set(out: Path, frames_per_world: int) -> Path:
    """Render (once) the held-out views; re-used while the parameters match."""
    data = out / "heldout"
    manifest = data / "dataset.json"
    want = {"frames": frames_per_world * len(WORLDS), "seed": VIEW_SEED}
    if manifest.is_file():
        have = json.loads(manifest.read_text())
        if all(have.get(k) == v for k, v in want.items()):
            return data
    worlds = resolve_worlds(list(WORLDS), 0, VIEW_SEED, data)
    m = render_dataset(
        worlds,
        data,
        frames=frames_per_world * len(WORLDS),
        seed=VIEW_SEED,
        elevated_fraction=0.2,
        photometric=False,
        texture_seed_offset=TEXTURE_SEED_OFFSET,
    )
    manifest.write_text(json.dumps(m, indent=2) + "\n")
    return data


def score_folder(seg: Segmenter, folder: Path, above_z_m: float) -> dict[str, np.ndarray]:
    """Confusion matrices of one folder: all views, ground views, views from above the deck."""
    _, poses = read_trajectory(folder / "groundtruth.txt")
    cms = {k: np.zeros((9, 9), np.int64) for k in ("all", "ground", "above")}
    for (rgb_path, label_path), T in zip(labelled_images(folder), poses):
        rgb, gt = read_pair(rgb_path, label_path)
        cm = confusion_matrix(gt, seg.predict(rgb))
        cms["all"] += cm
        cms["above" if T[2, 3] > above_z_m else "ground"] += cm
    return cms


def time_predict(seg: Segmenter, rgb: np.ndarray, n: int) -> dict[str, float]:
    """Wall-clock median and percentiles of predict() on a 640x480 frame after a warm-up, the
    process CPU time per frame (all threads together; independent of other processes' load), and
    the machine's 1-minute load average while it ran (the machine is shared)."""
    return time_interleaved([seg], rgb, n)[0]


def time_interleaved(
    segs: list[Segmenter], rgb: np.ndarray, n: int, block: int = 10
) -> list[dict[str, float]]:
    """``time_predict`` of several segmenters at the same moments: each runs ``block`` frames in
    turn until each has run ``n``, so the machine's load falls on all of them alike."""
    for seg in segs:
        for _ in range(10):
            seg.predict(rgb)
    ms: list[list[float]] = [[] for _ in segs]
    cpu_ms: list[list[float]] = [[] for _ in segs]
    loads = []
    while len(ms[0]) < n:
        for i, seg in enumerate(segs):
            for _ in range(min(block, n - len(ms[i]))):
                c0, t0 = time.process_time(), time.perf_counter()
                seg.predict(rgb)
                ms[i].append(1000 * (time.perf_counter() - t0))
                cpu_ms[i].append(1000 * (time.process_time() - c0))
        loads.append(os.getloadavg()[0])
    return [
        {
            "median_ms": float(np.median(m)),
            "p10_ms": float(np.percentile(m, 10)),
            "p90_ms": float(np.percentile(m, 90)),
            "min_ms": float(np.min(m)),
            "cpu_ms_median": float(np.median(c)),
            "load_avg_1min": float(np.mean(loads)),
            "n": n,
        }
        for m, c in zip(ms, cpu_ms)
    ]


def pct(x: float) -> str:
    return "–" if x is None or np.isnan(x) else f"{100 * x:.2f}"


def markdown(
    pooled: SegScores, per: dict[str, SegScores], ground: SegScores, above: SegScores
) -> str:
    cols = ["pooled", "ground views", "above deck", *per]
    lines = [
        "| class | paper (Table 3) | " + " | ".join(cols) + " |",
        "|---|---|" + "---|" * len(cols),
    ]
    table = [pooled, ground, above, *per.values()]
    for i, name in enumerate(LABEL_NAMES):
        if name in ("unlabeled",):
            continue
        paper = PAPER.get(name)
        cells = [f"{pct(s.pixel_accuracy[i])} / {pct(s.iou[i])}" for s in table]
        lines.append(
            f"| {name} | {'–' if paper is None else f'{paper:.2f}'} | " + " | ".join(cells) + " |"
        )
    lines.append("| mIoU | – | " + " | ".join(pct(s.miou) for s in table) + " |")
    return "\n".join(lines)


REAL_TARGETS = {"column_iou": 0.60, "bridge_iou": 0.80}
"""Issue 25's real-photo targets on the validation split."""


def evaluate_model(model: Path | None, data: Path, threads: int, real: Path | None = None) -> dict:
    """Scores of one model on the held-out views (pooled, ground, above deck, per world) and on
    the real photographs' validation split when ``real`` is given (timing: ``add_timing``)."""
    seg = Segmenter(model, threads=threads)
    real_result = None
    if real is not None:
        real_result = evaluate_real(real, lambda rgb, _path: seg.predict(rgb), "val")
    worlds = {w.name: w for w in resolve_worlds(list(WORLDS), 0, 0, data)}
    per, totals = {}, {k: np.zeros((9, 9), np.int64) for k in ("all", "ground", "above")}
    for name in WORLDS:
        world = next(w for w in worlds.values() if w.name.replace("-", "_") == name)
        cms = score_folder(seg, data / name, world.deck.soffit + world.deck.thickness)
        per[name] = scores_from_confusion(cms["all"])
        for k in totals:
            totals[k] += cms[k]
    return {
        "seg": seg,
        "pooled": scores_from_confusion(totals["all"]),
        "ground": scores_from_confusion(totals["ground"]),
        "above": scores_from_confusion(totals["above"]),
        "per": per,
        "real": real_result,
    }


def add_timing(results: list[dict], data: Path, threads: int, n: int) -> None:
    """``timing`` (``threads`` onnxruntime threads) and ``timing_1`` (1 thread) of every model,
    interleaved (``time_interleaved``) on the first held-out 640x480 view."""
    rgb, _ = read_pair(*labelled_images(data / WORLDS[0])[0])
    segs = [r["seg"] for r in results]
    for r, t in zip(results, time_interleaved(segs, rgb, n)):
        r["timing"] = t
    ones = [Segmenter(s.path, threads=1) for s in segs]
    for r, t in zip(results, time_interleaved(ones, rgb, n)):
        r["timing_1"] = t


def targets(r: dict) -> dict[str, bool | None]:
    """Issue 25's segmentation targets for one model (None: not measured)."""
    real = r["real"]
    return {
        "real column IoU >= 60 %": None
        if real is None
        else bool(real["column"]["iou"] >= REAL_TARGETS["column_iou"]),
        "real bridge-vs-background IoU >= 80 %": None
        if real is None
        else bool(real["bridge"]["iou"] >= REAL_TARGETS["bridge_iou"]),
        "simulator column accuracy >= 97 %": bool(r["pooled"].pixel_accuracy[4] >= 0.97),
        # the "on 2 cores": the frame's latency with both cores (wall, 2 threads); the
        # CPU time it spends across them stands beside it in the tables
        "<= 15 ms per frame on 2 cores (wall median, 2 threads)": bool(
            r["timing"]["median_ms"] <= 15.0
        ),
    }


def report(r: dict, threads: int) -> None:
    """Print one model's tables and timing."""
    pooled, timing, timing_1, seg = r["pooled"], r["timing"], r["timing_1"], r["seg"]
    print(format_scores(pooled, f"held-out worlds {', '.join(WORLDS)}: pooled ({seg.path.name})"))
    print()
    print("pixel accuracy / IoU (%) per class:")
    print(markdown(pooled, r["per"], r["ground"], r["above"]))
    print(
        f"\nSegmenter.predict 640x480 -> {seg.input_width}x{seg.input_height} net -> 640x480 labels, "
        f"{threads} threads: median {timing['median_ms']:.2f} ms "
        f"(p10 {timing['p10_ms']:.2f}, p90 {timing['p90_ms']:.2f}, min {timing['min_ms']:.2f}; "
        f"CPU {timing['cpu_ms_median']:.2f} ms/frame; load average {timing['load_avg_1min']:.1f} "
        "on 2 cores; paper 523.6 ms on a Jetson TX2)"
    )
    print(
        f"1 thread: median {timing_1['median_ms']:.2f} ms (min {timing_1['min_ms']:.2f}, "
        f"CPU {timing_1['cpu_ms_median']:.2f} ms/frame)"
    )
    if r["real"] is not None:
        print(format_real(r["real"], f"real photographs ({seg.path.name})"))
        ok_real = (
            r["real"]["column"]["iou"] >= REAL_TARGETS["column_iou"]
            and r["real"]["bridge"]["iou"] >= REAL_TARGETS["bridge_iou"]
        )
        print(
            "real targets (column IoU >= 60 %, bridge-vs-background IoU >= 80 %): "
            f"{'met' if ok_real else 'NOT met'}"
        )
    ok = (
        pooled.pixel_accuracy[4] >= 0.97
        and pooled.iou[4] >= 0.90
        and pooled.pixel_accuracy[6] > 0.5
        and pooled.pixel_accuracy[7] > 0.5
        and timing["median_ms"] <= 15.0
    )
    print(
        f"targets (column acc >= 97 %, IoU >= 90 %, rail/sleeper > 50 %, <= 15 ms): "
        f"{'met' if ok else 'NOT met'}"
    )


def comparison(results: list[dict]) -> str:
    """Pooled accuracy / IoU per class, mIoU and 1-thread median ms, one column per model."""
    names = [r["seg"].path.name for r in results]
    lines = ["| class | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for i, name in enumerate(LABEL_NAMES):
        if name == "unlabeled":
            continue
        cells = [
            f"{pct(r['pooled'].pixel_accuracy[i])} / {pct(r['pooled'].iou[i])}" for r in results
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("| mIoU | " + " | ".join(pct(r["pooled"].miou) for r in results) + " |")
    if all(r["real"] is not None for r in results):
        for key, label in (("column", "real column"), ("bridge", "real bridge-vs-background")):
            for m in ("iou", "recall", "precision"):
                cells = [pct(r["real"][key][m]) for r in results]
                lines.append(f"| {label} {m} | " + " | ".join(cells) + " |")
    lines.append(
        "| ms/frame (2 threads, median) | "
        + " | ".join(f"{r['timing']['median_ms']:.2f}" for r in results)
        + " |"
    )
    lines.append(
        "| ms/frame (1 thread, median) | "
        + " | ".join(f"{r['timing_1']['median_ms']:.2f}" for r in results)
        + " |"
    )
    for key, label in (("timing", "2 threads"), ("timing_1", "1 thread")):
        lines.append(
            f"| ms/frame ({label}, min) | "
            + " | ".join(f"{r[key]['min_ms']:.2f}" for r in results)
            + " |"
        )
        base = results[0][key]["cpu_ms_median"]
        lines.append(
            f"| CPU ms/frame ({label}, median; ratio to the first) | "
            + " | ".join(
                f"{r[key]['cpu_ms_median']:.2f} ({r[key]['cpu_ms_median'] / base:.2f})"
                for r in results
            )
            + " |"
        )
    for goal in targets(results[0]):
        cells = []
        for r in results:
            met = targets(r)[goal]
            cells.append("–" if met is None else ("met" if met else "**not met**"))
        lines.append(f"| target: {goal} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def as_json(r: dict, threads: int) -> dict:
    return {
        "model": str(r["seg"].path),
        "pooled": r["pooled"].as_dict(),
        "ground_views": r["ground"].as_dict(),
        "above_deck_views": r["above"].as_dict(),
        "per_world": {k: v.as_dict() for k, v in r["per"].items()},
        "timing": r["timing"],
        "timing_1_thread": r["timing_1"],
        "threads": threads,
        "real": None if r["real"] is None else real_as_dict(r["real"]),
    }


def machine() -> dict:
    """What ran the benchmark (the machine is shared: the load average is part of it)."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "python": platform.python_version(),
    }


def results_markdown(result: dict, results: list[dict]) -> str:
    """The body of docs/results/segmentation.md: what ran, then one column per model (the first
    is ``--model``), real photographs beside the simulator's held-out views."""
    m = result["machine"]
    real = result.get("real_folder")
    t = results[0]["timing"]
    lines = [
        f"{result['wall_s']:.0f} s; {m['cpus']} CPUs, load average {m['load_avg_1min']} at the "
        f"end and {t['load_avg_1min']:.1f} while timing (the machine is shared: wall-clock "
        "milliseconds depend on the other users; CPU time per frame much less).",
        "",
        f"- simulator: held-out worlds {', '.join(result['worlds'])}, "
        f"{result['frames_per_world']} clean 640x480 views each, texture seed offset "
        f"{result['texture_seed_offset']} (pooled accuracy / IoU %);",
        (
            f"- real: the validation split of `{real}` (the data set's own `val` rows), "
            "resized to 640x480; column = SBCIV pier, bridge = slab, beam, column, nonstructural, "
            "rail, sleeper against nonbridge."
            if real
            else "- real: not scored (no --real)."
        ),
        "- timing: `Segmenter.predict`, 640x480 in, labels out (resize included), "
        f"{t['n']} frames per model, the models interleaved in blocks of 10 frames.",
        "",
        comparison(results),
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="views per world")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "segmentation")
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument(
        "--compare",
        type=Path,
        nargs="+",
        default=[],
        help="also score these models on the same views, and print a side-by-side table",
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--timing-frames", type=int, default=200)
    ap.add_argument(
        "--real", type=Path, default=None, help="real labelled photographs (SBCIV layout)"
    )
    ap.add_argument(
        "--results",
        type=Path,
        default=None,
        help="also write segmentation.json and segmentation.md here (docs/results)",
    )
    args = ap.parse_args(argv)

    t0 = time.monotonic()
    data = heldout_set(args.out, args.frames)
    results = [
        evaluate_model(model, data, args.threads, args.real)
        for model in [args.model, *args.compare]
    ]
    add_timing(results, data, args.threads, args.timing_frames)
    for r in results:
        report(r, args.threads)
        print()
    if args.compare:
        print("pooled pixel accuracy / IoU (%), same views, same run:")
        print(comparison(results))
    result = {
        "worlds": list(WORLDS),
        "frames_per_world": args.frames,
        "texture_seed_offset": TEXTURE_SEED_OFFSET,
        **as_json(results[0], args.threads),
        "compare": [as_json(r, args.threads) for r in results[1:]],
        "targets": [targets(r) for r in results],
        "wall_s": round(time.monotonic() - t0, 1),
        "provenance": provenance(None if argv is None else ["benchmarks/segmentation.py", *argv]),
        "machine": machine(),
        "real_folder": None if args.real is None else args.real.name,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "segmentation.json").write_text(json.dumps(result, indent=2) + "\n")
    if args.results is not None:
        write_result(
            "segmentation",
            result,
            "Segmentation: real photographs beside the simulator",
            results_markdown(result, results),
            args.results,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
