"""Reading one mission's output folder and scoring it against the world's ground truth.

A run folder is what ``bridge-inspect run --out DIR`` writes (DESIGN.md "Mission outputs"):
``summary.json``, ``captures.jsonl``, ``ticks.jsonl``, ``map.json`` and, where the runner records
them, trajectories and per-frame statistics. Every figure a run does not record comes back as
``None`` with the reason in ``missing``, never as an invented number.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.labels import NUM_CLASSES
from executive.evaluation import tables as tables
from executive.io.summary import MissionSummary
from executive.mission.captures import read_jsonl

TIMING_KEYS = {
    "segmentation_ms": ("segmentation_ms", "seg_ms", "segment_ms"),
    "slam_ms": ("slam_ms", "track_ms"),
    "tick_ms": ("tick_ms", "wall_ms", "step_ms"),
}
"""Per-tick timing fields the evaluation looks for (ticks.jsonl or the summary's ``timing_ms``)."""


@dataclass
class RunRecord:
    """What one mission left on disk."""

    path: Path
    summary: MissionSummary
    captures: list[dict[str, Any]]
    ticks: list[dict[str, Any]]
    map_json: dict[str, Any] | None
    missing: dict[str, str] = field(default_factory=dict)

    @staticmethod
    def load(run_dir: str | Path) -> RunRecord:
        d = Path(run_dir)
        summary_path = d / "summary.json"
        if not summary_path.exists():
            raise FileNotFoundError(f"{summary_path}: no summary.json (the mission did not finish)")
        summary = MissionSummary.read(summary_path)
        map_path = d / "map.json"
        map_json = json.loads(map_path.read_text(encoding="utf-8")) if map_path.exists() else None
        return RunRecord(
            d, summary, read_jsonl(d / "captures.jsonl"), read_jsonl(d / "ticks.jsonl"), map_json
        )

    # --- frames ------------------------------------------------------------------------------
    def map_to_world(self) -> np.ndarray | None:
        """(4, 4) pose of the map frame in the world frame, from the run's ground-truth start."""
        from executive.viz import pose_matrix

        for value in (self.summary.map_to_world, self.summary.start_pose_world):
            if value is not None:
                return pose_matrix(value)
        return None

    # --- Table 1 -----------------------------------------------------------------------------
    def trajectory_error(self) -> dict[str, Any] | None:
        """ATE / RPE of the mission's pose belief against the true pose.

        Prefers TUM trajectories of the SLAM camera (``slam_trajectory.txt`` against
        ``groundtruth.txt``); falls back to ticks.jsonl's planar ``pose`` (map) and
        ``pose_world`` (truth) of the robot base.
        """
        from executive.io.tum import read_trajectory

        for est_name in ("slam_trajectory.txt", "trajectory.txt", "slam.txt"):
            est_path, gt_path = self.path / est_name, self.path / "groundtruth.txt"
            if est_path.exists() and gt_path.exists():
                ts_e, T_e = read_trajectory(est_path)
                ts_g, T_g = read_trajectory(gt_path)
                r = tables.trajectory_errors(ts_e, T_e, ts_g, T_g)
                if r is not None:
                    r["source"] = f"{est_name} vs groundtruth.txt (camera, SE(3) aligned)"
                    return r
        rows = [
            tk
            for tk in self.ticks
            if tk.get("pose") is not None and tk.get("pose_world") is not None and "t" in tk
        ]
        if len(rows) < 3:
            self.missing["table1"] = "no trajectory files and no ticks with pose and pose_world"
            return None
        stamps = np.array([float(tk["t"]) for tk in rows])
        est = _planar_poses(np.array([tk["pose"] for tk in rows], dtype=float))
        gt = _planar_poses(np.array([tk["pose_world"] for tk in rows], dtype=float))
        T_world_map = self.map_to_world()
        if T_world_map is not None:  # the truth in the map frame: unaligned ATE = drift
            gt = np.einsum("ij,njk->nik", np.linalg.inv(T_world_map), gt)
        r = tables.trajectory_errors(stamps, est, stamps, gt, max_dt=1e-6)
        if r is not None:
            r["source"] = "ticks.jsonl pose vs pose_world (base, planar)"
        return r

    # --- Table 2 -----------------------------------------------------------------------------
    def map_points_map(self) -> np.ndarray | None:
        """(N, 3) final SLAM map points in the map frame, if the run saved them."""
        for name in ("map_points.npy", "points.npy"):
            p = self.path / name
            if p.exists():
                return np.load(p).reshape(-1, 3)
        for name in ("map_points.ply", "cloud.ply"):
            p = self.path / name
            if p.exists():
                import open3d as o3d

                return np.asarray(o3d.io.read_point_cloud(p).points)
        if self.map_json:
            for key in ("points", "map_points", "points_xyz"):
                if self.map_json.get(key):
                    return np.asarray(self.map_json[key], dtype=float).reshape(-1, 3)
        return None

    def cloud_to_truth(self, world: Any) -> dict[str, Any] | None:
        """Table 2: distance of the map points (taken to the world frame) to the true surfaces."""
        from executive.viz.world import world_truth_boxes

        pts = self.map_points_map()
        T = self.map_to_world()
        if pts is None or T is None:
            self.missing["table2"] = (
                "the run saved no map points" if pts is None else "no start pose"
            )
            return None
        pw = pts @ T[:3, :3].T + T[:3, 3]
        return tables.cloud_stats(tables.surface_distances(pw, world_truth_boxes(world)))

    # --- Table 3 -----------------------------------------------------------------------------
    def confusion(self) -> np.ndarray | None:
        """(C, C) segmentation confusion (rows truth) over the frames the mission saw."""
        seg = self.summary.segmentation
        cm = seg.get("confusion") if seg is not None else None
        cm = cm if cm is not None else self.summary.extra.get("seg_confusion")  # older runs
        if cm is None:
            self.missing["table3"] = "summary.json has no segmentation confusion matrix"
            return None
        arr = np.asarray(cm, dtype=np.int64)
        if arr.shape != (NUM_CLASSES, NUM_CLASSES):
            self.missing["table3"] = f"confusion matrix has shape {arr.shape}"
            return None
        return arr

    # --- Table 4 -----------------------------------------------------------------------------
    def timing_ms(self) -> dict[str, float | None]:
        """Mean ms per frame of segmentation, SLAM and the whole tick."""
        out: dict[str, float | None] = {}
        given: dict[str, float] = self.summary.timing_ms or {}
        for name, keys in TIMING_KEYS.items():
            value = next((given[k] for k in keys if given.get(k) is not None), None)
            if value is None:
                vals = [float(tk[k]) for tk in self.ticks for k in keys if tk.get(k) is not None]
                value = float(np.mean(vals)) if vals else None
            out[name] = None if value is None else float(value)
        if out["segmentation_ms"] is not None and out["slam_ms"] is not None:
            out["seg_plus_slam_ms"] = out["segmentation_ms"] + out["slam_ms"]
        else:
            out["seg_plus_slam_ms"] = given.get("seg_plus_slam_ms")
        if all(v is None for v in out.values()):
            self.missing["table4"] = "no per-frame timing in summary.json or ticks.jsonl"
        return out

    # --- mission -----------------------------------------------------------------------------
    def mission_figures(self) -> dict[str, Any]:
        s = self.summary
        sim_t, wall_t = s.sim_time_s, s.wall_time_s
        rtf = float(sim_t) / float(wall_t) if sim_t and wall_t else None
        return {
            "outcome": s.outcome.value if s.outcome is not None else None,
            "message": s.message,
            "seed": s.seed,
            "sim_time_s": sim_t,
            "wall_time_s": wall_t,
            "real_time_factor": rtf,
            "collisions": s.collisions,
            "columns_mapped": s.columns_mapped,
            "faces_captured": s.faces_captured,
            "images": len(self.captures),
        }


def _planar_poses(xyyaw: np.ndarray) -> np.ndarray:
    """(N, 3) [x, y, yaw] to (N, 4, 4) transforms."""
    P = np.repeat(np.eye(4)[None], len(xyyaw), axis=0)
    c, s = np.cos(xyyaw[:, 2]), np.sin(xyyaw[:, 2])
    P[:, 0, 0], P[:, 0, 1], P[:, 1, 0], P[:, 1, 1] = c, -s, s, c
    P[:, 0, 3], P[:, 1, 3] = xyyaw[:, 0], xyyaw[:, 1]
    return P


def start_pose(world: Any, run: RunRecord | None = None) -> list[float]:
    """The robot's true start [x, y, yaw] (from the run when it recorded it, else the world)."""
    if run is not None and run.summary.start_pose_world is not None:
        return [float(v) for v in run.summary.start_pose_world][:3]
    r = world.robot
    return [float(r.x), float(r.y), float(r.yaw_rad)]


def nan_to_none(x: Any) -> Any:
    """JSON-safe copy: NaN and inf become None, numpy scalars and arrays become Python."""
    if isinstance(x, dict):
        return {str(k): nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [nan_to_none(v) for v in x]
    if isinstance(x, np.ndarray):
        return nan_to_none(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
