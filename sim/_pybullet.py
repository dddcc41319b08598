"""PyBullet without the build-time banner its C module prints on stdout (it would interleave with
a command's output and its one-line errors). The banner of a connected client reaches the file
descriptor only when the process exits, so the exit path silences descriptor 1 after Python's
own streams are flushed."""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
from collections.abc import Iterator


def _flush_c_stdout() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@contextlib.contextmanager
def _stdout_silenced() -> Iterator[None]:
    """Send what C code prints on file descriptors 1 and 2 to /dev/null meanwhile."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = (os.dup(1), os.dup(2))
    except (OSError, ValueError):  # no real stdout (embedded interpreter): leave it
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            try:
                yield
            finally:
                _flush_c_stdout()
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(saved[0])
        os.close(saved[1])


with _stdout_silenced():
    import pybullet as pb


def _silence_at_exit() -> None:
    """Flush Python's streams, then send descriptor 1 to /dev/null for the C teardown."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
    except (OSError, ValueError):
        pass


atexit.register(_silence_at_exit)


def connect_direct() -> int:
    """A headless physics client (``pybullet.DIRECT``), quietly."""
    with _stdout_silenced():
        return int(pb.connect(pb.DIRECT))


__all__ = ["connect_direct", "pb"]
