"""The capture store: images written atomically and never overwritten, one fsynced JSON line per
image in ``captures.jsonl``, resume of an interrupted mission (torn last line cut, images without a
record moved aside), and a clear stop (``StorageError``) on a full disk.

Layout (DESIGN.md): ``DIR/images/C03/f1_002.png`` and ``DIR/captures.jsonl``. The atomic writers
live in ``executive.io.atomic``; ``write_json_atomic`` and ``write_bytes_exclusive`` are re-exported
here for the callers that import them from the store.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from executive.io.atomic import (
    TMP_RE,
    AppendLog,
    StorageError,
    fsync_dir,
    json_safe,
    read_jsonl,
    repair_tail,
    write_bytes_exclusive,
    write_json_atomic,
)
from executive.mission.run_folder import remove_leftover_tmp

__all__ = [
    "CaptureStore",
    "CaptureStoreError",
    "StorageError",
    "StoredCapture",
    "read_captures",
    "read_jsonl",
    "write_bytes_exclusive",
    "write_json_atomic",
]


CaptureStoreError = StorageError
"""The store cannot write (full disk, permissions); the message says what and where. (The name
the store's callers know; every run-folder writer raises the same ``StorageError``.)"""

ORPHANS_DIR = "orphans"
"""Where resume moves images that have no ``captures.jsonl`` record (same relative paths)."""


@dataclass(frozen=True)
class StoredCapture:
    image: str
    """Path relative to the output folder."""
    record: dict[str, Any]


read_captures = read_jsonl
"""Records of a ``captures.jsonl``."""


class CaptureStore:
    """Stores accepted images and their metadata under ``out_dir``.

    With ``resume=True`` an existing store is continued: a torn last line of ``captures.jsonl``
    is cut, images without a record are moved to ``orphans/`` and temporary files removed (counted
    in ``repairs``), numbering goes on after the images already there, and ``done_faces()`` tells
    which faces need no more images."""

    @staticmethod
    def check_folder(out_dir: str | os.PathLike, resume: bool = False) -> None:
        """Raise the error ``CaptureStore(out_dir, resume)`` would raise, without creating anything."""
        out = Path(out_dir)
        log = out / "captures.jsonl"
        if resume and not out.is_dir():
            raise FileNotFoundError(f"--resume: no such mission folder: {out}")
        if not resume and log.exists() and log.stat().st_size > 0:
            raise FileExistsError(
                f"{log} already holds captures; use another --out or --resume {out}"
            )
        if out.exists() and not out.is_dir():
            raise NotADirectoryError(f"--out {out}: not a folder")

    def __init__(self, out_dir: str | os.PathLike, resume: bool = False) -> None:
        self.out_dir = Path(out_dir)
        self.images_dir = self.out_dir / "images"
        self.log_path = self.out_dir / "captures.jsonl"
        self.check_folder(out_dir, resume)
        try:
            self.images_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StorageError.from_os(exc, self.images_dir, "create") from None
        self.repairs = {"captures_cut_bytes": 0, "orphan_images": 0, "tmp_files": 0}
        """What resume found left by a kill and put right."""
        self.previous: list[dict[str, Any]] = []
        if resume:
            self.repairs["captures_cut_bytes"] = repair_tail(self.log_path)
            self.previous = read_captures(self.log_path)
            self.repairs["tmp_files"] = remove_leftover_tmp(self.images_dir)
            self.repairs["orphan_images"] = self._move_orphans()
        self.records: list[dict[str, Any]] = []
        self._log = AppendLog(self.log_path, fsync_each=True)

    # --- resume -----------------------------------------------------------------------------------
    def _move_orphans(self) -> int:
        """Move images that no record names (written, then killed before their line was
        appended) to ``orphans/`` under the same relative path: the folder's images and its
        ``captures.jsonl`` agree again, and nothing taken is deleted. Returns the count."""
        known = {os.path.normpath(str(r.get("image", ""))) for r in self.previous}
        moved = 0
        for p in sorted(self.images_dir.rglob("*")):
            if not p.is_file() or TMP_RE.match(p.name):
                continue
            rel = p.relative_to(self.out_dir)
            if os.path.normpath(str(rel)) in known:
                continue
            dest = self.out_dir / ORPHANS_DIR / rel
            k = 1
            while dest.exists():  # an earlier resume moved one of the same name
                dest = dest.with_name(f"{p.stem}.{k}{p.suffix}")
                k += 1
            try:
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(p, dest)
            except OSError as exc:
                raise StorageError.from_os(exc, dest, "move an orphan image to") from None
            fsync_dir(dest.parent)
            moved += 1
        return moved

    def done_faces(self, images_per_face: int) -> list[dict[str, Any]]:
        """Faces of the previous run with at least ``images_per_face`` images: dicts with
        ``column``, ``face``, ``goal`` (map frame), ``column_xy``."""
        groups: dict[tuple[int, int], list[dict[str, Any]]] = defaultdict(list)
        for r in self.previous:
            groups[(int(r["column"]), int(r["face"]))].append(r)
        out = []
        for (col, face), recs in groups.items():
            if len(recs) >= images_per_face:
                last = recs[-1]
                out.append(
                    {
                        "column": col,
                        "face": face,
                        "goal": last.get("goal"),
                        "column_xy": last.get("column_xy"),
                    }
                )
        return out

    # --- writing ----------------------------------------------------------------------------------
    def _next_path(self, column: int, face: int) -> tuple[Path, str]:
        folder = self.images_dir / f"C{column:02d}"
        try:
            folder.mkdir(exist_ok=True)
        except OSError as exc:
            raise StorageError.from_os(exc, folder, "create") from None
        i = 0
        while True:
            rel = f"images/C{column:02d}/f{face}_{i:03d}.png"
            p = self.out_dir / rel
            if not p.exists():
                return p, rel
            i += 1

    def save(self, rgb: np.ndarray, meta: dict[str, Any]) -> StoredCapture:
        """Write one image (RGB uint8) and append its metadata line; returns the record.
        Raises StorageError (and leaves nothing half-written) when the disk is full or the folder
        not writable."""
        column, face = int(meta["column"]), int(meta["face"])
        ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
        if not ok:
            raise RuntimeError(f"PNG encoding of an image of C{column:02d} f{face} failed")
        for _ in range(100):
            path, rel = self._next_path(column, face)
            try:
                write_bytes_exclusive(path, buf.tobytes())
                break
            except FileExistsError:
                continue  # someone took the name in the meantime: take the next
            except OSError as exc:
                raise StorageError.from_os(exc, path) from None
        record = {"image": rel, **json_safe(meta)}
        try:
            self._log.append(json.dumps(record, separators=(",", ":")))
        except StorageError:
            try:  # no record, no image: the folder stays consistent
                os.unlink(path)
            except OSError:
                pass
            raise
        self.records.append(record)
        return StoredCapture(rel, record)

    def all_records(self) -> Iterator[dict[str, Any]]:
        yield from self.previous
        yield from self.records

    def close(self) -> None:
        self._log.close()
