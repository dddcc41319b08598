"""Inspection coverage: how much of each column face the optics can image, and how much runs did.

Part ``optics`` plans every true face of a world (``mapping.viewplan``) for several sensor
set-ups and scores the planned views with the coverage model (``mapping.coverage``): what the
camera can reach at all from a robot on the floor, before any mission drives there.
Part ``runs`` scores run folders' images against the true faces (``executive.report.coverage``),
and sets what each run's own view plans assumed (the face height and where it came from) beside
the true faces' top, and its mission time beside a bound on driving and tilting through the
views it took.

    python -m benchmarks.coverage --world viaduct_6                      # optics only
    python -m benchmarks.coverage --world viaduct_6 --runs out/demo ...   # and run folders

Writes ``docs/results/coverage.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics
from executive.io.provenance import provenance, write_result
from executive.report.coverage import score_run, true_faces
from mapping.coverage import CoverageParams, face_coverage, summarise
from mapping.viewplan import ViewPlanParams, plan_face, plan_views_as_captures
from robots.spec import TurtleBot3Spec


@dataclass(frozen=True)
class Setup:
    """One sensor set-up: the image the captures are taken at and the envelope of the views."""

    name: str
    width: int
    height: int
    hfov_deg: float
    plan: ViewPlanParams
    note: str


def setups() -> list[Setup]:
    """Today's perception camera, level; with a tilt head; the D435's full colour stream
    (1920x1080, 69 deg) level and with a tilt head."""
    tilt = math.radians(60.0)
    return [
        Setup(
            "640x480 level, 1 m (the paper's goal)",
            640,
            480,
            60.0,
            ViewPlanParams(standoff_min_m=1.0, standoff_max_m=1.0, max_views=1, fine_band=False),
            "one image per face from the face goal",
        ),
        Setup("640x480 level, planned", 640, 480, 60.0, ViewPlanParams(), "stand-off 0.4-1.2 m"),
        Setup("640x480 tilt 0-60 deg", 640, 480, 60.0, ViewPlanParams(tilt_max_rad=tilt), ""),
        Setup("1920x1080 level", 1920, 1080, 69.0, ViewPlanParams(standoff_max_m=3.0), ""),
        Setup(
            "1920x1080 tilt 0-60 deg",
            1920,
            1080,
            69.0,
            ViewPlanParams(tilt_max_rad=tilt, standoff_max_m=2.0),
            "",
        ),
    ]


def optics_part(world_name: str, cp: CoverageParams) -> list[dict[str, Any]]:
    from sim.world import load_world

    world = load_world(world_name)
    spec = TurtleBot3Spec.by_name(world.robot.model)
    T_base_cam = spec.camera.T_base_cam()
    faces = true_faces(world)
    rows = []
    for s in setups():
        K = CameraIntrinsics.from_hfov(s.width, s.height, math.radians(s.hfov_deg))
        t0 = time.perf_counter()
        plans = [plan_face(f, K, T_base_cam, s.plan, cp) for f in faces]
        plan_s = time.perf_counter() - t0
        covs = [
            face_coverage(f, plan_views_as_captures(p, K, T_base_cam), cp)
            for f, p in zip(faces, plans)
        ]
        total = summarise(covs)
        rows.append(
            {
                "setup": s.name,
                "note": s.note,
                "views": int(sum(len(p.views) for p in plans)),
                "poses": int(sum(len(p.poses()) for p in plans)),
                "reach_top_m_median": round(
                    float(np.median([p.unreachable_above_m for p in plans])), 2
                ),
                "face_height_m_median": round(float(np.median([f.height_m for f in faces])), 2),
                "plan_ms_per_face": round(1e3 * plan_s / max(1, len(faces)), 1),
                **total,
            }
        )
    return rows


def plan_figures(folder: Path) -> dict[str, Any]:
    """What a run's view plans assumed against the truth, and its time against a bound.

    ``height_sources``: planned faces per height source; ``planned_top_m``: the planned faces'
    tops (median, min, max) beside ``true_top_m`` (the true faces' tops, median); and
    ``bound_s``: the fastest open tour from the start through the base poses of the images
    taken, at the robot's top speed and turn rate (``executive.evaluation.tables``), plus the
    head's travel up to each image's tilt and back to level at its speed limit: what no mission
    taking those images can beat. Map-frame poses; seconds of mission time."""
    from executive.evaluation.tables import kinematic_lower_bound
    from executive.io.summary import MissionSummary
    from executive.report.coverage import read_records
    from robots.spec import TiltHead
    from sim.world import load_world

    summary = MissionSummary.read(folder / "summary.json")
    world_ref = summary.world_file or summary.world
    if not world_ref:
        raise ValueError(f"{folder}: summary.json names no world (a robot run has no true faces)")
    world = load_world(world_ref)
    plans = summary.view_plans or []
    sources: dict[str, int] = {}
    for rec in plans:
        sources[str(rec["height_source"])] = sources.get(str(rec["height_source"]), 0) + 1
    tops = [float(rec["face_height_m"]) for rec in plans]
    true_tops = [f.z1_m for f in true_faces(world)]
    records = read_records(folder)
    goals = [r["goal"] for r in records if r.get("goal")]
    spec = TurtleBot3Spec.by_name(world.robot.model)
    start = summary.path[0][1:4] if summary.path else [0.0, 0.0, 0.0]
    drive = {"time_s": 0.0}
    if goals:
        drive = kinematic_lower_bound(
            start,
            [_Pose(*(float(v) for v in g[:3])) for g in goals],
            spec.max_linear_mps,
            spec.max_angular_radps,
        )
    head = TiltHead()
    tilt_s = sum(2.0 * abs(float(r.get("tilt_rad") or 0.0)) for r in records)
    tilt_s /= head.max_speed_radps
    return {
        "outcome": summary.outcome,
        "height_sources": sources,
        "planned_top_m": (
            [round(float(np.median(tops)), 3), round(min(tops), 3), round(max(tops), 3)]
            if tops
            else None
        ),
        "true_top_m": round(float(np.median(true_tops)), 3) if true_tops else None,
        "sim_time_s": summary.sim_time_s,
        "wall_time_s": summary.wall_time_s,
        "bound_s": round(float(drive["time_s"]) + tilt_s, 1),
        "bound_drive_s": round(float(drive["time_s"]), 1),
        "bound_tilt_s": round(tilt_s, 1),
    }


@dataclass(frozen=True)
class _Pose:
    x: float
    y: float
    yaw: float


def runs_part(folders: list[Path], cp: CoverageParams) -> list[dict[str, Any]]:
    rows = []
    for folder in folders:
        scored = score_run(folder, cp)
        rows.append(
            {
                "run": str(folder.name),
                "world": scored["world"],
                "images": scored["images"],
                **scored["total"],
                **plan_figures(folder),
                "faces_detail": scored["faces"],
            }
        )
    return rows


def markdown(world: str, cp: CoverageParams, optics: list[dict], runs: list[dict]) -> str:
    lines = [
        f"World `{world}`; a face counts where imaged at <= {cp.target_gsd_m * 1e3:g} mm/px "
        f"within {math.degrees(cp.max_view_angle_rad):g} deg of its normal; the bottom "
        f"{cp.fine_height_m:g} m is also scored at <= {cp.fine_gsd_m * 1e3:g} mm/px ('fine'). "
        "Faces run from the floor to the underside of the cap beam. The camera sits 0.2 m above "
        "the floor (TurtleBot3 mount).",
        "",
        "## What the optics allow (planned views, scored by the coverage model)",
        "",
        "| set-up | views | poses | face area covered | worst face | bottom metre at fine GSD | reach top (median) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in optics:
        lines.append(
            f"| {r['setup']} | {r['views']} | {r['poses']} | {100 * r['covered_area_share']:.1f} % "
            f"| {100 * r['covered_min']:.1f} % | {100 * r['fine_covered_mean']:.1f} % "
            f"| {r['reach_top_m_median']} of {r['face_height_m_median']} m |"
        )
    lines += [
        "",
        "'reach top' is the height above which no allowed stand-off and tilt images the face at "
        "the target GSD and view angle: the optics' limit from a camera on a ground robot, not a "
        "planning failure.",
    ]
    if runs:
        lines += [
            "",
            "## Run folders (their images against the true faces)",
            "",
            "| run | world | images | face area covered | worst face | bottom metre at fine GSD | faces >= 95 % |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in runs:
            lines.append(
                f"| {r['run']} | {r['world']} | {r['images']} | {100 * r['covered_area_share']:.1f} % "
                f"| {100 * r['covered_min']:.1f} % | {100 * r['fine_covered_mean']:.1f} % "
                f"| {r['faces_at_95']} of {r['faces']} |"
            )
        lines += [
            "",
            "What each run's view plans took the faces' height to be (and from where), against the "
            "true faces' top, and its mission time against a bound: the fastest tour through the "
            "base poses of the images it took at the robot's top speed and turn rate, plus the "
            "tilt head's travel to each image's tilt and back at 1 rad/s.",
            "",
            "| run | outcome | planned faces by height source | planned top (median, min-max) "
            "| true top | mission time | bound (drive + tilt) | wall time |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in runs:
            src = ", ".join(f"{k}: {v}" for k, v in sorted(r["height_sources"].items())) or "-"
            top = r["planned_top_m"]
            top_s = "-" if top is None else f"{top[0]:.2f} m ({top[1]:.2f}-{top[2]:.2f})"
            sim_t = r["sim_time_s"]
            ratio = f" ({sim_t / r['bound_s']:.1f}x)" if sim_t and r["bound_s"] else ""
            lines.append(
                f"| {r['run']} | {r['outcome']} | {src} | {top_s} | {r['true_top_m']} m "
                f"| {_secs(sim_t)}{ratio} | {r['bound_s']:.0f} s ({r['bound_drive_s']:.0f} + "
                f"{r['bound_tilt_s']:.0f}) | {_secs(r['wall_time_s'])} |"
            )
        lines += [
            "",
            "Mission and bound times are simulated seconds. Wall time is the run's own, on a "
            "2-core machine shared with other jobs: it measures the load, not the mission.",
        ]
    return "\n".join(lines)


def _secs(v: Any) -> str:
    return "-" if v is None else f"{float(v):.0f} s"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", default="viaduct_6")
    ap.add_argument("--runs", nargs="*", type=Path, default=[], help="run folders to score")
    ap.add_argument("--out-name", default="coverage", help="docs/results/<name>.json/.md")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    cp = CoverageParams()
    optics = optics_part(args.world, cp)
    runs = runs_part(list(args.runs), cp)
    body = markdown(args.world, cp, optics, runs)
    print(body)
    if not args.no_write:
        data = {"provenance": provenance(), "world": args.world, "optics": optics, "runs": runs}
        j, m = write_result(args.out_name, data, "Inspection coverage", body)
        print(f"wrote {j} and {m}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
