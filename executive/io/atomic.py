"""Writing a run folder safely: a whole file appears at once (temporary file in the same folder,
fsync, rename) or not at all, an append-only log grows by whole lines only, and every OS error on
the way becomes a ``StorageError`` that names the file (the runner ends a mission on it with exit
code 3, DESIGN.md).

Every byte goes through ``_write_all``, so a test can stand in for a full disk there.
"""

from __future__ import annotations

import errno
import io
import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

TMP_RE = re.compile(r"^\..+\.tmp\d*$")
"""Names of the temporary files these writers use (``.NAME.tmp<pid>``; older writers used
``.NAME.tmp``): a file of this name is always incomplete, a kill leaves it behind."""


class StorageError(OSError):
    """Writing the run folder failed: full disk (ENOSPC, EDQUOT), no permission (EACCES, EPERM),
    read-only file system (EROFS), I/O error. ``str()`` is one line naming the file and why."""

    def __init__(
        self,
        errno_: int | None,
        strerror: str | None,
        filename: str | None = None,
        action: str = "write",
    ) -> None:
        super().__init__(errno_, strerror or "", filename)
        self.action = action
        """What failed on ``filename``: ``write``, ``append to``, ``create`` ..."""
        self.summary_path: Path | None = None
        """Set by the runner: where the summary of the mission this error ended was written
        (None: it could not be written)."""

    @classmethod
    def from_os(cls, exc: OSError, path: str | os.PathLike, action: str = "write") -> StorageError:
        """The StorageError for ``exc`` raised while doing ``action`` on ``path``."""
        if isinstance(exc, StorageError):
            return exc
        return cls(exc.errno, exc.strerror or str(exc), os.fspath(path), action)

    @property
    def code(self) -> str:
        """The errno's symbolic name (``ENOSPC``), or ``""``."""
        return errno.errorcode.get(self.errno, "") if isinstance(self.errno, int) else ""

    def __str__(self) -> str:
        code = f" ({self.code})" if self.code else ""
        return f"cannot {self.action} {self.filename}: {self.strerror}{code}"


def tmp_path_for(path: Path) -> Path:
    """The temporary sibling ``path`` is written through (same folder, so the rename is atomic)."""
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def _write_all(fd: int, data: bytes | memoryview) -> None:
    """``os.write`` until every byte is out (a short write is not an error by itself)."""
    view = memoryview(data).cast("B")
    while len(view):
        n = os.write(fd, view)
        view = view[n:]


def fsync_dir(path: Path) -> None:
    """Make a rename or a new name in ``path`` durable (best effort: not every OS allows it)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _unlink_quietly(path: Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _write_tmp(tmp: Path, data: bytes | memoryview) -> None:
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
    try:
        _write_all(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | os.PathLike, data: bytes | memoryview) -> None:
    """Replace ``path`` with ``data`` atomically: readers see the old file or the new one, never
    a part; on any failure the temporary file is removed and StorageError raised."""
    p = Path(path)
    tmp = tmp_path_for(p)
    try:
        _write_tmp(tmp, data)
        os.replace(tmp, p)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise StorageError.from_os(exc, p) from None
    except BaseException:
        _unlink_quietly(tmp)
        raise
    fsync_dir(p.parent)


def write_bytes_exclusive(path: str | os.PathLike, data: bytes | memoryview) -> None:
    """Write ``data`` to a new file ``path`` atomically (temporary file, fsync, hard link): raises
    FileExistsError instead of overwriting, OSError otherwise (the caller names what it was)."""
    p = Path(path)
    tmp = tmp_path_for(p)
    try:
        _write_tmp(tmp, data)
        os.link(tmp, p)  # raises FileExistsError instead of overwriting
    finally:
        _unlink_quietly(tmp)
    fsync_dir(p.parent)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """UTF-8 text file written as ``write_bytes_atomic`` does."""
    write_bytes_atomic(path, text.encode("utf-8"))


def json_safe(obj: Any) -> Any:
    """JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """JSON file (``json_safe`` of ``obj``, indent 1) written as ``write_bytes_atomic`` does."""
    write_text_atomic(path, json.dumps(json_safe(obj), indent=1))


def save_npy_atomic(path: str | os.PathLike, array: np.ndarray) -> None:
    """``np.save`` of ``array`` written as ``write_bytes_atomic`` does (a full disk never leaves a
    truncated ``.npy``)."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    write_bytes_atomic(path, buf.getbuffer())


class AppendLog:
    """An append-only JSON-lines file (``captures.jsonl``, ``ticks.jsonl``). Each line goes to the
    OS in one unbuffered write, so a crash of the process loses nothing already appended; a line
    that fails half-way is cut off again; ``fsync_each`` also forces each line to the disk."""

    def __init__(self, path: str | os.PathLike, fsync_each: bool = False) -> None:
        self.path = Path(path)
        self.fsync_each = fsync_each
        try:
            self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        except OSError as exc:
            raise StorageError.from_os(exc, self.path, "create") from None

    def append(self, line: str) -> None:
        """Append ``line`` (a newline is added when missing) whole, or raise StorageError and
        leave the file as it was."""
        if self._fd is None:
            raise ValueError(f"{self.path}: log is closed")
        data = (line if line.endswith("\n") else line + "\n").encode("utf-8")
        fd = self._fd
        pos = os.lseek(fd, 0, os.SEEK_END)
        try:
            _write_all(fd, data)
            if self.fsync_each:
                os.fsync(fd)
        except OSError as exc:
            try:  # take back a partial line
                os.ftruncate(fd, pos)
            except OSError:
                pass
            raise StorageError.from_os(exc, self.path, "append to") from None

    @property
    def closed(self) -> bool:
        return self._fd is None

    def close(self) -> None:
        """fsync and close; a failing fsync (the data may not be on the disk) is a StorageError."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            os.fsync(fd)
        except OSError as exc:
            raise StorageError.from_os(exc, self.path, "flush") from None
        finally:
            os.close(fd)


def repair_tail(path: str | os.PathLike) -> int:
    """Cut a partial last line (a kill in the middle of an append) off a JSON-lines file so that
    the next append starts on a line of its own; returns the number of bytes cut."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDWR)
    except FileNotFoundError:
        return 0
    except OSError as exc:
        raise StorageError.from_os(exc, p, "open") from None
    try:
        size = os.fstat(fd).st_size
        if size == 0 or os.pread(fd, 1, size - 1) == b"\n":
            return 0
        end, keep = size, 0
        while end > 0:
            start = max(0, end - 65536)
            i = os.pread(fd, end - start, start).rfind(b"\n")
            if i >= 0:
                keep = start + i + 1
                break
            end = start
        os.ftruncate(fd, keep)
        os.fsync(fd)
        return size - keep
    except OSError as exc:
        raise StorageError.from_os(exc, p, "repair") from None
    finally:
        os.close(fd)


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
