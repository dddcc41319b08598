"""Column boxes of finished missions against the world file: the map.json a mission leaves.

    .venv/bin/python -m benchmarks.mission_maps out/eval_v6_s14/runs/viaduct_6/attempt-*

For each run folder (``summary.json`` with ``map_to_world`` and ``true_columns``, and ``map.json``)
the map's boxes are taken to the world frame through ``map_to_world`` (the true start pose, so the
SLAM's drift counts) and scored by ``benchmarks/column_mapping.py``'s ``evaluate`` (one-to-one pairing by
centre distance under ``--match-m``): columns found, false boxes, median and largest centre error,
median size error, median yaw error modulo 90 degrees — the issue's figures. A second block scores
the same boxes after the 2-D rigid transform (rotation + translation, no scale) that best lays the
paired centres onto the true ones: what is left there is the map's own shape (box sizes, relative
placement), what the alignment removed is the drift of the map frame as a whole. Six columns fix
three parameters, so the aligned figure flatters a little; it is a diagnosis, not the target.

A third block, where the run folder has ``slam_trajectory.txt`` and ``groundtruth.txt`` (camera
poses in the map frame, TUM format), is the drift that made the error: final and largest camera
position error (no alignment), final and largest yaw error, the along-track scale (median over
1 s windows while moving of the SLAM's displacement projected on the true one, over its length),
the turn scale error (least-squares slope of the SLAM's yaw-increment error on the true increment
over 0.5 s windows turning faster than 4 deg/s: what a biased odometry would leave) and, from
``summary.json``, the loop-closure counts.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from benchmarks import column_mapping as bm
from executive.io.summary import MissionSummary
from executive.io.tum import read_trajectory
from mapping.boxes import Box
from mapping.synthetic import TrueColumn
from perception.slam.metrics import associate, camera_heading, heading_error_deg

ROOT = Path(__file__).resolve().parents[1]


def load_run(folder: Path) -> tuple[list[Box], list[TrueColumn]]:
    """The map's boxes in the world frame and the true columns of one finished mission."""
    summary = MissionSummary.read(folder / "summary.json")
    columns = json.loads((folder / "map.json").read_text())["columns"]
    if summary.map_to_world is None or summary.true_columns is None:
        raise ValueError(f"{folder}: not a simulated run (no map_to_world / true_columns)")
    x0, y0, yaw0 = (float(v) for v in summary.map_to_world)
    start = (x0, y0, yaw0)
    boxes = [
        bm.to_world(
            Box(
                np.array(c["center"], float),
                np.array(c["size"], float),
                float(c["yaw"]),
                0.0,
                float(c["height"]),
                int(c["n_points"]),
            ),
            start,
        )
        for c in columns
    ]
    truth = [
        TrueColumn(t["x"], t["y"], t["width"], t["depth"], t["yaw_rad"])
        for t in summary.true_columns
    ]
    return boxes, truth


def drift(folder: Path, window_s: float = 1.0) -> dict | None:
    """Camera drift of a run: SLAM trajectory against the ground truth, both in the map frame."""
    est_path, gt_path = folder / "slam_trajectory.txt", folder / "groundtruth.txt"
    if not (est_path.is_file() and gt_path.is_file()):
        return None
    te, pe = read_trajectory(est_path)
    tg, pg = read_trajectory(gt_path)
    ie, ig = associate(te, tg)
    if len(ie) < 2:
        return None
    t, pe, pg = te[ie], pe[ie], pg[ig]
    pos = np.linalg.norm(pe[:, :2, 3] - pg[:, :2, 3], axis=1)
    yaw_e, yaw_g = camera_heading(pe), camera_heading(pg)
    dyaw = heading_error_deg(pe, pg)
    k = max(1, int(round(window_s / max(float(np.median(np.diff(t))), 1e-6))))
    de = pe[k:, :2, 3] - pe[:-k, :2, 3]
    dg = pg[k:, :2, 3] - pg[:-k, :2, 3]
    length = np.linalg.norm(dg, axis=1)
    moving = length > 0.05
    scale = np.sum(de * dg, axis=1)[moving] / length[moving] ** 2
    h = max(1, k // 2)
    turn_g = np.diff(np.unwrap(yaw_g)[::h])
    turn_err = np.diff(np.unwrap(yaw_e)[::h]) - turn_g
    turning = np.abs(turn_g) > np.radians(2.0)
    slam = MissionSummary.read(folder / "summary.json").slam or {}
    return {
        "duration_s": float(t[-1] - t[0]),
        "path_m": float(np.sum(np.linalg.norm(np.diff(pg[:, :2, 3], axis=0), axis=1))),
        "pos_final_cm": 100 * float(pos[-1]),
        "pos_max_cm": 100 * float(pos.max()),
        "yaw_final_deg": float(dyaw[-1]),
        "yaw_max_deg": float(np.abs(dyaw).max()),
        "scale_along": float(np.median(scale)) if scale.size else float("nan"),
        "turn_scale_error": float(
            np.sum(turn_err[turning] * turn_g[turning]) / np.sum(turn_g[turning] ** 2)
        )
        if turning.any()
        else float("nan"),
        "turned_deg": float(np.degrees(np.abs(turn_g[turning]).sum())),
        "loops": {
            k: slam.get(k) for k in ("loop_tries", "loop_matches", "loop_consistent", "loops")
        },
    }


def score_run(folder: Path, match_m: float) -> dict:
    boxes, truth = load_run(folder)
    raw = bm.evaluate(boxes, truth, match_m).row()
    aligned = bm.evaluate(bm.rigid_align(boxes, truth, match_m), truth, match_m).row()
    return {"run": str(folder), "raw": raw, "aligned": aligned, "drift": drift(folder)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="mission output folders")
    ap.add_argument("--match-m", type=float, default=1.5, help="pairing distance (default 1.5 m)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args(argv)
    for folder in args.runs:
        for name in ("summary.json", "map.json"):
            if not (folder / name).is_file():
                print(f"{folder}: no {name} (not a finished mission folder)", file=sys.stderr)
                return 2
    rows = [score_run(f, args.match_m) for f in args.runs]
    for key, title in (
        ("raw", "through the true start pose"),
        ("aligned", "after rigid alignment"),
    ):
        print(f"\n{title}\n")
        print(
            "| run | found | false | centre median / max (cm) | size median (%) | yaw median (°) |"
        )
        print("|---|---|---|---|---|---|")
        for r in rows:
            e = r[key]
            print(
                f"| {r['run']} | {e['found']} | {e['false']} | {e['center_median_cm']:.1f} / "
                f"{e['center_max_cm']:.1f} | {e['size_median_pct']:.1f} | {e['yaw_median_deg']:.2f} |"
            )
        med = {
            k: float(np.median([r[key][k] for r in rows]))
            for k in ("center_median_cm", "size_median_pct", "yaw_median_deg")
        }
        print(
            f"\nmedian over {len(rows)} runs: centre {med['center_median_cm']:.1f} cm, "
            f"size {med['size_median_pct']:.1f} %, yaw {med['yaw_median_deg']:.2f}°"
        )
    drifts = [r for r in rows if r["drift"] is not None]
    if drifts:
        print("\ncamera drift (SLAM against ground truth, map frame, no alignment)\n")
        print(
            "| run | time / path | position final / max (cm) | yaw final / max (°) | scale along "
            "| turn scale error (turned) | loop tries / matches / consistent / applied |"
        )
        print("|---|---|---|---|---|---|---|")
        for r in drifts:
            d = r["drift"]
            print(
                f"| {r['run']} | {d['duration_s']:.0f} s / {d['path_m']:.0f} m | "
                f"{d['pos_final_cm']:.1f} / {d['pos_max_cm']:.1f} | {d['yaw_final_deg']:+.2f} / "
                f"{d['yaw_max_deg']:.2f} | {d['scale_along']:.4f} | "
                f"{100 * d['turn_scale_error']:+.2f} % ({d['turned_deg']:.0f}°) | "
                + " / ".join(str(v) for v in d["loops"].values())
                + " |"
            )
    if args.json:
        tmp = args.json.with_name(f".{args.json.name}.tmp")
        tmp.write_text(json.dumps(rows, indent=1))
        tmp.replace(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
