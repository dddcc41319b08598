"""``bridge-inspect``: the command line.

Each sub-command lives in ``executive/commands/<name>.py`` and exposes ``register(subparsers)``;
heavy imports happen inside the handlers so that ``--help`` is instant.

Every error ends in one line on stderr and the exit code DESIGN.md gives ``bridge-inspect run``:
2 bad input (the line names the culprit), 3 storage error (the line names the file and why),
4 any other error, 130 interrupted. ``--debug`` adds the traceback.
"""

from __future__ import annotations

import argparse
import importlib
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
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"executive.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"executive.commands.{name}":
                continue  # command not built yet
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        # No sub-command: the default mission (``bridge-inspect`` == ``bridge-inspect run``).
        if "run" not in _registered(parser):
            parser.print_help()
            return 1
        args = parser.parse_args(["run", *(argv or [])])
    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        code, line = error_line(exc)
        if args.debug:
            traceback.print_exception(exc)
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
