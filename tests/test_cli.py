"""The command line's contract: help works, bad input is one line and exit code 2."""

import subprocess
import sys

from executive.cli import build_parser, main


def test_help_lists_commands(capsys):
    parser = build_parser()
    text = parser.format_help()
    assert "bridge-inspect" in text


def test_value_error_becomes_one_line_exit_2(capsys, monkeypatch):
    import argparse

    def boom(args: argparse.Namespace) -> int:
        raise ValueError("worlds/bad.yaml:3: key 'colums': unknown key")

    parser = build_parser()
    monkeypatch.setattr("executive.cli.build_parser", lambda: _with_command(parser, boom))
    rc = main(["boom"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err == ["bridge-inspect: error: worlds/bad.yaml:3: key 'colums': unknown key"]


def _with_command(parser, func):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            action.add_parser("boom").set_defaults(func=func)
            return parser
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("boom").set_defaults(func=func)
    return parser


def test_module_entry_point_runs():
    out = subprocess.run(
        [sys.executable, "-m", "executive.cli", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0
    assert "usage: bridge-inspect" in out.stdout
