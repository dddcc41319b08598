"""Logging for the command line: one handler on stderr, one line per record.

Only the command line configures logging (``setup``, called by ``executive.cli.main``); every
other module, library layers included, takes ``logging.getLogger(__name__)`` and never adds a
handler, so a program that imports the packages keeps its own logging set-up. stdout stays
for what a command outputs (``tree nodes``, ``run --print-config``, ``report``'s path), so it
can be piped; diagnostics and progress lines go to stderr.

Verbosity: 0 (default) shows INFO and above, each record as its bare message (warnings as
``warning: ...``); ``-v`` (1) adds DEBUG with time and logger name; ``-q`` (-1) shows
warnings and errors only, ``-qq`` (-2) errors only.
"""

from __future__ import annotations

import logging
import sys
from typing import TextIO

HANDLER_NAME = "bridge-inspect"
"""Name of the one handler ``setup`` installs on the root logger (found again and replaced)."""

LEVELS = {-2: logging.ERROR, -1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}
"""Verbosity (``-v`` count minus ``-q`` count, clamped) to the root logger's level."""

PACKAGES = (
    "executive",
    "trees",
    "behaviors",
    "sim",
    "robots",
    "navigation",
    "mapping",
    "perception",
    "core",
    "benchmarks",
)
"""The project's top-level packages: their loggers take the chosen level. Every other logger
(third-party libraries) shows warnings and errors only, so their INFO chatter (numexpr's
thread count ...) stays out of a command's stderr."""


class OneLineFormatter(logging.Formatter):
    """A record as one line: a message's own line breaks become `` | ``, an exception's
    traceback only with ``-v`` (otherwise its last line, the exception itself)."""

    def __init__(self, verbose: bool) -> None:
        fmt = "%(asctime)s %(levelname)s %(name)s: %(message)s" if verbose else "%(message)s"
        super().__init__(fmt, datefmt="%H:%M:%S")
        self.verbose = verbose

    def format(self, record: logging.LogRecord) -> str:
        if self.verbose:
            text = super().format(record)
            return text if record.exc_info else _one_line(text)
        message = _one_line(record.getMessage())
        if record.exc_info and record.exc_info[1] is not None:
            exc = record.exc_info[1]
            message += f" ({type(exc).__name__}: {_one_line(str(exc))})"
        if record.levelno >= logging.WARNING:
            return f"{record.levelname.lower()}: {message}"
        return message


def _one_line(text: str) -> str:
    return " | ".join(line.rstrip() for line in text.strip().splitlines()) if text else ""


def level_for(verbosity: int) -> int:
    return LEVELS[max(-2, min(1, verbosity))]


def setup(verbosity: int = 0, stream: TextIO | None = None) -> logging.Handler:
    """Send every logger's records of at least ``level_for(verbosity)`` to ``stream`` (stderr),
    one line each. Calling it again replaces the handler (tests, a second ``main``)."""
    root = logging.getLogger()
    for h in list(root.handlers):
        if h.get_name() == HANDLER_NAME:
            root.removeHandler(h)
    handler = logging.StreamHandler(stream if stream is not None else sys.stderr)
    handler.set_name(HANDLER_NAME)
    handler.setFormatter(OneLineFormatter(verbose=verbosity > 0))
    root.addHandler(handler)
    level = level_for(verbosity)
    root.setLevel(max(level, logging.WARNING))
    for name in PACKAGES:
        logging.getLogger(name).setLevel(level)
    logging.captureWarnings(True)  # warnings.warn goes through the same handler
    return handler
