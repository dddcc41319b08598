"""``bridge-inspect``: the command line.

Each sub-command lives in ``executive/commands/<name>.py`` and exposes ``register(subparsers)``;
heavy imports happen inside the handlers so that ``--help`` is instant.

Every error ends in one line on stderr and the exit code DESIGN.md gives ``bridge-inspect run``:
2 bad input (the line names the culprit), 3 storage error (the line names the file and why),
4 any other error, 130 interrupted. ``--debug`` adds the traceback.

``-v/--verbose`` and ``-q/--quiet`` go before or after the sub-command (``executive.logs``):
diagnostics are ``logging`` records on stderr, one line each; stdout carries only what a command
outputs. On ``run`` and ``ros executive``, ``-q`` also drops the progress lines.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import traceback
from collections.abc import Sequence

COMMANDS = ("run", "sim", "slam", "seg", "eval", "ros", "replay", "report", "tree")
"""Sub-command modules under ``executive.commands``, in the order ``--help`` lists them."""


EXIT_BAD_INPUT = 2
EXIT_STORAGE = 3
EXIT_ERROR = 4
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bridge-inspect",
        description="Autonomous close-up imaging of bridge columns with a TurtleBot3 and an RGB-D camera.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-v", "--verbose", action="count", default=0, help=VERBOSE_HELP)
    parser.add_argument("-q", "--quiet", action="count", default=0, help=QUIET_HELP)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"executive.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"executive.commands.{name}":
                continue  # command not built yet
            raise
        module.register(sub)
    for child in _subparsers(parser):
        _add_verbosity(child)
    return parser


VERBOSE_HELP = "log more: DEBUG lines with time and logger name"
QUIET_HELP = "log warnings only (-qq: errors only); on run and ros executive, no progress lines"


def _subparsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """Every sub-command parser below ``parser``, nested ones (``sim record``) included."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):  # aliases share a parser
                out += [child, *_subparsers(child)]
    return out


def _add_verbosity(parser: argparse.ArgumentParser) -> None:
    """``-v``/``-q`` after the sub-command too. Their default is SUPPRESS, so a sub-command's
    parser never resets what was given before the sub-command; a sub-command's own
    ``--quiet`` (no progress lines) also answers to ``-q`` and counts as one ``-q``."""
    known = parser._option_string_actions
    if "--verbose" not in known and "-v" not in known:
        parser.add_argument(
            "-v", "--verbose", action="count", default=argparse.SUPPRESS, help=VERBOSE_HELP
        )
    own = known.get("--quiet")
    if own is None:
        if "-q" not in known:
            parser.add_argument(
                "-q", "--quiet", action="count", default=argparse.SUPPRESS, help=QUIET_HELP
            )
        return
    own.default = argparse.SUPPRESS
    own.help = f"{own.help}; log warnings only"
    if "-q" not in known:
        own.option_strings = ["-q", *own.option_strings]
        known["-q"] = own


def verbosity(args: argparse.Namespace) -> int:
    """``-v`` count minus ``-q`` count (a sub-command's own ``--quiet`` counts as one)."""
    return int(getattr(args, "verbose", 0) or 0) - int(getattr(args, "quiet", 0) or 0)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        # No sub-command: the default mission (``bridge-inspect`` == ``bridge-inspect run``).
        if "run" not in _registered(parser):
            parser.print_help()
            return 1
        args = parser.parse_args(["run", *(argv or [])])
    from executive import logs

    logs.setup(verbosity(args))
    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        print("bridge-inspect: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        code, line = error_line(exc)
        if args.debug:
            traceback.print_exception(exc)
        else:
            logging.getLogger(__name__).debug("traceback of: %s", line, exc_info=exc)
        print(line, file=sys.stderr)
        return code
    return int(rc or 0)


def error_line(exc: BaseException) -> tuple[int, str]:
    """The exit code and the one line on stderr for an exception out of a command."""
    from executive.io.atomic import StorageError  # lazy: numpy only when something went wrong

    if isinstance(exc, StorageError):
        where = getattr(exc, "summary_path", None)
        tail = f"; summary in {where}" if where is not None else ""
        return EXIT_STORAGE, _one_line(f"bridge-inspect: storage error: {exc}{tail}")
    mission_error = _mission_error_type()
    if mission_error is not None and isinstance(exc, mission_error):
        where = getattr(exc, "summary_path", None)
        tail = f"; summary in {where}" if where is not None else ""
        return EXIT_ERROR, _one_line(f"bridge-inspect: mission error: {exc}{tail}")
    bad_input = (UsageError, ValueError, FileNotFoundError, NotADirectoryError, PermissionError)
    if isinstance(exc, bad_input):
        return EXIT_BAD_INPUT, _one_line(f"bridge-inspect: error: {exc}")
    return EXIT_ERROR, _one_line(f"bridge-inspect: error: {type(exc).__name__}: {exc}")


def _mission_error_type() -> type | None:
    """``executive.mission.runner.MissionError`` when the runner was imported (only it raises one)."""
    runner = sys.modules.get("executive.mission.runner")
    return getattr(runner, "MissionError", None)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _registered(parser: argparse.ArgumentParser) -> set[str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return set(action.choices)
    return set()


if __name__ == "__main__":
    sys.exit(main())
