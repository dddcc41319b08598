"""``bridge-inspect tree``: the node catalogue (text, Markdown, Groot2 model) and tree checks."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("tree", help="mission tree tools: list nodes, Groot2 model, check")
    sub = p.add_subparsers(dest="tree_command", metavar="TREE_COMMAND")
    sub.required = True

    nodes = sub.add_parser(
        "nodes", help="every registered node with its ports (types, defaults, ranges)"
    )
    out = nodes.add_mutually_exclusive_group()
    out.add_argument(
        "--groot", type=Path, metavar="FILE", help="write a Groot2 TreeNodesModel file"
    )
    out.add_argument("--markdown", action="store_true", help="print the list as Markdown")
    out.add_argument(
        "--embed",
        type=Path,
        nargs="+",
        metavar="TREE",
        help="write into each tree file the model of the custom nodes it uses",
    )
    nodes.add_argument(
        "--all", action="store_true", help="--groot: include BT.CPP's built-in nodes too"
    )
    nodes.set_defaults(func=_nodes)

    check = sub.add_parser("check", help="validate tree files without running them")
    check.add_argument("trees", nargs="+", help="tree files or shipped tree names")
    check.set_defaults(func=_check)


def _nodes(args: argparse.Namespace) -> int:
    from behaviors import NODES
    from trees.nodes import as_markdown, as_text, catalogue, embed_model, groot_model

    docs = catalogue(NODES)
    if args.groot is not None:
        chosen = docs if args.all else [d for d in docs if not d.builtin and not d.alias_of]
        text = groot_model(chosen)
        tmp = args.groot.with_name(f".{args.groot.name}.tmp")
        try:
            tmp.write_text(text)
            tmp.replace(args.groot)
        except OSError as exc:
            raise PermissionError(f"cannot write {args.groot}: {exc.strerror}") from None
        print(f"{args.groot}: {len(chosen)} node models")
    elif args.markdown:
        sys.stdout.write(as_markdown(docs))
    elif args.embed:
        from trees.loader import resolve_tree_path

        for name in args.embed:
            path = resolve_tree_path(name)
            changed = embed_model(path, NODES)
            print(f"{path}: {'model updated' if changed else 'model up to date'}")
    else:
        sys.stdout.write(as_text(docs))
    return 0


def _check(args: argparse.Namespace) -> int:
    from trees.loader import check_tree

    bad = 0
    for name in args.trees:
        report = check_tree(name)
        for line in report.problems:
            print(line, file=sys.stderr)
        for line in report.warnings:
            print(f"warning: {line}", file=sys.stderr)
        if report.ok:
            inc = ", ".join(str(p) for p in report.includes) or "none"
            print(f"{report.path}: ok ({report.nodes} nodes; includes: {inc})")
        else:
            bad += 1
            print(f"{report.path}: {len(report.problems)} problem(s)", file=sys.stderr)
    return 2 if bad else 0
