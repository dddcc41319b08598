"""Scoring a run folder's images against the true column faces of its simulated world.

Every image counts for every face it shows (an image taken for face 1 may show part of face 0).
The camera of an image is its record's ``T_world_cam`` (written since captures carry it: the
inspection camera's true pose for an inspection image, on a mast where there is one); older
records are placed from ``pose_world`` and the robot's inspection camera mount (the world's
robot: a mast the run was given on the command line is not in the world file), which is the
same pose for a camera fixed on a robot standing on the floor. Intrinsics come from the record, else from the
world's camera at the run's resolution.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics
from executive.io.atomic import read_jsonl
from executive.io.summary import MissionSummary
from mapping.coverage import (
    CaptureView,
    CoverageParams,
    FaceCoverage,
    FaceSurface,
    box_faces,
    camera_pose_on_floor,
    face_coverage,
    summarise,
)


def true_faces(world: Any) -> list[FaceSurface]:
    """The four faces of every column of a ``sim.world.World``, from the floor to the underside of
    what the column carries: a beam whose footprint holds the column's centre (a cap beam), else
    the deck soffit (or the column's own height if lower)."""
    faces: list[FaceSurface] = []
    for col in world.columns:
        top = min(float(col.height), float(world.deck.soffit))
        for beam in world.beams:
            if _in_rect(
                np.array([col.x, col.y]), beam.x, beam.y, beam.length, beam.width, beam.yaw_rad
            ):
                top = min(top, float(world.deck.soffit - beam.depth))
        for f in box_faces(col.id, (col.x, col.y), (col.width, col.depth), col.yaw_rad, col.height):
            faces.append(
                FaceSurface(f.column, f.face, f.center_xy, f.normal_xy, f.width_m, 0.0, top)
            )
    return faces


def _in_rect(p: np.ndarray, x: float, y: float, length: float, width: float, yaw: float) -> bool:
    c, s = math.cos(yaw), math.sin(yaw)
    d = p - np.array([x, y])
    along, across = d[0] * c + d[1] * s, -d[0] * s + d[1] * c
    return abs(along) <= length / 2 and abs(across) <= width / 2


def read_records(folder: Path) -> list[dict[str, Any]]:
    """captures.jsonl of a run folder (a torn last line from a kill is skipped)."""
    return read_jsonl(Path(folder) / "captures.jsonl")


def views_from_records(
    records: Iterable[dict[str, Any]],
    T_base_cam: np.ndarray,
    default_intrinsics: CameraIntrinsics,
) -> list[CaptureView]:
    """Camera poses (world frame) and intrinsics of the images; records without a world pose
    (a real robot) are left out."""
    views = []
    for r in records:
        T = r.get("T_world_cam")
        if T is not None:
            T_wc = np.asarray(T, dtype=float).reshape(4, 4)
        elif r.get("pose_world") is not None:
            x, y, yaw = (float(v) for v in r["pose_world"])
            T_wc = camera_pose_on_floor(x, y, yaw, T_base_cam, float(r.get("tilt_rad") or 0.0))
        else:
            continue
        k = r.get("intrinsics")
        K = (
            CameraIntrinsics(
                float(k["fx"]),
                float(k["fy"]),
                float(k["cx"]),
                float(k["cy"]),
                int(k["width"]),
                int(k["height"]),
            )
            if k
            else default_intrinsics
        )
        sharp = r.get("sharp")
        views.append(CaptureView(T_wc, K, sharp=True if sharp is None else bool(sharp)))
    return views


def score_faces(
    faces: Sequence[FaceSurface], views: Sequence[CaptureView], params: CoverageParams | None = None
) -> list[FaceCoverage]:
    return [face_coverage(f, views, params) for f in faces]


def score_run(folder: Path, params: CoverageParams | None = None) -> dict[str, Any]:
    """Coverage of every true face by a simulated run's images: per face and in total."""
    from robots.spec import TurtleBot3Spec
    from sim.world import load_world

    folder = Path(folder)
    summary_path = folder / "summary.json"
    if not summary_path.exists():
        raise FileNotFoundError(f"{summary_path}: no summary.json (not a run folder?)")
    summary = MissionSummary.read(summary_path)
    world_ref = summary.world_file or summary.world
    if not world_ref:
        raise ValueError(f"{summary_path}: no world (a robot run has no true faces to score)")
    world = load_world(world_ref)
    spec = TurtleBot3Spec.by_name(world.robot.model)
    records = read_records(folder)
    width = height = None
    for r in records:
        if r.get("intrinsics"):
            width, height = int(r["intrinsics"]["width"]), int(r["intrinsics"]["height"])
            break
    K = CameraIntrinsics.from_hfov(world.camera.width, world.camera.height, world.camera.hfov_rad)
    if width and height and (width, height) != (K.width, K.height):
        K = K.scaled(width, height)
    views = views_from_records(records, spec.T_base_inspection(), K)
    p = params or CoverageParams()
    covs = score_faces(true_faces(world), views, p)
    return {
        "run": folder.name,
        "world": world.name,
        "images": len(records),
        "params": {
            "target_gsd_mm": p.target_gsd_m * 1e3,
            "fine_gsd_mm": p.fine_gsd_m * 1e3,
            "fine_height_m": p.fine_height_m,
            "max_view_angle_deg": round(math.degrees(p.max_view_angle_rad), 2),
            "cell_m": p.cell_m,
        },
        "total": summarise(covs),
        "faces": [c.as_dict() for c in covs],
    }
