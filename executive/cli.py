"""``bridge-inspect``: the command line.

Each sub-command lives in ``executive/commands/<name>.py`` and exposes ``register(subparsers)``;
heavy imports happen inside the handlers so that ``--help`` is instant.
Bad input ends with one line naming the culprit and exit code 2 (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

COMMANDS = ("run", "sim", "slam", "seg", "eval", "ros", "replay", "tree")
"""Sub-command modules under ``executive.commands``, in the order ``--help`` lists them."""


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
        return 130
    except (UsageError, ValueError, FileNotFoundError, NotADirectoryError, PermissionError) as exc:
        if args.debug:
            raise
        print(f"bridge-inspect: error: {exc}", file=sys.stderr)
        return 2
    return int(rc or 0)


def _registered(parser: argparse.ArgumentParser) -> set[str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return set(action.choices)
    return set()


if __name__ == "__main__":
    sys.exit(main())
