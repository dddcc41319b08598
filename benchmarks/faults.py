"""Missions under injected faults: each fault x 3 seeds on viaduct_2 (issue 11, "Faults").

For every (fault, seed) the full mission runs in the simulator with ``sim.faults.FaultyRobot``
around ``SimRobot``; the table reports the share of missions completed, collisions, images lost
(a ``captures.jsonl`` record without a readable file) or corrupt (unreadable, not a colour
image, or a leftover ``.NAME.tmp<pid>`` file of the store under ``images/``), the longest stall
(the longest stretch of robot time during which the robot's true pose moved < 5 cm and turned
< 0.1 rad; capture stops included) and faces captured. A temporary file left anywhere in a run
folder (``tmp_left`` in the JSON rows) fails the run too.

    .venv/bin/python -m benchmarks.faults                         # all faults, seeds 0 1 2
    .venv/bin/python -m benchmarks.faults --faults drop kidnap --seeds 0 --json out/f.json
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

FAULTS: dict[str, str] = {
    "none": "",
    "drop": "drop=0.2",
    "blackout": "blackout=20:3",
    "depth_noise": "noise=0.005",
    "depth_holes": "holes=0.1",
    "blur": "blur=9",
    "slip": "slip=0.1",
    "drift": "drift=0.02",
    "kidnap": "kidnap=40:0.5",
    "walker": "walker=1",
    "low_texture": "low_texture=1",
}
"""Fault name → spec (``sim.faults``); ``none`` is the baseline."""

STILL_M = 0.05
STILL_RAD = 0.1


def image_check(out_dir: Path) -> tuple[int, int, int]:
    """(records, lost, corrupt) of a mission's ``captures.jsonl`` and ``images/``; a leftover
    temporary file of the store's atomic writes under ``images/`` counts as corrupt."""
    import cv2

    records, lost, corrupt = 0, 0, 0
    log = out_dir / "captures.jsonl"
    lines = log.read_text().splitlines() if log.is_file() else []
    for line in lines:
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            corrupt += 1  # a half-written log line
            continue
        records += 1
        path = out_dir / rec["image"]
        if not path.is_file():
            lost += 1
            continue
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None or img.ndim != 3 or img.size == 0:
            corrupt += 1
    corrupt += leftover_tmp(out_dir / "images")
    return records, lost, corrupt


def leftover_tmp(folder: Path) -> int:
    """Temporary files of the run folder's atomic writers (``.NAME.tmp<pid>``, the pattern
    ``executive.io.atomic.TMP_RE``) anywhere under ``folder``: each is a write a crash cut short."""
    from executive.io.atomic import TMP_RE

    if not folder.is_dir():
        return 0
    return sum(1 for p in folder.rglob(".*") if p.is_file() and TMP_RE.match(p.name))


def longest_stall(ticks: Path) -> float:
    """Longest robot-time stretch with the true pose within ``STILL_M`` / ``STILL_RAD``.

    Lines that are not tick records are skipped: a torn line (a kill mid-write), and the segment
    marker of a resumed run, where the robot clock restarts and so does the stretch."""
    if not ticks.is_file():
        return math.nan
    best = 0.0
    anchor: tuple[float, list[float]] | None = None
    last_t = 0.0
    for line in ticks.read_text(errors="replace").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if not isinstance(rec, dict):
            continue
        if "segment" in rec:
            if anchor is not None:
                best = max(best, last_t - anchor[0])
            anchor = None
            continue
        pose, t = rec.get("pose_world"), rec.get("t")
        if not (isinstance(pose, list) and len(pose) == 3 and isinstance(t, (int, float))):
            continue
        t = float(t)
        last_t = t
        if anchor is None:
            anchor = (t, pose)
            continue
        t0, p0 = anchor
        turned = abs(math.remainder(pose[2] - p0[2], 2 * math.pi))
        if math.hypot(pose[0] - p0[0], pose[1] - p0[1]) > STILL_M or turned > STILL_RAD:
            best = max(best, t - t0)
            anchor = (t, pose)
    if anchor is not None:
        best = max(best, last_t - anchor[0])
    return best


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """One mission under one fault (runs in a worker process)."""
    from executive.config import MissionConfig, build
    from executive.io.summary import MissionSummary, Outcome
    from executive.mission.runner import run_mission
    from sim.faults import make_sim_robot

    made: list[Any] = []

    def factory(cfg: MissionConfig) -> tuple[Any, Any]:
        robot, world = make_sim_robot(
            cfg.world, job["spec"], cfg.seed, cfg.robot.width, cfg.robot.height
        )
        made.append(robot)
        return robot, world

    out = Path(job["out"])
    cfg = build(
        {
            "world": job["world"],
            "seed": job["seed"],
            "out": out,
            "robot.width": job["width"],
            "robot.height": job["height"],
            "segmentation.kind": job["segmenter"],
            "max_sim_time_s": job["max_sim_time_s"],
            "progress": False,
            "threads": 1,  # one mission per worker process and core
        }
    )
    wall0 = time.monotonic()
    try:
        summary = run_mission(cfg, stream=io.StringIO(), robot_factory=factory)
        error = None
    except Exception as exc:  # a crash is a result too: the mission did not complete
        error = f"{type(exc).__name__}: {exc}"
        written = out / "summary.json"  # the runner flushes its outputs before re-raising
        summary = MissionSummary.read(written) if written.is_file() else MissionSummary()
        summary.outcome = Outcome.ERROR
    records, lost, corrupt = image_check(out)
    stats = made[0].stats() if made and hasattr(made[0], "stats") else {}
    return {
        "fault": job["fault"],
        "spec": job["spec"],
        "seed": job["seed"],
        "outcome": summary.outcome.value if summary.outcome is not None else None,
        "error": error or summary.message,
        "collisions": summary.collisions,
        "faces_captured": summary.faces_captured,
        "columns_mapped": summary.columns_mapped,
        "images": records,
        "images_lost": lost,
        "images_corrupt": corrupt,
        "tmp_left": leftover_tmp(out),
        "longest_stall_s": round(longest_stall(out / "ticks.jsonl"), 1),
        "sim_time_s": summary.sim_time_s,
        "wall_s": round(time.monotonic() - wall0, 1),
        "injected": stats,
    }


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown table, one line per fault, summed or worst over seeds."""
    lines = [
        "| fault | spec | completed | collisions | images (lost / corrupt) | longest stall (s) | faces |",
        "|---|---|---|---|---|---|---|",
    ]
    order = list(dict.fromkeys(r["fault"] for r in rows))
    for name in order:
        rs = [r for r in rows if r["fault"] == name]
        done = sum(r["outcome"] == "completed" for r in rs)
        faces = "/".join(str(r["faces_captured"]) for r in rs)
        lines.append(
            f"| {name} | `{rs[0]['spec'] or '-'}` | {done}/{len(rs)} | "
            f"{sum(int(r['collisions'] or 0) for r in rs)} | "
            f"{sum(r['images'] for r in rs)} ({sum(r['images_lost'] for r in rs)} / "
            f"{sum(r['images_corrupt'] for r in rs)}) | "
            f"{max(r['longest_stall_s'] for r in rs):.1f} | {faces} |"
        )
    faulty = [r for r in rows if r["fault"] != "none"]
    if faulty:
        share = sum(r["outcome"] == "completed" for r in faulty) / len(faulty)
        lines.append(f"\nWith faults: {100 * share:.0f} % of {len(faulty)} missions completed.")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--faults", nargs="*", default=list(FAULTS), choices=list(FAULTS))
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    ap.add_argument("--world", default="viaduct_2")
    ap.add_argument("--resolution", default="320x240", metavar="WxH")
    ap.add_argument("--segmenter", choices=("model", "oracle"), default=None,
                    help="default: the shipped model if present, else oracle")  # fmt: skip
    ap.add_argument("--max-sim-time", type=float, default=600.0, metavar="S")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/bench_faults"))
    ap.add_argument("--json", type=Path, default=None, help="write all rows here")
    args = ap.parse_args()
    w, h = (int(v) for v in args.resolution.lower().split("x"))
    segmenter = args.segmenter
    if segmenter is None:
        model = Path(__file__).resolve().parents[1] / "perception/models/tokaido_seg.onnx"
        segmenter = "model" if model.is_file() else "oracle"
    jobs = [
        {
            "fault": name,
            "spec": FAULTS[name],
            "seed": seed,
            "world": args.world,
            "width": w,
            "height": h,
            "segmenter": segmenter,
            "max_sim_time_s": args.max_sim_time,
            "out": str(args.out / name / f"seed{seed}"),
        }
        for name in args.faults
        for seed in args.seeds
    ]
    print(f"{len(jobs)} missions on {args.world} at {w}x{h}, segmenter {segmenter}, "
          f"{args.workers} workers", flush=True)  # fmt: skip
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        for row in pool.map(run_one, jobs):
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "injected"}), flush=True)
    print(table(rows))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"segmenter": segmenter, "rows": rows}, indent=1))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs", file=sys.stderr)
    bad = any(
        r["collisions"] or r["images_lost"] or r["images_corrupt"] or r["tmp_left"] for r in rows
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
