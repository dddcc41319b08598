"""A run folder read as an inspector sees it: every face of every mapped column with its name,
its images, its coverage and what happened to it; the true columns the mission never mapped.

Faces are the mapped boxes' faces in the map frame (map.json, else summary.json's ``columns``),
from the floor to an estimated height: the top of the column's points (map.json ``height``),
else the deck soffit when known, else 3 m; the source is kept with the face. In the simulator
each mapped column is matched to the world's nearest true column (after ``map_to_world``) and
each of its faces to the true face whose outward normal is closest, so the page can give the
bridge's own column ids and the coverage scored against the true faces as well.

Faces are named by the compass bearing of their outward normal: map +x is the robot's start
heading, whose bearing is ``heading_deg`` (0 = north when not given). When the world gives the
deck's yaw, a face is also named along / across the bridge axis.
"""

from __future__ import annotations

import json
import math
import re
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics
from executive.io.summary import MissionSummary
from executive.report.coverage import read_records, true_faces
from mapping.coverage import (
    CaptureView,
    CoverageParams,
    FaceCoverage,
    FaceSurface,
    box_faces,
    camera_pose_on_floor,
    face_coverage,
    view_gsd,
)
from mapping.face_sheet import sight_blocked

DEFAULT_FACE_HEIGHT_M = 3.0
"""Face height when neither the column's points nor the deck soffit give one."""
COMPASS = ("N", "E", "S", "W")


@dataclass(frozen=True)
class MappedColumn:
    """One column box of the mission's map (map frame, metres, radians)."""

    id: int
    center_xy: tuple[float, float]
    size: tuple[float, float]
    yaw_rad: float
    points_top_m: float | None
    """Top of the column's points (map.json ``height``), None when the map does not say."""
    faces_done: tuple[int, ...] = ()


@dataclass(frozen=True)
class TrueColumn:
    """A column of the simulated world, its footprint centre given in the map frame."""

    id: str
    center_xy: tuple[float, float]
    """Map frame."""
    world_xy: tuple[float, float]
    size: tuple[float, float]
    yaw_rad: float
    """Map frame."""


@dataclass
class ImageInfo:
    """One image taken for a face, with the GSD and view angle it gives that face."""

    record: dict[str, Any]
    index: int
    """Position in captures.jsonl."""
    gsd_mm: float | None = None
    """Median GSD over the face cells the image shows (mm per pixel)."""
    view_angle_deg: float | None = None
    """Angle between the optical axis and the face's inward normal (0: straight on)."""


@dataclass
class FaceReport:
    """Everything the report says about one face of a mapped column."""

    column_id: int
    face: int
    column_name: str
    compass: str
    bearing_deg: float
    axis_label: str | None
    surface: FaceSurface
    """Map frame, estimated height."""
    height_source: str
    """Where the face height came from, in words (the sheet and the page say it)."""
    height_basis: str
    """The same in a word or two: ``points``, ``soffit``, ``assumed``."""
    status: str
    """``done``, ``skipped`` or ``open`` (the mission ended before it)."""
    reasons: list[str] = field(default_factory=list)
    images: list[ImageInfo] = field(default_factory=list)
    coverage: FaceCoverage | None = None
    """Against ``surface`` with the map-frame camera poses."""
    true_surface: FaceSurface | None = None
    """World frame (simulator only)."""
    true_coverage: FaceCoverage | None = None
    view_indices: list[int] = field(default_factory=list)
    """Records whose image shows this face at all (the mosaic's inputs)."""

    @property
    def key(self) -> str:
        return f"C{self.column_id:02d}_f{self.face}"

    @property
    def label(self) -> str:
        return self.compass + (f" ({self.axis_label})" if self.axis_label else "")


@dataclass
class InspectionRun:
    folder: Path
    summary: MissionSummary
    records: list[dict[str, Any]]
    columns: list[MappedColumn]
    faces: list[FaceReport]
    views_map: list[CaptureView | None]
    views_world: list[CaptureView | None]
    true_columns: list[TrueColumn]
    matches: dict[int, str]
    """Mapped column id -> true column id (simulator)."""
    unmatched_mapped: list[int]
    heading_deg: float
    heading_given: bool
    deck_yaw_map: float | None
    params: CoverageParams
    notes: list[str] = field(default_factory=list)

    @property
    def unmapped(self) -> list[TrueColumn]:
        hit = set(self.matches.values())
        return [t for t in self.true_columns if t.id not in hit]


def compass_name(normal_xy: tuple[float, float], heading_deg: float) -> tuple[str, float]:
    """N/E/S/W and the bearing (degrees clockwise from north) of a map-frame direction, map +x
    having the bearing ``heading_deg``."""
    a = math.degrees(math.atan2(normal_xy[1], normal_xy[0]))  # counter-clockwise from map +x
    bearing = (heading_deg - a) % 360.0
    return COMPASS[int(round(bearing / 90.0)) % 4], bearing


def axis_name(normal_xy: tuple[float, float], deck_yaw_rad: float) -> str:
    """The face's normal against the bridge axis (the deck's x axis, yaw in the same frame)."""
    a = math.atan2(normal_xy[1], normal_xy[0]) - deck_yaw_rad
    c, s = math.cos(a), math.sin(a)
    if abs(c) >= abs(s):
        return "along axis, +" if c > 0 else "along axis, −"
    return "across axis, left" if s > 0 else "across axis, right"


def parse_column_names(text: str) -> dict[int, str]:
    """A user's column ids: ``"1=P3,2=P4"`` (mission id = bridge id)."""
    out: dict[int, str] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        key, sep, name = item.partition("=")
        if not sep or not key.strip().isdigit() or not name.strip():
            raise ValueError(f"column ids: {item!r} is not MISSION_ID=NAME (e.g. 1=P3)")
        out[int(key)] = name.strip()
    return out


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None


def mapped_columns(folder: Path, summary: MissionSummary) -> list[MappedColumn]:
    """The boxes of map.json, else of summary.json's ``columns`` (both spellings of the keys)."""
    doc = _json(folder / "map.json")
    cols: list[Any] | None = (doc or {}).get("columns") if isinstance(doc, dict) else None
    if cols is None:
        cols = list(summary.columns or [])
    out = []
    for c in cols:
        center = c.get("center", c.get("center_xy"))
        yaw = c.get("yaw", c.get("yaw_rad", 0.0))
        height = c.get("height")
        out.append(
            MappedColumn(
                id=int(c["id"]),
                center_xy=(float(center[0]), float(center[1])),
                size=(float(c["size"][0]), float(c["size"][1])),
                yaw_rad=float(yaw),
                points_top_m=float(height) if height else None,
                faces_done=tuple(int(f) for f in c.get("faces_done", [])),
            )
        )
    return sorted(out, key=lambda m: m.id)


def world_to_map(m2w: Any, x: float, y: float, yaw: float = 0.0) -> tuple[float, float, float]:
    """A world-frame pose in the map frame, ``m2w`` being the map's pose in the world."""
    if not m2w:
        return x, y, yaw
    mx, my, myaw = (float(v) for v in m2w)
    dx, dy = x - mx, y - my
    c, s = math.cos(-myaw), math.sin(-myaw)
    return c * dx - s * dy, s * dx + c * dy, yaw - myaw


def _load_world(summary: MissionSummary) -> Any:
    """The simulated world of a sim run (None on a robot or when the file is gone)."""
    if not summary.true_columns:
        return None
    from sim.world import load_world

    for ref in (summary.world_file, summary.world):
        if ref:
            try:
                return load_world(ref)
            except Exception:
                continue
    return None


def _png_size(path: Path) -> tuple[int, int] | None:
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if head[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    w, h = struct.unpack(">II", head[16:24])
    return int(w), int(h)


def _intrinsics(rec: Mapping[str, Any], folder: Path, hfov_rad: float) -> CameraIntrinsics:
    k = rec.get("intrinsics")
    if k:
        return CameraIntrinsics(
            float(k["fx"]),
            float(k["fy"]),
            float(k["cx"]),
            float(k["cy"]),
            int(k["width"]),
            int(k["height"]),
        )
    w, h = _png_size(folder / str(rec.get("image", ""))) or (640, 480)
    return CameraIntrinsics.from_hfov(w, h, hfov_rad)


def _view(
    rec: Mapping[str, Any], T_key: str, pose_key: str, T_base_cam: np.ndarray, K: CameraIntrinsics
) -> CaptureView | None:
    T = rec.get(T_key)
    try:
        if T is not None:
            T_c = np.asarray(T, dtype=float).reshape(4, 4)
        elif rec.get(pose_key) is not None:
            x, y, yaw = (float(v) for v in rec[pose_key][:3])
            T_c = camera_pose_on_floor(x, y, yaw, T_base_cam, float(rec.get("tilt_rad") or 0.0))
        else:
            return None
    except (TypeError, ValueError):  # a damaged record: the image stays listed, unplaced
        return None
    if not np.isfinite(T_c).all():
        return None
    sharp = rec.get("sharp")
    return CaptureView(T_c, K, sharp=True if sharp is None else bool(sharp))


def _face_reasons(summary: MissionSummary) -> dict[tuple[int, int], list[str]]:
    """Why faces failed, from the timeline's navigation and skip events."""
    out: dict[tuple[int, int], list[str]] = {}
    nav = re.compile(r"C(\d+) f(\d+): (.+)")
    skip = re.compile(r"column (\d+) face (\d+) skipped(?:: (.+))?")
    for e in summary.timeline or []:
        text = str(e.get("text", ""))
        if e.get("kind") == "navigation" and (m := nav.match(text)):
            why = f"navigation failed at t = {float(e.get('t', 0)):.0f} s: {m.group(3)}"
        elif e.get("kind") == "skip" and (m := skip.match(text)):
            why = f"skipped at t = {float(e.get('t', 0)):.0f} s" + (
                f": {m.group(3)}" if m.group(3) else ""
            )
        else:
            continue
        out.setdefault((int(m.group(1)), int(m.group(2))), []).append(why)
    return out


def _match(mapped: list[MappedColumn], truth: list[TrueColumn]) -> dict[int, str]:
    """Mapped id -> true id, nearest centres first, each used once, within the larger of 1 m
    and the true column's longer side."""
    pairs = []
    for m in mapped:
        for t in truth:
            d = math.dist(m.center_xy, t.center_xy)
            if d <= max(1.0, max(t.size)):
                pairs.append((d, m.id, t.id))
    out: dict[int, str] = {}
    used: set[str] = set()
    for _, mid, tid in sorted(pairs):
        if mid not in out and tid not in used:
            out[mid] = tid
            used.add(tid)
    return out


def load_run(
    folder: str | Path,
    heading_deg: float | None = None,
    column_names: Mapping[int, str] | None = None,
    soffit_m: float | None = None,
    params: CoverageParams | None = None,
) -> InspectionRun:
    """Read a run folder (summary.json required; captures.jsonl, map.json optional)."""
    from robots.spec import TurtleBot3Spec

    d = Path(folder)
    if not (d / "summary.json").is_file():
        raise FileNotFoundError(f"{d / 'summary.json'}: no summary.json to report on")
    summary = MissionSummary.read(d / "summary.json")
    p = params or CoverageParams()
    records = read_records(d)
    world = _load_world(summary)
    notes: list[str] = []
    m2w = summary.map_to_world
    model = getattr(getattr(world, "robot", None), "model", None) or "burger"
    T_base_cam = TurtleBot3Spec.by_name(model).camera.T_base_cam()
    hfov = float(getattr(getattr(world, "camera", None), "hfov_rad", math.radians(60.0)))
    intr = [_intrinsics(r, d, hfov) for r in records]
    views_map = [_view(r, "T_map_cam", "pose", T_base_cam, k) for r, k in zip(records, intr)]
    views_world = [
        _view(r, "T_world_cam", "pose_world", T_base_cam, k) for r, k in zip(records, intr)
    ]

    truth = []
    for tc in summary.true_columns or []:
        x, y, yaw = world_to_map(m2w, tc["x"], tc["y"], tc.get("yaw_rad", 0.0))
        truth.append(
            TrueColumn(
                str(tc["id"]),
                (x, y),
                (float(tc["x"]), float(tc["y"])),
                (float(tc["width"]), float(tc["depth"])),
                yaw,
            )
        )
    columns = mapped_columns(d, summary)
    matches = _match(columns, truth)
    names = dict(column_names or {})
    deck_yaw_map = None
    soffit = soffit_m
    if world is not None:
        deck_yaw_map = float(world.deck.yaw_rad) - (float(m2w[2]) if m2w else 0.0)
        soffit = soffit if soffit is not None else float(world.deck.soffit)
    tfaces: dict[str, list[FaceSurface]] = {}
    if world is not None:
        for f in true_faces(world):
            tfaces.setdefault(str(f.column), []).append(f)
    myaw = float(m2w[2]) if m2w else 0.0
    heading = 0.0 if heading_deg is None else float(heading_deg)
    if heading_deg is None:
        notes.append(
            "Bearings take the robot's start heading (map +x) as north; give the true heading "
            "with --heading-deg."
        )

    done = set(summary.faces_done or [])
    skipped = set(summary.faces_skipped or [])
    reasons = _face_reasons(summary)
    faces: list[FaceReport] = []
    for col in columns:
        if col.points_top_m is not None:
            height, basis = col.points_top_m, "points"
            source = "column points' top (map.json)"
        elif soffit is not None:
            height, basis = soffit, "soffit"
            source = "deck soffit (" + ("given" if soffit_m is not None else "world file") + ")"
        else:
            height, basis = DEFAULT_FACE_HEIGHT_M, "assumed"
            source = f"assumed {DEFAULT_FACE_HEIGHT_M:g} m"
        tid = matches.get(col.id)
        cname = names.get(col.id) or tid or f"C{col.id:02d}"
        for surf in box_faces(col.id, col.center_xy, col.size, col.yaw_rad, height):
            compass, bearing = compass_name(surf.normal_xy, heading)
            key = (col.id, surf.face)
            status = (
                "done"
                if key in done or (not done and surf.face in col.faces_done)
                else "skipped"
                if key in skipped
                else "open"
            )
            fr = FaceReport(
                column_id=col.id,
                face=surf.face,
                column_name=cname,
                compass=compass,
                bearing_deg=bearing,
                axis_label=axis_name(surf.normal_xy, deck_yaw_map)
                if deck_yaw_map is not None
                else None,
                surface=surf,
                height_source=source,
                height_basis=basis,
                status=status,
                reasons=list(reasons.get(key, [])),
            )
            if tid is not None and tid in tfaces:
                n_map = np.array(surf.normal_xy)
                c, s = math.cos(myaw), math.sin(myaw)
                n_world = np.array([c * n_map[0] - s * n_map[1], s * n_map[0] + c * n_map[1]])
                fr.true_surface = max(tfaces[tid], key=lambda f: float(n_world @ f.normal_xy))
            others = [(o.center_xy, o.size, o.yaw_rad) for o in columns if o.id != col.id]
            _fill_coverage(fr, records, views_map, views_world, p, others)
            faces.append(fr)
    return InspectionRun(
        folder=d,
        summary=summary,
        records=records,
        columns=columns,
        faces=faces,
        views_map=views_map,
        views_world=views_world,
        true_columns=truth,
        matches=matches,
        unmatched_mapped=[c.id for c in columns if c.id not in matches] if truth else [],
        heading_deg=heading,
        heading_given=heading_deg is not None,
        deck_yaw_map=deck_yaw_map,
        params=p,
        notes=notes,
    )


def _fill_coverage(
    fr: FaceReport,
    records: list[dict[str, Any]],
    views_map: list[CaptureView | None],
    views_world: list[CaptureView | None],
    p: CoverageParams,
    blockers: list[tuple[tuple[float, float], tuple[float, float], float]],
) -> None:
    """Coverage of the face (estimated and, in sim, true; the coverage model's, which ignores
    other columns), the views that show it past the other mapped columns (``blockers``), and
    the GSD and view angle each of its own images gives it."""
    xyz, _ = fr.surface.cells(p.cell_m)
    for i, (rec, view) in enumerate(zip(records, views_map)):
        own = int(rec.get("column", -1)) == fr.column_id and int(rec.get("face", -1)) == fr.face
        info = ImageInfo(rec, i) if own else None
        if view is not None:
            vis, gsd, _ = view_gsd(xyz, fr.surface.normal_xy, view.T_cam, view.intrinsics)
            if vis.any() and blockers:
                vis &= ~sight_blocked(view.T_cam[:2, 3], xyz[:, :2], blockers)
            if vis.any():
                fr.view_indices.append(i)
                if info is not None:
                    info.gsd_mm = float(np.median(gsd[vis]) * 1e3)
                    axis = np.asarray(view.T_cam)[:3, 2]  # the optical axis against the normal
                    n = np.array([*fr.surface.normal_xy, 0.0])
                    cos_a = float(np.clip(-axis @ n, -1.0, 1.0))
                    info.view_angle_deg = math.degrees(math.acos(cos_a))
        if info is not None:
            fr.images.append(info)
    fr.coverage = face_coverage(fr.surface, [v for v in views_map if v is not None], p)
    if fr.true_surface is not None:
        fr.true_coverage = face_coverage(
            fr.true_surface, [v for v in views_world if v is not None], p
        )
