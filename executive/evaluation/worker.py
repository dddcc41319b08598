"""Ctrl-C in an evaluation worker process: one clean stop, no traceback.

A terminal's Ctrl-C reaches every process of the campaign. Python's default answer, a
KeyboardInterrupt, would land wherever a worker happens to be: in ``concurrent.futures``' wait for
its next task or in the import of the mission stack, where nothing catches it and the process
prints a traceback. ``init`` (the pool's initializer) replaces it: while a worker waits or imports
it only notes the signal, and ``task()`` turns a noted or a new one into a KeyboardInterrupt
inside the attempt, where ``run_attempt`` reports it as an interrupted attempt. A running
mission installs its own handler (``executive.mission.runner``) and ends as ``interrupted``
with its summary written.

This module imports nothing heavy: it is unpickled in each worker before anything else.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

_noted = False
"""A SIGINT arrived while no attempt was running in this process."""
_busy = False
"""An attempt is running (``task()``): a SIGINT raises KeyboardInterrupt there."""


def init() -> None:
    """The worker's SIGINT handler (``ProcessPoolExecutor(initializer=init)``)."""
    signal.signal(signal.SIGINT, _on_sigint)


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    global _noted
    if _busy:
        raise KeyboardInterrupt
    _noted = True


@contextmanager
def task() -> Iterator[None]:
    """Run one attempt: KeyboardInterrupt at once when Ctrl-C came before it started."""
    global _busy
    if _noted:
        raise KeyboardInterrupt
    _busy = True
    try:
        yield
    finally:
        _busy = False
