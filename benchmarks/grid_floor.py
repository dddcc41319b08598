"""Phantom obstacles of a mission's map: the grid of its exported map points, floor fixed at z = 0
against the local floor (``mapping.grid.local_floor``).

    .venv/bin/python -m benchmarks.grid_floor out/s14_evalA_v6/runs/viaduct_6/attempt-*

For each run folder (``map_points.ply``; ``summary.json`` with ``map_to_world`` and
``true_columns``) the map points alone (no boxes, no ray-cast free space, no memory: what the
points say) are rasterised with ``GridParams(floor_tile_m=0)`` and with the defaults, and every
occupied cell is measured against the true column outlines taken into the map frame through
``map_to_world`` (the true start pose; the SLAM's drift counts, hence the 0.3 m margin). Also the
median height of the points near the floor (-0.05 to 0.12 m) per 2 m tile: where the map put
the floor. Then, from where the mission's navigation failed (``ticks.jsonl`` rows with a
``nav_error``, one position per 0.5 m), the global planner on each grid (the map's boxes added)
is asked for the four face goals at ``STANDOFF_M`` of every box within 4 m: how many have no
path or one the navigator refuses as a detour (> 3x the straight line and > it + 6 m). All
points of the final map, no memory: an upper bound on what the mission's grid held at the time.
Median per tile; no timing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from executive.io.exports import PLY_NAME, read_ply
from executive.io.provenance import write_result
from mapping.grid import OCCUPIED, GridParams, build_grid
from navigation.planner import plan_path

FAR_M = 0.3
"""Occupied cells farther than this from every true column outline are phantoms."""
TILE_M = 2.0
STANDOFF_M = 1.8
"""Face goals at this stand-off (m): the middle of the 1.6-1.95 m the viewpoint sampler tried."""


def true_outline_distance(
    xy: np.ndarray, columns: list[dict], map_to_world: list[float]
) -> np.ndarray:
    """(N,) distance (m) of map-frame points (N, 2) to the nearest true column's outline (0 inside)."""
    tx, ty, yaw = map_to_world
    c, s = np.cos(yaw), np.sin(yaw)
    d = np.full(len(xy), np.inf)
    for col in columns:
        # the column's centre in the map frame, then the points in the column's own axes
        wx, wy = col["x"] - tx, col["y"] - ty
        mx, my = c * wx + s * wy, -s * wx + c * wy
        a = float(col["yaw_rad"]) - yaw
        dx, dy = xy[:, 0] - mx, xy[:, 1] - my
        u = np.cos(a) * dx + np.sin(a) * dy
        v = -np.sin(a) * dx + np.cos(a) * dy
        ex = np.maximum(np.abs(u) - col["width"] / 2, 0.0)
        ey = np.maximum(np.abs(v) - col["depth"] / 2, 0.0)
        d = np.minimum(d, np.hypot(ex, ey))
    return d


def measure(folder: Path) -> dict:
    """The figures of one run folder (see the module docstring)."""
    summary = json.loads((folder / "summary.json").read_text())
    if summary.get("map_to_world") is None or summary.get("true_columns") is None:
        raise ValueError(f"{folder}: not a simulated run (no map_to_world / true_columns)")
    xyz, _, _ = read_ply(folder / PLY_NAME)
    xyz = xyz.astype(np.float64)
    out: dict = {"run": str(folder), "points": int(len(xyz))}
    near = (xyz[:, 2] >= -0.05) & (xyz[:, 2] <= 0.12)
    tiles = np.floor(xyz[near, :2] / TILE_M).astype(np.int64)
    _, inv, counts = np.unique(tiles, axis=0, return_inverse=True, return_counts=True)
    meds = [float(np.median(xyz[near, 2][inv.ravel() == k])) for k in np.flatnonzero(counts >= 50)]
    out["floor_tile_median_z_m"] = {
        "min": round(min(meds), 3),
        "median": round(float(np.median(meds)), 3),
        "max": round(max(meds), 3),
        "tiles": len(meds),
    }
    # a few stray far points (a far wall's, mis-placed) would size the grid in kilometres
    lo = np.percentile(xyz[:, :2], 0.5, axis=0) - 1.0
    hi = np.percentile(xyz[:, :2], 99.5, axis=0) + 1.0
    bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    for name, params in (
        ("fixed_floor", GridParams(floor_tile_m=0.0)),
        ("local_floor", GridParams()),
    ):
        g = build_grid(xyz, (), params, bounds=bounds)
        ii, jj = np.nonzero(g.occupancy == OCCUPIED)
        cxy = g.origin_xy + (np.column_stack([jj, ii]) + 0.5) * g.resolution_m
        d = true_outline_distance(cxy, summary["true_columns"], summary["map_to_world"])
        out[name] = {"occupied_cells": int(len(d)), "phantom_cells": int((d > FAR_M).sum())}
        out[name].update(_face_goals(folder, xyz, params, bounds))
    return out


def _stall_positions(folder: Path) -> list[tuple[float, float]]:
    """Map-frame positions where navigation failed, one per 0.5 m."""
    ticks = folder / "ticks.jsonl"
    if not ticks.exists():
        return []
    out: list[tuple[float, float]] = []
    for line in ticks.read_text().splitlines():
        row = json.loads(line) if line.strip() else {}
        if "nav_error" in row and "pose" in row:
            x, y = float(row["pose"][0]), float(row["pose"][1])
            if all(np.hypot(x - a, y - b) > 0.5 for a, b in out):
                out.append((x, y))
    return out


def _face_goals(folder: Path, xyz: np.ndarray, params: GridParams, bounds: tuple) -> dict:
    """Face goals near the stall positions without an acceptable path (module docstring)."""
    starts = _stall_positions(folder)
    cols = json.loads((folder / "map.json").read_text())["columns"]
    boxes = [(np.array(c["center"]), np.array(c["size"]), float(c["yaw"])) for c in cols]
    g = build_grid(xyz, boxes, params, bounds=bounds)
    asked = refused = 0
    for sx, sy in starts:
        for (cx, cy), size, yaw in boxes:
            if np.hypot(cx - sx, cy - sy) > 4.0:
                continue
            for k in range(4):
                a = yaw + k * np.pi / 2
                d = 0.5 * size[k % 2] + STANDOFF_M
                gx, gy = cx + d * np.cos(a), cy + d * np.sin(a)
                path = plan_path(g, (sx, sy), (gx, gy))
                straight = float(np.hypot(gx - sx, gy - sy))
                asked += 1
                if path is None:
                    refused += 1
                    continue
                length = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
                refused += int(length > max(3.0 * straight, straight + 6.0))
    return {"stall_positions": len(starts), "face_goals": asked, "no_path_or_detour": refused}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders of finished missions")
    ap.add_argument("--name", default="grid_floor", help="docs/results/<name>.md/.json")
    a = ap.parse_args(argv)
    rows = []
    for folder in a.runs:
        try:
            rows.append(measure(folder))
        except (OSError, ValueError, KeyError) as e:
            print(f"grid_floor: {folder}: {e}", file=sys.stderr)
            return 2
    lines = [
        "Occupied cells of each run's exported map points alone (no boxes, free space or memory),",
        f"phantoms: more than {FAR_M} m from every true column outline. Floor z: the median",
        f"height of the points near the floor per {TILE_M:g} m tile (min / median / max over tiles).",
        "",
        f"Face goals: at {STANDOFF_M} m from the boxes within 4 m of where navigation failed,",
        "refused: no path or a detour (of all asked).",
        "",
        "| run | floor z per tile (m) | fixed floor: occupied / phantom / refused goals "
        "| local floor: occupied / phantom / refused goals |",
        "|---|---|---|---|",
    ]
    for r in rows:
        f = r["floor_tile_median_z_m"]
        lines.append(
            f"| `{r['run']}` | {f['min']:.3f} / {f['median']:.3f} / {f['max']:.3f} "
            + "".join(
                f"| {r[k]['occupied_cells']} / {r[k]['phantom_cells']} / "
                f"{r[k]['no_path_or_detour']} of {r[k]['face_goals']} "
                for k in ("fixed_floor", "local_floor")
            )
            + "|"
        )
    body = "\n".join(lines)
    print(body)
    write_result(a.name, {"runs": rows, "far_m": FAR_M, "tile_m": TILE_M}, "Grid floor", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
