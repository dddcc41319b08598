"""The sim-to-real table: each perception figure on real data beside the same figure in the
simulator, so the gap is visible. It reads the results the perception benchmarks wrote
(``docs/results/slam_real.json`` from ``benchmarks/slam_real.py``, ``segmentation.json`` from
``benchmarks/segmentation.py --real``) and writes ``docs/results/sim_to_real.{json,md}``.

    python -m benchmarks.sim_to_real
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from executive.io.provenance import RESULTS, provenance, write_result


def _row(rows: list[dict[str, Any]], prefix: str) -> dict[str, Any] | None:
    return next((r for r in rows if str(r.get("name", "")).startswith(prefix)), None)


def table(slam: dict[str, Any], seg: dict[str, Any]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    real_rows, sim_rows = slam["real"]["rows"], slam["sim"]["rows"]
    ours_real = _row(real_rows, "ours (kinect_v1)") or _row(real_rows, "ours")
    ours_sim = _row(sim_rows, "ours")
    o3d_real, o3d_sim = _row(real_rows, "Open3D"), _row(sim_rows, "Open3D")
    if ours_real and ours_sim:
        out.append(
            {
                "figure": "SLAM ATE RMSE (cm)",
                "real": round(100 * ours_real["ate_rmse_m"], 2),
                "sim": round(100 * ours_sim["ate_rmse_m"], 2),
                "real_data": slam["real"]["folder"],
                "sim_data": slam["sim"]["folder"],
            }
        )
        out.append(
            {
                "figure": "SLAM frames tracked",
                "real": f"{ours_real['tracked']}/{ours_real['frames']}",
                "sim": f"{ours_sim['tracked']}/{ours_sim['frames']}",
                "real_data": slam["real"]["folder"],
                "sim_data": slam["sim"]["folder"],
            }
        )
    if o3d_real and o3d_sim and ours_real and ours_sim:
        out.append(
            {
                "figure": "SLAM ATE / Open3D odometry ATE",
                "real": round(ours_real["ate_rmse_m"] / o3d_real["ate_rmse_m"], 3),
                "sim": round(ours_sim["ate_rmse_m"] / o3d_sim["ate_rmse_m"], 3),
                "real_data": slam["real"]["folder"],
                "sim_data": slam["sim"]["folder"],
            }
        )
    real = seg.get("real") or {}
    pooled = seg["pooled"]
    if real:
        worlds = ", ".join(seg.get("worlds", []))
        out.append(
            {
                "figure": "segmentation column IoU (%)",
                "real": round(100 * real["column"]["iou"], 2),
                "sim": round(100 * pooled["iou"]["column"], 2),
                "real_data": f"{seg.get('real_folder', 'real photos')} ({real.get('split', 'val')})",
                "sim_data": f"held-out worlds {worlds}",
            }
        )
        out.append(
            {
                "figure": "segmentation column recall (%)",
                "real": round(100 * real["column"]["recall"], 2),
                "sim": round(100 * pooled["pixel_accuracy"]["column"], 2),
                "real_data": f"{seg.get('real_folder', 'real photos')} ({real.get('split', 'val')})",
                "sim_data": f"held-out worlds {worlds} (pixel accuracy = recall)",
            }
        )
    return out


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| figure | real data | simulator | real data set | simulated data |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['figure']} | {r['real']} | {r['sim']} | {r['real_data']} | {r['sim_data']} |"
        )
    lines += [
        "",
        "Real: TUM fr1/rpy (hand-held Kinect v1, motion-capture ground truth) and the SBCIV "
        "inspection photographs' validation split; simulator: a 10 s recording of viaduct_6 at "
        "320x240 and the segmentation benchmark's held-out worlds. The SLAM's simulator row "
        "comes from the recording ``benchmarks.slam_real --record-sim`` made; whether it had "
        "the realistic sensor (``sim/sensor.py``: lens distortion, motion blur, rolling "
        "shutter, a RealSense depth model; on by default) is in slam_real.json's provenance. "
        "Re-record it to see how much of the gap the sensor model accounts for.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    try:
        slam = json.loads((args.results / "slam_real.json").read_text(encoding="utf-8"))
        seg = json.loads((args.results / "segmentation.json").read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        print(f"sim_to_real: {exc.filename}: missing; run the perception benchmarks first")
        return 2
    rows = table(slam, seg)
    body = markdown(rows)
    print(body)
    write_result(
        "sim_to_real", {"provenance": provenance(), "rows": rows}, "Sim to real", body, args.results
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
