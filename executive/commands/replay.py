"""``bridge-inspect replay RUN_DIR``: turn a finished mission's records into a rerun recording.

A mission run without ``--rrd`` still leaves ``ticks.jsonl`` (poses and node status changes),
``captures.jsonl`` with the images, ``map.json`` and ``map_points.npy``: replay logs them through
the same ``MissionViz`` as a live mission, on the same sim-time timeline, into ``--rrd FILE``
(default ``RUN_DIR/replay.rrd``) or a served viewer (``--viz``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("replay", help="replay a finished mission's records into rerun")
    p.add_argument("run_dir", type=Path, help="a mission output folder (bridge-inspect run --out)")
    p.add_argument("--rrd", type=Path, default=None, help="recording to write (RUN_DIR/replay.rrd)")
    p.add_argument("--viz", action="store_true", help="serve the web viewer instead of a file")
    p.add_argument("--tree-display", action="store_true", help="print the tree as it changes")
    p.set_defaults(func=_replay)


def tree_text(statuses: dict[str, str]) -> str:
    """An indented rendering of dotted node paths and their statuses (``Mission.Inspect``)."""
    marks = {"RUNNING": "*", "SUCCESS": "✓", "FAILURE": "✕", "INVALID": "-"}
    lines = []
    for path in sorted(statuses, key=_tree_order(statuses)):
        depth = path.count(".")
        name = path.rsplit(".", 1)[-1]
        lines.append(f"{'    ' * depth}{name} [{marks.get(statuses[path], '?')}]")
    return "\n".join(lines)


def _tree_order(statuses: dict[str, str]) -> Any:
    first_seen = {p: i for i, p in enumerate(statuses)}

    def key(path: str) -> tuple[int, ...]:
        parts = path.split(".")
        return tuple(first_seen.get(".".join(parts[: k + 1]), 10**6) for k in range(len(parts)))

    return key


def replay(run_dir: Path, viz: Any) -> dict[str, int]:
    """Log ``run_dir``'s records into ``viz`` in time order; counts of what was logged."""
    import cv2
    import numpy as np

    from executive.eval_runs import read_jsonl
    from robots.port import Pose2D

    summary_path = run_dir / "summary.json"
    if not summary_path.exists():
        raise FileNotFoundError(f"{summary_path}: not a finished mission folder")
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    counts = {"ticks": 0, "captures": 0, "columns": 0}
    world_file = summary.get("world_file")
    if world_file and summary.get("map_to_world"):
        from sim.world import load_world

        try:
            viz.log_world_truth(load_world(world_file), summary["map_to_world"])
        except (FileNotFoundError, ValueError):
            pass  # the world file moved: replay the rest
    events: list[tuple[float, int, str, dict[str, Any]]] = []
    for i, tk in enumerate(read_jsonl(run_dir / "ticks.jsonl")):
        events.append((float(tk.get("t", 0.0)), i, "tick", tk))
    for i, cap in enumerate(read_jsonl(run_dir / "captures.jsonl")):
        events.append((float(cap.get("t", 0.0)), i, "capture", cap))
    events.sort(key=lambda e: (e[0], e[1]))
    statuses: dict[str, str] = {}
    for t, _i, kind, rec in events:
        if kind == "tick":
            counts["ticks"] += 1
            if rec.get("pose") is not None:
                viz.log_pose(t, Pose2D(*[float(v) for v in rec["pose"][:3]]))
            if rec.get("status"):
                statuses.update(rec["status"])
                top = {k: v for k, v in statuses.items() if k.count(".") <= 1}
                viz.log_tree(t, tree_text(statuses), top)
        else:
            img = cv2.imread(str(run_dir / rec.get("image", "")), cv2.IMREAD_COLOR)
            if img is not None:
                counts["captures"] += 1
                viz.log_capture(t, cv2.cvtColor(img, cv2.COLOR_BGR2RGB), rec)
    columns = _columns(run_dir)
    counts["columns"] = len(columns)
    pts_path = run_dir / "map_points.npy"
    pts = np.load(pts_path).reshape(-1, 3) if pts_path.exists() else None
    t_end = float(summary.get("sim_time_s") or (events[-1][0] if events else 0.0))
    viz.log_map(t_end, pts, None, columns, [])
    return counts


def _columns(run_dir: Path) -> list[Any]:
    """Column boxes of ``map.json`` as objects with ``id``, ``box`` and ``faces_done``."""
    from types import SimpleNamespace

    path = run_dir / "map.json"
    if not path.exists():
        return []
    out = []
    for c in json.loads(path.read_text(encoding="utf-8")).get("columns", []):
        box = SimpleNamespace(
            center_xy=c["center"], size=c["size"], yaw_rad=c["yaw"], z_min=0.0, z_max=c["height"]
        )
        out.append(SimpleNamespace(id=c["id"], box=box, faces_done=frozenset(c["faces_done"])))
    return out


def _replay(args: argparse.Namespace) -> int:
    from executive.viz import MissionViz

    if not args.run_dir.is_dir():
        raise FileNotFoundError(f"{args.run_dir}: no such mission folder")
    rrd = args.rrd or args.run_dir / "replay.rrd"
    viz = MissionViz.create(
        "serve" if args.viz else "rrd", None if args.viz else rrd, tree_display=args.tree_display
    )
    try:
        counts = replay(args.run_dir, viz)
    finally:
        viz.close()
    print(
        f"replayed {counts['ticks']} tick records, {counts['captures']} captures, "
        f"{counts['columns']} columns" + ("" if args.viz else f" into {rrd} (open: rerun {rrd})")
    )
    if args.viz:
        input("viewer running; press Enter to stop\n")
    return 0
