"""``summary.json``, the last file of a run folder, as a typed dataclass.

The JSON is a contract (DESIGN.md "Mission outputs", docs/run-folder.md): every key keeps its
name, and the dataclass has one field per key, in the order the file lists them. The runner
fills a ``MissionSummary``; the readers (evaluation, report, replay, benchmarks) get one back from
``MissionSummary.read`` and use its attributes, so a misspelt key is a mypy error instead of a
silent ``None``.

Older summaries read back: keys they lack take their defaults (``None``: not recorded), the
outcome ``disk_full`` reads as ``storage_error``, and keys this version does not know are kept
in ``extra`` and written out again, so reading and writing a summary loses nothing.
"""

from __future__ import annotations

import dataclasses
import json
import os
import types
import typing
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, TypedDict

from executive.io.atomic import json_safe, write_json_atomic


class SummaryError(ValueError):
    """A ``summary.json`` that cannot be read: one line naming the file and the key."""


class Outcome(StrEnum):
    """How a mission ended (docs/run-folder.md "How a mission ends"); the exit code is
    ``EXIT_CODES[outcome]``."""

    COMPLETED = "completed"
    FAILED = "failed"
    TIMEOUT = "timeout"
    STORAGE_ERROR = "storage_error"
    ERROR = "error"
    INTERRUPTED = "interrupted"


EXIT_CODES: dict[Outcome, int] = {
    Outcome.COMPLETED: 0,
    Outcome.FAILED: 1,
    Outcome.TIMEOUT: 1,
    Outcome.STORAGE_ERROR: 3,
    Outcome.ERROR: 4,
    Outcome.INTERRUPTED: 130,
}
"""Exit code of ``bridge-inspect run`` per outcome (DESIGN.md)."""

OLD_OUTCOMES = {"disk_full": Outcome.STORAGE_ERROR}
"""Outcomes that summaries written before the storage-error contract use."""


class StorageErrorRecord(TypedDict):
    """``storage_error``: what failed to be written (``file`` relative to the run folder)."""

    errno: int | None
    code: str
    file: str | None
    message: str


class SegmentRecord(TypedDict):
    """One entry of ``previous_segments``: an earlier segment of a resumed mission."""

    segment: int
    outcome: str | None
    sim_time_s: float | None
    images: int | None
    summary: str


class ResumeRepairs(TypedDict, total=False):
    """``resume_repairs``: what a resumed segment put right (bytes cut, files moved or removed)."""

    captures_cut_bytes: int
    ticks_cut_bytes: int
    orphan_images: int
    tmp_files: int


class SkipReason(TypedDict):
    """One entry of ``faces_skipped_reasons``."""

    column: int
    face: int
    reason: str


class ColumnRecord(TypedDict, total=False):
    """One mapped column of ``columns`` (map frame; metres, radians). ``goals`` holds
    ``[face, x, y, yaw, valid]`` per face."""

    id: int
    center_xy: list[float]
    size: list[float]
    yaw_rad: float
    n_points: int
    goals: list[list[Any]]


class TrueColumn(TypedDict):
    """One column of the simulated world (``true_columns``, world frame; metres, radians)."""

    id: str
    x: float
    y: float
    width: float
    depth: float
    yaw_rad: float


class SegmentationRecord(TypedDict, total=False):
    """``segmentation``: the label confusion (rows truth, columns prediction) over ``frames``."""

    confusion: list[list[int]]
    frames: int


Face = tuple[int, int]
"""(column id, face index 0-3)."""

NULLABLE = frozenset(
    {
        "world",
        "world_file",
        "tree",
        "seed",
        "standoff_m",
        "robot",
        "segmenter",
        "faults",
        "outcome",
        "start_pose_world",
        "map_to_world",
        "sim_time_s",
        "wall_time_s",
        "columns_mapped",
        "faces_captured",
        "collisions",
    }
)
"""Keys written even when unknown (as ``null``): DESIGN.md's keys and the run's set-up. Every
other key is left out while it is ``None``."""

MINIMAL_KEYS = (
    "world",
    "tree",
    "seed",
    "standoff_m",
    "outcome",
    "message",
    "storage_error",
    "segment",
    "sim_time_s",
    "wall_time_s",
    "columns_mapped",
    "faces_captured",
    "collisions",
    "images",
    "not_written",
)
"""What a summary keeps when the full one does not fit on the disk (DESIGN.md's keys and why)."""


@dataclass
class MissionSummary:
    """``summary.json``: how one segment of a mission went. Times are seconds, poses
    ``[x, y, yaw]`` in metres and radians."""

    world: str | None = None
    """World name (sim; null on a robot)."""
    world_file: str | None = None
    """The world file the sim loaded."""
    tree: str | None = None
    """The mission tree file."""
    seed: int | None = None
    """Simulation seed."""
    standoff_m: float | None = None
    """Face stand-off distance."""
    robot: str | None = None
    """Robot kind (``sim``, ``ros2``)."""
    segmenter: str | None = None
    """Segmentation kind (``model``, ``oracle``, ``none``)."""
    faults: str | None = None
    """Fault injection spec of the run (sim)."""
    outcome: Outcome | None = None
    """How the segment ended (docs/run-folder.md "How a mission ends")."""
    message: str | None = None
    """One line: why the mission ended when it did not complete."""
    storage_error: StorageErrorRecord | None = None
    """``{errno, code, file, message}`` of the write that failed (outcome ``storage_error``)."""
    segment: int = 1
    """1 for the first segment, one more per ``--resume``."""
    previous_segments: list[SegmentRecord] | None = None
    """``{segment, outcome, sim_time_s, images, summary}`` per earlier segment (resume)."""
    resume_repairs: ResumeRepairs | None = None
    """What the resume put right: ``captures_cut_bytes``, ``ticks_cut_bytes``,
    ``orphan_images``, ``tmp_files``."""
    start_pose_world: list[float] | None = None
    """The robot's true start pose (sim; null on a robot)."""
    map_to_world: list[float] | None = None
    """The map frame's pose in the world (sim)."""
    resumed_faces: int | None = None
    """Faces a resumed segment found done already."""
    sim_time_s: float | None = None
    """Robot time at the end of the segment."""
    collisions: int | None = None
    """Collisions the robot counted (sim)."""
    collision_events: list[dict[str, Any]] | None = None
    """Each collision's onset (sim), oldest first: ``t``, ``tick``, ``body`` (``column C3``,
    ``clutter 2 (box, nonbridge)``, ``wall`` ...), ``pose_world``, ``contact_xy`` (world),
    ``depth_m``, ``cmd`` and ``velocity`` ``[v, w]``, the running leaf (``node``, ``leaf``),
    ``tracking``, the believed ``pose`` (map) and ``grid_cost`` (the mission grid's cost at the
    contact point; null without a grid)."""
    robot_error: str | None = None
    """The robot's clock or collision count could not be read."""
    wall_time_s: float | None = None
    """Wall-clock time of the segment."""
    robot_stats: dict[str, Any] | None = None
    """What the robot counted (frames, dropped messages ...), or ``{"error": ...}``."""
    images: int | None = None
    """Images in the folder, every segment."""
    images_this_segment: int | None = None
    """Images this segment took."""
    columns_mapped: int | None = None
    """Columns in the map at the end."""
    faces_captured: int | None = None
    """Faces done (enough images)."""
    faces_skipped: list[Face] | None = None
    """Faces the mission gave up on, ``[column, face]``."""
    faces_done: list[Face] | None = None
    """Faces done, ``[column, face]``."""
    faces_reopened: list[Face] | None = None
    """Faces opened again after the map changed under them."""
    faces_with_images: list[Face] | None = None
    """Faces with at least one image in the folder (every segment)."""
    nav_failures: int | None = None
    """Navigation failures in all."""
    nav_failures_by_kind: dict[str, int] | None = None
    """Navigation failures per ``NavError`` code."""
    faces_skipped_reasons: list[SkipReason] | None = None
    """``{column, face, reason}`` per skipped face (the ``NavError`` code or why)."""
    view_plans: list[dict[str, Any]] | None = None
    """Per planned face, what its view plan promised and what it could not reach
    (``behaviors.viewing.plan_record``)."""
    perception_errors: int | None = None
    """Frames whose perception raised and was skipped."""
    slam: dict[str, int] | None = None
    """SLAM counters: frames, lost, relocalised, BA runs, loop closures."""
    ticks: int | None = None
    """Tree ticks of the segment."""
    timeline: list[dict[str, Any]] | None = None
    """Mission events ``{"t", "kind", "text"}``."""
    path: list[list[float]] | None = None
    """The robot's path, thinned to at most ~3000 points."""
    columns: list[ColumnRecord] | None = None
    """The mapped columns (map frame): ``id``, ``center_xy``, ``size``, ``yaw_rad``,
    ``n_points``, ``goals``."""
    map_error: str | None = None
    """``map.json`` failed for a reason other than the disk."""
    exports: list[str] | None = None
    """The map exports written (``map_points.ply``, ``occupancy.pgm`` ...)."""
    export_error: str | None = None
    """The map exports failed for a reason other than the disk."""
    trajectory_error: str | None = None
    """A trajectory or ``map_points.npy`` failed for a reason other than the disk."""
    time_budget: dict[str, Any] | None = None
    """Robot time per activity and face (``executive.mission.time_budget``)."""
    segmentation: SegmentationRecord | None = None
    """``{confusion, frames}``: label confusion (rows truth) over the frames seen (sim)."""
    timing_ms: dict[str, float] | None = None
    """Mean ms per frame: ``segmentation_ms``, ``slam_ms``."""
    true_columns: list[TrueColumn] | None = None
    """The world's columns ``{id, x, y, width, depth, yaw_rad}`` (sim, world frame)."""
    ticks_error: str | None = None
    """``ticks.jsonl`` could not be closed for a reason other than the disk."""
    captures_error: str | None = None
    """``captures.jsonl`` could not be closed for a reason other than the disk."""
    not_written: list[str] | None = None
    """Final outputs that could not be written."""
    minimal: bool = False
    """Only ``MINIMAL_KEYS``: the full summary did not fit on the disk."""
    report: str | None = None
    """The report's path (in the summary ``run_mission`` returns; the file is written first)."""
    report_error: str | None = None
    """The report failed (the data is on disk; ``bridge-inspect report DIR`` retries)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Keys this version does not know (a newer or hand-written summary), kept as read."""

    # --- writing -------------------------------------------------------------------------------
    def to_json(self, minimal: bool = False) -> dict[str, Any]:
        """The JSON object, keys as documented; ``minimal``: only ``MINIMAL_KEYS``."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name == "extra":
                continue
            value = getattr(self, f.name)
            if value is None and f.name not in NULLABLE:
                continue
            if f.name == "minimal" and not value:
                continue
            out[f.name] = value.value if isinstance(value, Outcome) else value
        for key, value in self.extra.items():
            out.setdefault(key, value)
        if minimal:
            out = {k: out[k] for k in MINIMAL_KEYS if k in out}
            out["minimal"] = True
        return json_safe(out)

    def write(self, path: str | os.PathLike[str], minimal: bool = False) -> None:
        """Write atomically (``executive.io.atomic``): a reader sees the old file or this one."""
        write_json_atomic(path, self.to_json(minimal=minimal))

    def exit_code(self) -> int:
        """``bridge-inspect run``'s exit code for this outcome (1 when there is none)."""
        return EXIT_CODES.get(self.outcome, 1) if self.outcome is not None else 1

    # --- reading -------------------------------------------------------------------------------
    @classmethod
    def from_json(cls, obj: Any, source: str = "summary.json") -> MissionSummary:
        """The summary of a JSON object; ``source`` names it in errors. Raises SummaryError
        for a value of the wrong type or an unknown outcome."""
        if not isinstance(obj, dict):
            raise SummaryError(f"{source}: not a JSON object")
        known = _field_kinds()
        kwargs: dict[str, Any] = {}
        extra: dict[str, Any] = {}
        for key, value in obj.items():
            if key not in known or key == "extra":
                extra[key] = value
                continue
            kwargs[key] = _parse(key, value, known[key], source)
        return cls(**kwargs, extra=extra)

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> MissionSummary:
        """Read ``summary.json`` (FileNotFoundError when absent, SummaryError when unreadable)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise FileNotFoundError(f"{p}: no summary.json") from None
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SummaryError(f"{p}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
        return cls.from_json(obj, str(p))


_KINDS: dict[str, type] | None = None


def _field_kinds() -> dict[str, type]:
    """Per field, the JSON type its value must have (``object`` when anything goes; ``tuple``
    for a list of faces, which reads back as ``(column, face)`` tuples)."""
    global _KINDS
    if _KINDS is None:
        hints = typing.get_type_hints(MissionSummary)
        _KINDS = {name: _json_kind(tp) for name, tp in hints.items()}
    return _KINDS


def _json_kind(tp: Any) -> type:
    if isinstance(tp, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        tp = args[0] if len(args) == 1 else object
    if tp == list[Face]:
        return tuple
    origin = typing.get_origin(tp) or tp
    if origin is Outcome:
        return Outcome
    if isinstance(origin, type) and issubclass(origin, dict):  # TypedDicts are dicts
        return dict
    if origin in (list, str, int, float, bool):
        return origin  # type: ignore[no-any-return]
    return object


def _parse(key: str, value: Any, kind: type, source: str) -> Any:
    if value is None:
        return None
    if kind is Outcome:
        if value in OLD_OUTCOMES:
            return OLD_OUTCOMES[value]
        try:
            return Outcome(value)
        except ValueError:
            names = ", ".join(o.value for o in Outcome)
            raise SummaryError(f"{source}: outcome {value!r} is not one of {names}") from None
    if kind is tuple:
        try:
            return [(int(c), int(f)) for c, f in value]
        except (TypeError, ValueError):
            raise SummaryError(f"{source}: {key} should hold [column, face] pairs") from None
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is not object and (
        not isinstance(value, kind) or (kind is int and isinstance(value, bool))
    ):
        raise SummaryError(f"{source}: {key} should be {kind.__name__}, not {value!r:.60}")
    return value
