"""Inspection coverage: how much of each column face the optics can image, and how much runs did.

Part ``optics`` plans every true face of a world (``mapping.viewplan``) for several sensor
set-ups and scores the planned views with the coverage model (``mapping.coverage``): what the
camera can reach at all from a robot on the floor, before any mission drives there, with the
TurtleBot3's own camera mount (0.2 m above the floor) and raised on masts
(``TurtleBot3Spec.with_mast``).
Part ``runs`` scores run folders' images against the true faces (``executive.report.coverage``),
and sets what each run's own view plans assumed (the face height and where it came from) beside
the true faces' top, and its mission time beside a bound on driving and tilting through the
views it took.

    python -m benchmarks.coverage --world viaduct_6                      # optics only
    python -m benchmarks.coverage --world viaduct_6 --runs out/demo ...   # and run folders
    python -m benchmarks.coverage --world viaduct_6 --keep-runs           # and the published runs

``--keep-runs`` carries the run rows of the published ``docs/results/<name>.json`` over (those
not scored again here), so that the optics can be re-published after the run folders are gone.

Writes ``docs/results/coverage.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics
from executive.io.provenance import provenance, write_result
from executive.report.coverage import score_run, true_faces
from mapping.coverage import (
    CoverageParams,
    FaceCoverage,
    FaceSurface,
    face_coverage,
    summarise,
)
from mapping.viewplan import ViewPlan, ViewPlanParams, plan_face, plan_views_as_captures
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
    mast_m: float = 0.0
    """Camera mast: the mount raised this much above the TurtleBot3's (``with_mast``)."""
    lift_m: float = 0.0
    """Camera lift's travel above the mount (``with_lift``): views planned at its bottom and
    its top (``behaviors.viewing.planned_lifts``)."""


MASTS_M: tuple[tuple[float, float, tuple[float, ...]], ...] = (
    (0.0, 60.0, (0.6, 1.0, 1.5)),
    (-10.0, 60.0, (1.0, 1.35)),
    (-30.0, 60.0, (1.0, 1.2, 1.35, 1.5)),
)
"""(lowest tilt, highest tilt in degrees, masts in metres): the full colour stream on a tilt
head raised on masts. 0-60 deg is what the missions plan today; -10 deg is the shipped head's
lower limit (``TiltHead``); -30 deg a head that looks down as well, which a raised camera needs
to image the bottom of a face."""


LIFT_M = 1.35
"""Travel of the camera lift set-ups (``robots.spec.CameraLift``'s default): the camera from
the TurtleBot3's 0.2 m up to the best single mast's 1.55 m."""


def _tilt_name(lo_deg: float, hi_deg: float) -> str:
    return (
        f"tilt {lo_deg:g}-{hi_deg:g} deg" if lo_deg >= 0 else f"tilt {lo_deg:g} to {hi_deg:g} deg"
    )


def setups() -> list[Setup]:
    """Today's perception camera, level; with a tilt head; the D435's full colour stream
    (1920x1080, 69 deg) level and with a tilt head (0-60 deg, and 0-75 deg), then on tilt
    heads raised on masts (``MASTS_M``)."""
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
        Setup(
            "1920x1080 tilt 0-75 deg",
            1920,
            1080,
            69.0,
            ViewPlanParams(tilt_max_rad=math.radians(75.0), standoff_max_m=2.0),
            "a head beyond the shipped 60 deg",
        ),
        *(
            Setup(
                f"1920x1080 {_tilt_name(lo, hi)}, {m:g} m mast",
                1920,
                1080,
                69.0,
                ViewPlanParams(
                    tilt_min_rad=math.radians(lo), tilt_max_rad=math.radians(hi), standoff_max_m=2.0
                ),
                "",
                mast_m=m,
            )
            for lo, hi, masts in MASTS_M
            for m in masts
        ),
        *(
            Setup(
                f"1920x1080 {_tilt_name(lo, 60.0)}, lift 0-{LIFT_M:g} m",
                1920,
                1080,
                69.0,
                ViewPlanParams(
                    tilt_min_rad=math.radians(lo),
                    tilt_max_rad=tilt,
                    standoff_max_m=2.0,
                    lifts_m=(0.0, LIFT_M),
                ),
                "camera heights 0.20 and 1.55 m",
                lift_m=LIFT_M,
            )
            for lo in (-10.0, -30.0)
        ),
    ]


def optics_part(world_name: str, cp: CoverageParams) -> list[dict[str, Any]]:
    from sim.world import load_world

    world = load_world(world_name)
    spec = TurtleBot3Spec.by_name(world.robot.model)
    faces = true_faces(world)
    rows = []
    for s in setups():
        mount = spec.with_mast(s.mast_m).inspection_mount
        T_base_cam = mount.T_base_cam()
        K = CameraIntrinsics.from_hfov(s.width, s.height, math.radians(s.hfov_deg))
        plans, plan_s, shapes = plan_faces(faces, K, T_base_cam, s.plan, cp)
        covs = [
            face_coverage(f, plan_views_as_captures(p, K, T_base_cam), cp)
            for f, p in zip(faces, plans)
        ]
        total = summarise(covs)
        bands = [_imaged_band(f, c) for f, c in zip(faces, covs)]
        rows.append(
            {
                "setup": s.name,
                "note": s.note,
                "mast_m": s.mast_m,
                "lift_m": s.lift_m,
                "camera_z_m": round(mount.z_m, 3),
                "views": int(sum(len(p.views) for p in plans)),
                "poses": int(sum(len(p.poses()) for p in plans)),
                "reach_top_m_median": round(
                    float(np.median([p.unreachable_above_m for p in plans])), 2
                ),
                "imaged_band_m_median": [
                    round(float(np.median([b[0] for b in bands])), 2),
                    round(float(np.median([b[1] for b in bands])), 2),
                ],
                "face_height_m_median": round(float(np.median([f.height_m for f in faces])), 2),
                "plan_ms_per_shape": round(1e3 * plan_s / max(1, shapes), 1),
                "face_shapes": shapes,
                **total,
            }
        )
    return rows


def plan_faces(
    faces: list[FaceSurface],
    K: CameraIntrinsics,
    T_base_cam: np.ndarray,
    params: ViewPlanParams,
    cp: CoverageParams,
) -> tuple[list[ViewPlan], float, int]:
    """``plan_face`` for every face, planned once per face shape (width, bottom, top): with no
    obstacles a plan depends on the face only through its shape, so each face gets its shape's
    plan moved rigidly onto it (poses turned and shifted with the face; stand-off, lateral offset
    and tilt kept). Returns the plans, the seconds spent planning and the number of shapes."""
    by_shape: dict[tuple[float, float, float], ViewPlan] = {}
    t0 = time.perf_counter()
    for f in faces:
        key = (round(f.width_m, 6), round(f.z0_m, 6), round(f.z1_m, 6))
        if key not in by_shape:
            canonical = FaceSurface("shape", 0, (0.0, 0.0), (1.0, 0.0), *key)
            by_shape[key] = plan_face(canonical, K, T_base_cam, params, cp)
    plan_s = time.perf_counter() - t0
    plans = []
    for f in faces:
        plan = by_shape[(round(f.width_m, 6), round(f.z0_m, 6), round(f.z1_m, 6))]
        th = math.atan2(f.normal_xy[1], f.normal_xy[0])
        c, s_ = math.cos(th), math.sin(th)
        cx, cy = f.center_xy
        views = tuple(
            replace(
                v,
                x=cx + c * v.x - s_ * v.y,
                y=cy + s_ * v.x + c * v.y,
                yaw=math.remainder(v.yaw + th, math.tau),
            )
            for v in plan.views
        )
        plans.append(replace(plan, column=f.column, face=f.face, views=views))
    return plans, plan_s, len(by_shape)


def plan_figures(folder: Path) -> dict[str, Any]:
    """What a run's view plans assumed against the truth, and its time against a bound.

    ``height_sources``: planned faces per height source; ``planned_top_m``: the planned faces'
    tops (median, min, max) beside ``true_top_m`` (the true faces' tops, median); and
    ``bound_s``: the fastest open tour from the start through the base poses of the images
    taken, at the robot's top speed and turn rate (``executive.evaluation.tables``), plus the
    head's travel up to each image's tilt and back to level at its speed limit, plus a camera
    lift's travel between the images (their ``lift_m``) at its speed: what no mission taking
    those images standing can beat. Map-frame poses; seconds of mission time."""
    from executive.evaluation.tables import kinematic_lower_bound
    from executive.io.summary import MissionSummary
    from executive.report.coverage import read_records
    from robots.spec import CameraLift, TiltHead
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
    # a camera lift's travel between the images in the order taken, at its speed limit
    lifts = [0.0] + [float(r.get("lift_m") or 0.0) for r in records]
    lift_s = float(np.abs(np.diff(lifts)).sum()) / CameraLift().max_speed_mps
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
        "bound_s": round(float(drive["time_s"]) + tilt_s + lift_s, 1),
        "bound_drive_s": round(float(drive["time_s"]), 1),
        "bound_tilt_s": round(tilt_s, 1),
        "bound_lift_s": round(lift_s, 1),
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
                "run": _folder_name(folder),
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
        "Faces run from the floor to the underside of the cap beam. " + _camera_sentence(optics),
        "",
        "## What the optics allow (planned views, scored by the coverage model)",
        "",
        "| set-up | camera height | views | poses | face area covered | worst face "
        "| faces >= 95 % | bottom metre at fine GSD | imaged from-to (median) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in optics:
        lines.append(
            f"| {r['setup']} | {_camera_z(r)} | {r['views']} | {r['poses']} "
            f"| {100 * r['covered_area_share']:.1f} % | {100 * r['covered_min']:.1f} % "
            f"| {r['faces_at_95']} of {r['faces']} | {100 * r['fine_covered_mean']:.1f} % "
            f"| {_band(r)} of {r['face_height_m_median']} m |"
        )
    lines += [
        "",
        "'imaged from-to' is the lowest and highest height of the face the planned views image "
        "at the target GSD and view angle; outside it no allowed stand-off and tilt does: the "
        "optics' limit from the camera's height, not a planning failure. A raised camera loses "
        "the bottom of the face unless its head also tilts down. " + _mast_verdict(optics, cp),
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
                f"| {_run_name(r)} | {r['world']} | {r['images']} "
                f"| {100 * r['covered_area_share']:.1f} % "
                f"| {100 * r['covered_min']:.1f} % | {100 * r['fine_covered_mean']:.1f} % "
                f"| {r['faces_at_95']} of {r['faces']} |"
            )
        lines += [
            "",
            "What each run's view plans took the faces' height to be (and from where), against the "
            "true faces' top, and its mission time against a bound: the fastest tour through the "
            "base poses of the images it took at the robot's top speed and turn rate, plus the "
            "tilt head's travel to each image's tilt and back at 1 rad/s and a camera lift's "
            "between the images at 0.2 m/s.",
            "",
            "| run | outcome | planned faces by height source | planned top (median, min-max) "
            "| true top | mission time | bound (drive + tilt + lift) | wall time |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in runs:
            src = ", ".join(f"{k}: {v}" for k, v in sorted(r["height_sources"].items())) or "-"
            top = r["planned_top_m"]
            top_s = "-" if top is None else f"{top[0]:.2f} m ({top[1]:.2f}-{top[2]:.2f})"
            sim_t = r["sim_time_s"]
            ratio = f" ({sim_t / r['bound_s']:.1f}x)" if sim_t and r["bound_s"] else ""
            lines.append(
                f"| {_run_name(r)} | {r['outcome']} | {src} | {top_s} | {r['true_top_m']} m "
                f"| {_secs(sim_t)}{ratio} | {r['bound_s']:.0f} s ({r['bound_drive_s']:.0f} + "
                f"{r['bound_tilt_s']:.0f} + {r.get('bound_lift_s', 0.0):.0f}) "
                f"| {_secs(r['wall_time_s'])} |"
            )
        lines += [
            "",
            "Mission and bound times are simulated seconds. Wall time is the run's own, on a "
            "2-core machine shared with other jobs: it measures the load, not the mission.",
        ]
        kept = sorted({str(r["scored_at"]) for r in runs if r.get("scored_at")})
        if kept:
            lines += [
                "",
                "Runs marked * are carried over from the published result (`--keep-runs`): "
                f"scored at commit {', '.join(f'`{c}`' for c in kept)}; their folders are no "
                "longer here to score again.",
            ]
    return "\n".join(lines)


def _imaged_band(face: FaceSurface, cov: FaceCoverage) -> tuple[float, float]:
    """Lowest and highest height (m) of ``face`` that ``cov`` images at the target GSD (the
    bottom of its lowest and the top of its highest row of cells); (0, 0) when none."""
    rows = np.flatnonzero(cov.mask.any(axis=1))
    if not len(rows):
        return 0.0, 0.0
    dz = face.height_m / cov.mask.shape[0]
    return float(face.z0_m + rows.min() * dz), float(face.z0_m + (rows.max() + 1) * dz)


def _band(r: dict[str, Any]) -> str:
    band = r.get("imaged_band_m_median")
    if band is None:  # a result from before the band was measured
        return f"0-{r['reach_top_m_median']}"
    return f"{band[0]:.2f}-{band[1]:.2f}"


def _camera_sentence(optics: list[dict]) -> str:
    """Where the camera sits in the set-ups of the table."""
    base = min((float(r.get("camera_z_m", 0.2)) for r in optics), default=0.2)
    masts = sorted({float(r.get("mast_m", 0.0)) for r in optics} - {0.0})
    out = f"The camera sits {base:.2f} m above the floor (TurtleBot3 mount)"
    if masts:
        out += (
            "; the mast set-ups raise it by "
            + ", ".join(f"{m:g}" for m in masts)
            + f" m (to {', '.join(f'{base + m:.2f}' for m in masts)} m)"
        )
    return out + "."


def _camera_z(r: dict[str, Any]) -> str:
    """The camera's height in a set-up: a range on a lift."""
    z, lift = float(r.get("camera_z_m", 0.2)), float(r.get("lift_m", 0.0))
    return f"{z:.2f}-{z + lift:.2f} m" if lift else f"{z:.2f} m"


def _mast_verdict(optics: list[dict], cp: CoverageParams) -> str:
    """Which fixed camera first reaches 95 % of the face area (the lowest that does), and which
    set-ups meet both targets on every face (area and the fine bottom band)."""
    fixed = [r for r in optics if not r.get("lift_m")]
    ok = [r for r in fixed if r["covered_area_share"] >= 0.95]
    if not ok:
        out = "No fixed camera here images 95 % of the face area."
    else:
        best = min(ok, key=lambda r: (float(r.get("camera_z_m", 0.2)), r["views"]))
        out = (
            f"The lowest fixed camera that images >= 95 % of the face area at "
            f"{cp.target_gsd_m * 1e3:g} mm/px is '{best['setup']}' "
            f"({100 * best['covered_area_share']:.1f} %, camera "
            f"{best.get('camera_z_m', 0.2):.2f} m up)."
        )
    both = [
        r["setup"]
        for r in optics
        if r["faces"] and r["faces_at_95"] == r["faces"] and r["faces_fine_at_95"] == r["faces"]
    ]
    return out + (
        " Every face at >= 95 % *and* its bottom "
        f"{cp.fine_height_m:g} m at >= 95 % at {cp.fine_gsd_m * 1e3:g} mm/px: "
        + (", ".join(f"'{n}'" for n in both) if both else "no set-up")
        + "."
    )


def kept_runs(path: Path, scored: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The run rows of a published result (``path``, its json) not scored again in ``scored``,
    each marked with the commit it was scored at (``scored_at``)."""
    import json

    if not path.is_file():
        return []
    data = json.loads(path.read_text())
    commit = (data.get("provenance") or {}).get("commit")
    names = {r["run"] for r in scored}
    out = []
    for r in data.get("runs") or []:
        if r.get("run") in names:
            continue
        out.append({**r, "scored_at": r.get("scored_at") or commit})
    return out


def _folder_name(folder: Path) -> str:
    """A run folder's name in the tables: an eval attempt with its campaign's
    (``campaign/attempt-2``), any other folder by its own."""
    folder = Path(folder)
    if folder.name.startswith("attempt-") and len(folder.parents) >= 3:
        return f"{folder.parents[2].name}/{folder.name}"
    return folder.name


def _run_name(r: dict[str, Any]) -> str:
    return f"{r['run']} *" if r.get("scored_at") else str(r["run"])


def _secs(v: Any) -> str:
    return "-" if v is None else f"{float(v):.0f} s"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", default="viaduct_6")
    ap.add_argument("--runs", nargs="*", type=Path, default=[], help="run folders to score")
    ap.add_argument("--out-name", default="coverage", help="docs/results/<name>.json/.md")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument(
        "--keep-runs",
        action="store_true",
        help="keep the published json's run rows (those not scored again here)",
    )
    args = ap.parse_args(argv)
    cp = CoverageParams()
    optics = optics_part(args.world, cp)
    runs = runs_part(list(args.runs), cp)
    if args.keep_runs:
        from executive.io.provenance import RESULTS

        runs = kept_runs(RESULTS / f"{args.out_name}.json", runs) + runs
    body = markdown(args.world, cp, optics, runs)
    print(body)
    if not args.no_write:
        data = {"provenance": provenance(), "world": args.world, "optics": optics, "runs": runs}
        j, m = write_result(args.out_name, data, "Inspection coverage", body)
        print(f"wrote {j} and {m}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
