"""What the campaign's engines share: one attempt (a mission of the campaign), the one-thread
settings every mission process gets, the Ctrl-C flag and the progress line. ``evaluate`` runs
attempts in local processes (``--jobs``), ``cluster`` on Ray (``--ray``); both import this."""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, TextIO

from executive.evaluation.score import world_label

INTERRUPTED = threading.Event()
"""Set when Ctrl-C cut the last campaign short (the finished attempts are still scored)."""


@dataclass(frozen=True)
class Attempt:
    """One mission of the campaign; picklable, so it travels to worker processes."""

    world: str
    index: int
    seed: int
    out_dir: str
    tree: str | None = None
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        return f"{world_label(self.world)} #{self.index}"


THREAD_KEYS = ("threads", "robot.sim.render_threads", "segmentation.threads")
"""The configuration keys that set the renderer's or the network's CPU threads."""
ONE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")
"""Environment variables that cap the threads of OpenMP and OpenBLAS in a mission process."""


def worker_env(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The thread caps of a mission process when missions share the cores (one thread each,
    unless the driver's environment sets its own): the same for --jobs and --ray workers."""
    env = os.environ if environ is None else environ
    return {k: env.get(k, "1") for k in ONE_THREAD_ENV}


def one_thread_each(attempts: Sequence[Attempt]) -> list[Attempt]:
    """The attempts with ``threads=1`` (renderer and network) unless they name their own: with
    one mission per core, a second thread per library only oversubscribes the cores."""
    return [
        a
        if any(k in a.options for k in THREAD_KEYS)
        else replace(a, options={**a.options, "threads": 1})
        for a in attempts
    ]


class Progress:
    """A one-line progress bar on stderr (a line per update when stderr is not a terminal)."""

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 24) -> None:
        self.total, self.done, self.width = total, 0, width
        self.stream = stream or sys.stderr
        self.t0 = time.monotonic()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, text: str) -> None:
        self.done += 1
        elapsed = time.monotonic() - self.t0
        eta = elapsed / self.done * (self.total - self.done)
        filled = round(self.width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (self.width - filled)
        line = (
            f"eval [{bar}] {self.done}/{self.total}  {text}  "
            f"elapsed {elapsed / 60:.1f} min, eta {eta / 60:.1f} min"
        )
        end = "\n" if (not self.tty or self.done == self.total) else ""
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()


def _status_text(record: dict[str, Any]) -> str:
    a = record["attempt"]
    error = str(record.get("error")).strip().splitlines()[0][:100] if not record.get("ok") else ""
    what = record.get("outcome") if record.get("ok") else f"crashed ({error})"
    return f"{world_label(a['world'])} #{a['index']}: {what}"
