"""The capture store: images written atomically and never overwritten, one fsynced JSON line per
image in ``captures.jsonl``, resume of an interrupted mission, and a clear stop on a full disk.

Layout (DESIGN.md): ``DIR/images/C03/f1_002.png`` and ``DIR/captures.jsonl``.
"""

from __future__ import annotations

import errno
import json
import math
import os
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np


class CaptureStoreError(OSError):
    """The store cannot write (full disk, permissions); the message says what and where."""


@dataclass(frozen=True)
class StoredCapture:
    image: str
    """Path relative to the output folder."""
    record: dict[str, Any]


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes_exclusive(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, hard link) and fail if
    ``path`` exists: nothing half-written is ever visible and nothing is overwritten."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.link(tmp, path)  # raises FileExistsError instead of overwriting
    finally:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
    _fsync_dir(path.parent)


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """Records of a JSON-lines file (``captures.jsonl``, ``ticks.jsonl``); a torn last line (a
    crash mid-write) is ignored."""
    if not path.exists():
        return []
    out = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return out


read_captures = read_jsonl
"""Records of a ``captures.jsonl``."""


class CaptureStore:
    """Stores accepted images and their metadata under ``out_dir``.

    With ``resume=True`` an existing store is continued: numbering goes on after the images
    already there, and ``done_faces()`` tells which faces need no more images."""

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
            raise CaptureStoreError(
                exc.errno, f"cannot create {self.images_dir}: {exc.strerror}"
            ) from None
        self.previous = read_captures(self.log_path) if resume else []
        if resume:
            self._drop_torn_tail()
        self.records: list[dict[str, Any]] = []
        self._log = open(self.log_path, "a", encoding="utf-8")

    # --- resume -----------------------------------------------------------------------------------
    def _drop_torn_tail(self) -> None:
        """Cut a half-written last line so appends start on a clean line."""
        data = self.log_path.read_bytes() if self.log_path.exists() else b""
        if data and not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            with open(self.log_path, "r+b") as f:
                f.truncate(cut)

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
        folder.mkdir(exist_ok=True)
        i = 0
        while True:
            rel = f"images/C{column:02d}/f{face}_{i:03d}.png"
            p = self.out_dir / rel
            if not p.exists():
                return p, rel
            i += 1

    def save(self, rgb: np.ndarray, meta: dict[str, Any]) -> StoredCapture:
        """Write one image (RGB uint8) and append its metadata line; returns the record.
        Raises CaptureStoreError (and leaves nothing half-written) when the disk is full."""
        column, face = int(meta["column"]), int(meta["face"])
        ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
        if not ok:
            raise CaptureStoreError(errno.EIO, "PNG encoding failed")
        for _ in range(100):
            path, rel = self._next_path(column, face)
            try:
                write_bytes_exclusive(path, buf.tobytes())
                break
            except FileExistsError:
                continue  # someone took the name in the meantime: take the next
            except OSError as exc:
                raise CaptureStoreError(exc.errno, f"cannot write {path}: {exc.strerror}") from None
        record = {"image": rel, **_clean(meta)}
        line = json.dumps(record, separators=(",", ":")) + "\n"
        pos = self._log.tell()
        try:
            self._log.write(line)
            self._log.flush()
            os.fsync(self._log.fileno())
        except OSError as exc:
            try:  # take back a partial line; the image stays, unreferenced but whole
                self._log.truncate(pos)
                os.unlink(path)
            except OSError:
                pass
            raise CaptureStoreError(
                exc.errno, f"cannot append to {self.log_path}: {exc.strerror}"
            ) from None
        self.records.append(record)
        return StoredCapture(rel, record)

    def all_records(self) -> Iterator[dict[str, Any]]:
        yield from self.previous
        yield from self.records

    def close(self) -> None:
        if not self._log.closed:
            self._log.flush()
            os.fsync(self._log.fileno())
            self._log.close()


def _clean(obj: Any) -> Any:
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """JSON file written through a temporary file + fsync + rename."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(_clean(obj), f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise CaptureStoreError(exc.errno, f"cannot write {p}: {exc.strerror}") from None
    _fsync_dir(p.parent)
