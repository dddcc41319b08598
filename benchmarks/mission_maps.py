"""Column boxes of finished missions against the world file: the map.json a mission leaves.

    .venv/bin/python benchmarks/mission_maps.py out/eval_v6_s14/runs/viaduct_6/attempt-*

For each run folder (``summary.json`` with ``map_to_world`` and ``true_columns``, and ``map.json``)
every true column is paired with the nearest map box (centre taken to the world frame through
``map_to_world``, i.e. the true start pose: drift counts); prints per run the map's column count,
the median and largest centre error, the median size error (sorted extents, relative) and the
median yaw error modulo 90 degrees, and the medians over the runs.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np


def score_run(folder: Path) -> dict:
    summary = json.loads((folder / "summary.json").read_text())
    boxes = json.loads((folder / "map.json").read_text())["columns"]
    tx, ty, tyaw = summary["map_to_world"]
    c, s = math.cos(tyaw), math.sin(tyaw)
    centre, size, yaw = [], [], []
    for col in summary["true_columns"]:
        if not boxes:
            break
        world = [
            (
                tx + c * b["center"][0] - s * b["center"][1],
                ty + s * b["center"][0] + c * b["center"][1],
            )
            for b in boxes
        ]
        d = [math.hypot(x - col["x"], y - col["y"]) for x, y in world]
        k = int(np.argmin(d))
        centre.append(d[k])
        true_size = sorted([col["width"], col["depth"]])
        size.append(max(abs(a - b) / b for a, b in zip(sorted(boxes[k]["size"]), true_size)))
        dy = (boxes[k]["yaw"] + tyaw - col["yaw_rad"]) % (math.pi / 2)
        yaw.append(math.degrees(min(dy, math.pi / 2 - dy)))
    return {
        "run": str(folder),
        "map_columns": len(boxes),
        "true_columns": len(summary["true_columns"]),
        "centre_median_m": float(np.median(centre)) if centre else math.nan,
        "centre_max_m": float(np.max(centre)) if centre else math.nan,
        "size_median": float(np.median(size)) if size else math.nan,
        "yaw_median_deg": float(np.median(yaw)) if yaw else math.nan,
    }


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    rows = []
    for arg in argv:
        folder = Path(arg)
        for name in ("summary.json", "map.json"):
            if not (folder / name).is_file():
                print(f"{folder}: no {name} (not a finished mission folder)", file=sys.stderr)
                return 2
        rows.append(score_run(folder))
    print("| run | map / true columns | centre median / max (cm) | size median | yaw median |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['run']} | {r['map_columns']} / {r['true_columns']} | "
            f"{100 * r['centre_median_m']:.1f} / {100 * r['centre_max_m']:.1f} | "
            f"{100 * r['size_median']:.1f} % | {r['yaw_median_deg']:.2f}° |"
        )
    med = {
        k: float(np.median([r[k] for r in rows]))
        for k in ("centre_median_m", "size_median", "yaw_median_deg")
    }
    print(
        f"\nmedian over {len(rows)} runs: centre {100 * med['centre_median_m']:.1f} cm, "
        f"size {100 * med['size_median']:.1f} %, yaw {med['yaw_median_deg']:.2f}°"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
