"""The run folder as a whole (docs/run-folder.md): checked writable before the robot starts, a
space reserve that lets ``summary.json`` be written on a full disk, the ``.tmp`` files a kill
leaves removed on resume, and the outputs of earlier segments kept under ``segments/<n>/``."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from executive.io.atomic import TMP_RE, StorageError, fsync_dir, write_bytes_atomic
from executive.io.summary import SegmentRecord

RESERVE_NAME = ".space_reserve"
RESERVE_BYTES = 1 << 20
"""Held on the disk for the whole mission and freed just before ``summary.json`` is written, so
that a disk filled by the images still takes the summary (a full summary is a few 100 kB)."""

SHARED = frozenset(
    {"images", "captures.jsonl", "ticks.jsonl", "config.yaml", "report.html", "segments", "orphans"}
)
"""What every segment of a mission adds to (or rebuilds from the whole folder, as the report):
everything else at the top level is what one segment wrote at its end (summary, map, map points,
trajectories, exports)."""


class RunFolder:
    """The output folder of one mission segment."""

    def __init__(self, path: Path, created: bool) -> None:
        self.path = path
        self.created = created
        """The folder did not exist before this segment (``abandon`` removes it again)."""
        self.tmp_removed = 0
        """Leftover temporary files removed on resume."""

    @classmethod
    def prepare(
        cls, path: str | os.PathLike, resume: bool = False, reserve_bytes: int = RESERVE_BYTES
    ) -> RunFolder:
        """Create the folder and prove it writable by writing the space reserve; on resume first
        remove what a killed segment left half-written. Raises StorageError (nothing started)."""
        p = Path(path)
        existed = p.is_dir()
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StorageError.from_os(exc, p, "create") from None
        folder = cls(p, created=not existed)
        try:
            if resume:
                folder.tmp_removed = remove_leftover_tmp(p)
            folder._reserve(reserve_bytes)
        except StorageError:
            folder.abandon()
            raise
        return folder

    @property
    def reserve_path(self) -> Path:
        return self.path / RESERVE_NAME

    def _reserve(self, n_bytes: int) -> None:
        if n_bytes <= 0:
            return
        try:
            if self.reserve_path.is_file() and self.reserve_path.stat().st_size == n_bytes:
                return  # left by a killed segment: still holds the space
            write_bytes_atomic(self.reserve_path, os.urandom(n_bytes))  # incompressible
        except OSError as exc:
            err = StorageError.from_os(exc, self.path)
            raise StorageError(err.errno, err.strerror, str(self.path), "write into") from None

    def release_reserve(self) -> None:
        """Free the reserved space (before the summary is written)."""
        try:
            os.unlink(self.reserve_path)
        except OSError:
            pass

    def abandon(self) -> None:
        """Undo ``prepare`` when the mission cannot start: the reserve goes, and the folder too
        when this segment created it and nothing else was put in it."""
        self.release_reserve()
        if self.created:
            try:
                self.path.rmdir()
            except OSError:
                pass

    # --- segments ---------------------------------------------------------------------------------
    def segment_outputs(self) -> list[str]:
        """Names of the top-level files the last segment wrote at its end (not ``SHARED``, not
        hidden), ``summary.json`` last."""
        names = sorted(
            p.name
            for p in self.path.iterdir()
            if p.is_file() and p.name not in SHARED and not p.name.startswith(".")
        )
        return sorted(names, key=lambda n: n == "summary.json")

    def archive_segment(self) -> dict[str, Any] | None:
        """On resume: move the outputs the previous segment wrote at its end
        (``segment_outputs``) into ``segments/<n>/`` (``n`` is that segment's number), so this
        segment's own cannot overwrite them; the summary goes last, so a folder there with a
        summary is complete. Returns the previous summary, or None when there was none."""
        present = self.segment_outputs()
        if not present:
            return None
        summary = _read_json(self.path / "summary.json")
        target = self.path / "segments" / str(self._segment_number(summary))
        try:
            target.mkdir(parents=True, exist_ok=True)
            for name in present:  # summary.json last
                os.replace(self.path / name, target / name)
        except OSError as exc:
            raise StorageError.from_os(exc, target, "move the last segment's outputs to") from None
        fsync_dir(target)
        fsync_dir(self.path)
        return summary

    def _segment_number(self, summary: dict[str, Any] | None) -> int:
        seg_dir = self.path / "segments"
        taken = sorted(int(d.name) for d in seg_dir.glob("*") if d.is_dir() and d.name.isdigit())
        for n in taken:  # a move a kill interrupted: finish it in the same place
            if not (seg_dir / str(n) / "summary.json").exists():
                return n
        recorded = summary.get("segment") if summary else None
        if isinstance(recorded, int) and recorded >= 1 and recorded not in taken:
            return recorded
        return max(taken, default=0) + 1

    def previous_segments(self) -> list[SegmentRecord]:
        """One line per archived segment: its number and the main figures of its summary."""
        out: list[SegmentRecord] = []
        seg_dir = self.path / "segments"
        for d in sorted(seg_dir.glob("*"), key=lambda d: (len(d.name), d.name)):
            s = _read_json(d / "summary.json") if d.name.isdigit() else None
            if s is None:
                continue
            out.append(
                {
                    "segment": int(d.name),
                    "outcome": s.get("outcome"),
                    "sim_time_s": s.get("sim_time_s"),
                    "images": s.get("images"),
                    "summary": f"segments/{d.name}/summary.json",
                }
            )
        return out


def remove_leftover_tmp(path: Path) -> int:
    """Delete the temporary files (``TMP_RE``) anywhere in the run folder: each is a write that a
    kill interrupted before its rename, so it never held anything complete. Returns the count."""
    n = 0
    for p in sorted(path.rglob(".*")):
        if p.is_file() and TMP_RE.match(p.name):
            try:
                p.unlink()
            except FileNotFoundError:
                continue
            except OSError as exc:
                raise StorageError.from_os(exc, p, "remove") from None
            n += 1
    return n


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None
