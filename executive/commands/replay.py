"""``bridge-inspect replay RUN_DIR``: turn a finished mission's records into a rerun recording;
``bridge-inspect replay FILE.mcap --out DIR``: run the perception and mapping on a recording.

A mission run without ``--rrd`` still leaves ``ticks.jsonl`` (poses and node status changes),
``captures.jsonl`` with the images, ``map.json`` and ``map_points.npy``: replay logs them through
the same ``MissionViz`` as a live mission, on the same sim-time timeline, into ``--rrd FILE``
(default ``RUN_DIR/replay.rrd``) or a served viewer (``--viz``).

A rosbag2 recording (``run --bag``, or ``ros2 bag record`` of the robot's topics) goes through
the mission's own perception step (SLAM with the odometry prior, segmentation, label votes,
column map, occupancy grid) frame by frame, with the configuration the bag recorded (defaults
for a foreign bag) and ``--set`` over it; the map and trajectory land in ``--out`` as a
mission writes them (docs/record-replay.md). Local BA runs inline, so a replay is reproducible.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay",
        help="replay a finished mission into rerun, or run the perception on a recorded bag",
    )
    p.add_argument(
        "run_dir",
        type=Path,
        help="a mission output folder (bridge-inspect run --out), or a rosbag2 recording "
        "(FILE.mcap, a bag folder)",
    )
    p.add_argument("--rrd", type=Path, default=None, help="recording to write (RUN_DIR/replay.rrd)")
    p.add_argument(
        "--out", type=Path, default=None, help="bag only: folder for the map and trajectory"
    )
    p.add_argument(
        "--segmenter", default=None, help="bag only: model or oracle (default: as recorded)"
    )
    p.add_argument(
        "--set",
        dest="options",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="bag only: override a configuration key, e.g. slam.compass=false (repeatable)",
    )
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

    from executive.evaluation.runs import read_jsonl
    from executive.io.summary import MissionSummary
    from robots.port import Pose2D

    summary_path = run_dir / "summary.json"
    if not summary_path.exists():
        raise FileNotFoundError(f"{summary_path}: not a finished mission folder")
    summary = MissionSummary.read(summary_path)
    counts = {"ticks": 0, "captures": 0, "columns": 0}
    world_file = summary.world_file
    if world_file and summary.map_to_world:
        from sim.world import load_world

        try:
            viz.log_world_truth(load_world(world_file), summary.map_to_world)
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
    t_end = float(summary.sim_time_s or (events[-1][0] if events else 0.0))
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
    from executive.mission.bag import is_bag
    from executive.viz import MissionViz

    if is_bag(args.run_dir):
        return _replay_bag(args)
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


# --- a recorded bag ---------------------------------------------------------------------------
def bag_config(bag: Any, options: list[str], segmenter: str | None = None, out: Any = None) -> Any:
    """The configuration a bag is replayed with: the recorded one (defaults for a bag without
    ``/inspection/config``), local BA inline, then ``--segmenter`` and ``--set``."""
    import dataclasses

    from executive import config as C
    from executive.mission.bag import recorded_config

    cfg = recorded_config(bag) or C.MissionConfig()
    cfg = dataclasses.replace(cfg, slam=dataclasses.replace(cfg.slam, ba_async=False))
    values = dict(C.parse_set(options))
    if segmenter is not None:
        values["segmentation.kind"] = C.check_flag("--segmenter", "segmentation.kind", segmenter)
    cfg = C.apply(cfg, values, "--set")
    return dataclasses.replace(cfg, out=out if out is not None else cfg.out, bag=None)


class _Playback:
    """The Robot port over a bag's frames: ``load`` the next frame and its odometry, and the
    perception step reads them as it reads a live robot's; nothing is driven."""

    def __init__(self, spec: Any, intrinsics: Any, T_base_cam: Any) -> None:
        self.spec = spec
        self.intrinsics = intrinsics
        self.T_base_cam = T_base_cam
        self._item: Any = None
        self._fresh = False

    def load(self, item: Any) -> None:
        self._item, self._fresh = item, True

    def now(self) -> float:
        return float(self._item.frame.t) if self._item is not None else 0.0

    def get_frame(self) -> Any:
        fresh, self._fresh = self._fresh, False
        return self._item.frame if fresh else None

    def get_odometry(self) -> Any:
        from robots.port import Odometry, Pose2D

        if self._item.odom is not None:
            return self._item.odom
        return Odometry(self.now(), Pose2D(0.0, 0.0, 0.0), 0.0, 0.0)

    def step(self, dt_s: float) -> None:
        pass

    def drive(self, v_mps: float, w_radps: float) -> None:
        pass

    def stop(self) -> None:
        pass

    def close(self) -> None:
        pass

    def collisions(self) -> int:
        return 0

    def ground_truth_pose(self) -> None:
        return None


def replay_bag(path: Path, cfg: Any, viz: Any = None, max_frames: int | None = None) -> dict:
    """Run ``cfg``'s perception and mapping over the bag at ``path`` and write into ``cfg.out``
    what a mission leaves of them: ``slam_trajectory.txt``, ``map.json``, ``map_points.npy``,
    the exports (``map_points.ply``, ``occupancy.*``) and ``config.yaml``. Returns counts."""
    import numpy as np

    from behaviors.perception import perceive_step
    from executive.config import write_config
    from executive.io.atomic import save_npy_atomic, write_json_atomic, write_text_atomic
    from executive.io.exports import write_exports
    from executive.io.tum import format_trajectory
    from executive.mission.bag import LABELS_TOPIC, BagError, BagReader
    from executive.mission.runner import MissionRecorder, make_world_model
    from robots.spec import TurtleBot3Spec

    with BagReader(path) as bag:
        if cfg.segmentation.kind == "oracle" and LABELS_TOPIC not in bag.topics():
            raise BagError(
                f"{path}: the oracle segmenter needs the simulator's labels ({LABELS_TOPIC}), "
                "which the bag does not hold; use --segmenter model"
            )
        spec = (
            TurtleBot3Spec.waffle_pi()
            if cfg.robot.model == "waffle_pi"
            else TurtleBot3Spec.burger()
        )
        mount = bag.T_base_cam()
        robot: Any = None
        wm: Any = None
        frames = 0
        try:
            for item in bag.frames():
                if max_frames is not None and frames >= max_frames:
                    break
                if wm is None:
                    T = mount if mount is not None else spec.camera.T_base_cam()
                    robot = _Playback(spec, item.frame.intrinsics, T)
                    wm = make_world_model(cfg, robot)
                    wm.use(on_frame=MissionRecorder(robot).on_frame, viz=viz)
                robot.load(item)
                wm.log.tick_index += 1
                perceive_step(wm)
                frames += 1
            if wm is None:
                raise BagError(f"{path}: no frame in the bag")
            wm.services.mapper.flush()
            wm.rebuild_grid()
            out = Path(cfg.out)
            out.mkdir(parents=True, exist_ok=True)
            stamps, poses = wm.services.slam.trajectory()
            write_text_atomic(
                out / "slam_trajectory.txt",
                format_trajectory(np.asarray(stamps), np.asarray(poses)),
            )
            write_json_atomic(out / "map.json", wm.services.mapper.to_json())
            ids, xyz = wm.services.slam.map_points()
            save_npy_atomic(out / "map_points.npy", np.asarray(xyz, dtype=np.float32))
            written = write_exports(out, wm)
            write_config(out, cfg)
            if viz is not None:
                goals = [g for c in wm.services.mapper.columns() for g in wm.face_goals(int(c.id))]
                viz.log_map(wm.now(), xyz, None, wm.services.mapper.columns(), goals)
        finally:
            if wm is not None:
                wm.services.slam.close()
    return {
        "frames": frames,
        "tracked": int(wm.services.slam.stats.get("tracked", 0))
        if hasattr(wm.services.slam, "stats")
        else 0,
        "columns": len(wm.services.mapper.columns()),
        "map_points": int(len(ids)),
        "exports": written,
    }


def _replay_bag(args: argparse.Namespace) -> int:
    from executive.mission.bag import BagReader
    from executive.viz import MissionViz

    if args.out is None:
        raise ValueError(f"replay {args.run_dir}: a bag needs --out DIR for the map it makes")
    with BagReader(args.run_dir) as bag:
        cfg = bag_config(bag, args.options, args.segmenter, args.out)
    viz = None
    if args.viz or args.rrd is not None:
        viz = MissionViz.create("serve" if args.viz else "rrd", args.rrd)
    try:
        counts = replay_bag(args.run_dir, cfg, viz)
    finally:
        if viz is not None:
            viz.close()
    print(
        f"replayed {counts['frames']} frames ({counts['tracked']} tracked), "
        f"{counts['columns']} columns, {counts['map_points']} map points -> {args.out}"
        + (f"; view: rerun {args.rrd}" if args.rrd is not None and not args.viz else "")
    )
    return 0
