"""Scoring finished runs against the world's ground truth: Tables 1-5 per world (issue 8).

``score_runs(out, worlds, tolerances)`` reads ``out/runs/<world>/attempt-<k>/`` folders (whatever
wrote them) and returns the ``results.json`` object; ``executive.evaluation.evaluate`` runs the missions.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from executive.evaluation import tables as tables
from executive.evaluation.runs import RunRecord, nan_to_none, start_pose
from executive.io.summary import SummaryError

RESULTS_VERSION = 1


def world_label(world: str) -> str:
    """Folder name for a world argument: a file's stem, or the name as given."""
    return Path(world).stem if world.endswith((".yaml", ".yml")) else world


def score_world(
    world_arg: str, run_dirs: Sequence[Path], tolerances_m: tuple[float, float]
) -> dict:
    """Tables 1-5 and the mission figures of one world over its attempt folders."""
    from sim.world import load_world, true_face_goals

    world = load_world(world_arg)
    runs, failed = [], []
    for d in run_dirs:
        try:
            runs.append(RunRecord.load(d))
        except (FileNotFoundError, json.JSONDecodeError, SummaryError) as exc:
            failed.append({"run": str(d), "error": str(exc)})
    # attempts that did not finish still count in Table 5, with nothing captured
    captures = [r.captures for r in runs] + [[] for _ in failed]
    standoffs = {1.0 if r.summary.standoff_m is None else r.summary.standoff_m for r in runs}
    standoffs = standoffs or {1.0}
    if len(standoffs) > 1:
        raise ValueError(f"{world_arg}: runs used different stand-offs {sorted(standoffs)}")
    standoff = standoffs.pop()
    goals = true_face_goals(world, standoff)
    t5 = tables.table5(captures, goals, len(world.columns), tolerances_m)

    from robots.spec import TurtleBot3Spec

    spec = TurtleBot3Spec.by_name(world.robot.model)
    per_run: list[dict[str, Any]] = []
    for r in runs:
        lb = tables.kinematic_lower_bound(
            start_pose(world, r), goals, spec.max_linear_mps, spec.max_angular_radps
        )
        m = r.mission_figures()
        m["lower_bound_s"] = lb["time_s"]
        m["lower_bound_m"] = lb["distance_m"]
        sim_t = m.get("sim_time_s")
        # the ratio means something only for a mission that got through its tree
        completed = m.get("outcome") == "completed"
        m["time_over_bound"] = (
            float(sim_t) / lb["time_s"] if completed and sim_t and lb["time_s"] else None
        )
        per_run.append(
            {
                "run": str(r.path),
                "mission": m,
                "table1": r.trajectory_error(),
                "table2": r.cloud_to_truth(world),
                "table4": r.timing_ms(),
                "coverage": run_coverage(r.path),
                "missing": dict(r.missing),
            }
        )
    confusions = [c for c in (r.confusion() for r in runs) if c is not None]
    for r, pr in zip(runs, per_run):
        pr["missing"].update(r.missing)
    return nan_to_none(
        {
            "world_file": str(world.path) if world.path else world_arg,
            "world_name": world.name,
            "attempts": len(run_dirs),
            "finished": len(runs),
            "failed": failed,
            "standoff_m": standoff,
            "segmenters": sorted({str(r.summary.segmenter) for r in runs}),
            "trees": sorted({str(r.summary.tree) for r in runs}),
            "n_columns": len(world.columns),
            "table5": t5,
            "table1": _mean_of(
                per_run,
                "table1",
                ("ate_rmse_m", "ate_mean_m", "ate_rmse_unaligned_m", "rpe_rmse_m"),
            ),
            "table2": _mean_of(per_run, "table2", ("mean_m", "std_m", "within_5cm")),
            "table3": _table3(confusions),
            "table4": _mean_of(
                per_run, "table4", ("segmentation_ms", "slam_ms", "seg_plus_slam_ms", "tick_ms")
            ),
            "coverage": _mean_of(per_run, "coverage", COVERAGE_KEYS),
            "mission": _mean_of(
                per_run,
                "mission",
                (
                    "sim_time_s",
                    "wall_time_s",
                    "real_time_factor",
                    "collisions",
                    "lower_bound_s",
                    "time_over_bound",
                ),
            ),
            "runs": per_run,
        }
    )


COVERAGE_KEYS = (
    "covered_area_share",
    "covered_min",
    "fine_covered_mean",
    "faces_at_95",
    "faces_fine_at_95",
)
"""The inspection coverage figures of a run averaged over a world's runs
(``mapping.coverage.summarise``)."""


def run_coverage(folder: Path) -> dict[str, Any] | None:
    """How much of the world's true faces the run's images cover at the inspection criteria
    (``executive.report.coverage.score_run``: from the floor to the underside of the cap, the
    default GSD and view angle), with its image count and the criteria; None when the run
    cannot be scored (no captures file, or a world the scorer does not know)."""
    from executive.report.coverage import score_run

    if not (Path(folder) / "captures.jsonl").exists():
        return None
    try:
        scored = score_run(Path(folder))
    except (FileNotFoundError, ValueError):
        return None
    return {"images": scored["images"], "params": scored["params"], **scored["total"]}


def _mean_of(per_run: list[dict], table: str, keys: Sequence[str]) -> dict[str, Any]:
    """Mean over the runs that recorded each figure, with how many did (``n``)."""
    out: dict[str, Any] = {}
    for k in keys:
        vals = [
            float(pr[table][k]) for pr in per_run if pr.get(table) and pr[table].get(k) is not None
        ]
        out[k] = float(np.mean(vals)) if vals else None
        out[f"{k}_n"] = len(vals)
    return out


def _table3(confusions: list[np.ndarray]) -> dict[str, Any] | None:
    if not confusions:
        return None
    from perception.segmentation.metrics import scores_from_confusion

    scores = scores_from_confusion(np.sum(confusions, axis=0))
    return {"runs": len(confusions), **scores.as_dict()}


def score_runs(
    out: Path,
    worlds: Sequence[str],
    tolerances_m: tuple[float, float],
    lab: bool = False,
    attempts: int | None = None,
) -> dict[str, Any]:
    """Score ``out/runs/<world>/attempt-1..attempts`` (every ``attempt-*`` folder when
    ``attempts`` is None); the ``results.json`` object."""
    results: dict[str, Any] = {
        "version": RESULTS_VERSION,
        "tolerances_m": list(tolerances_m),
        "lab": lab,
        "worlds": {},
    }
    for w in worlds:
        base = out / "runs" / world_label(w)
        if attempts is not None:  # the planned folders: one that is absent counts as failed
            dirs = [base / f"attempt-{k}" for k in range(1, attempts + 1)]
        else:
            dirs = sorted(
                (p for p in base.glob("attempt-*") if p.is_dir() and p.name[8:].isdigit()),
                key=lambda p: int(p.name[8:]),
            )
        if not dirs:
            raise FileNotFoundError(f"{base}: no attempt-* folders to score")
        results["worlds"][world_label(w)] = score_world(w, dirs, tolerances_m)
    return results
