"""Print a Markdown parameter table for each named dataclass (the tables in docs/).

    .venv/bin/python scripts/param_tables.py perception.slam.types:SlamParams [module:Class ...]
    .venv/bin/python scripts/param_tables.py --update docs/*.md     # rewrite the pages' tables
    .venv/bin/python scripts/param_tables.py --check docs/*.md      # exit 1 if one is stale

Each row is a field, its default and the docstring written under it in the source (the house
style documents every field that way), so a page's table is regenerated, not retyped. In a page,
a generated block starts at the line naming its first class (`` `module.Class` ``) and ends with
the line ``*Generated with `.venv/bin/python scripts/param_tables.py SPEC ...`.*``.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import re
import sys
import textwrap
from pathlib import Path
from typing import Any


def field_docs(cls: type) -> dict[str, str]:
    """Field name -> the string literal that follows its annotated assignment in the class body."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for prev, node in zip(body, body[1:], strict=False):
        if (
            isinstance(prev, ast.AnnAssign)
            and isinstance(prev.target, ast.Name)
            and isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            docs[prev.target.id] = " ".join(node.value.value.split())
    return docs


def _default(f: dataclasses.Field[Any]) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
        if dataclasses.is_dataclass(value):
            return f"`{type(value).__name__}()`"
    else:
        return "required"
    return f"`{value!r}`"


def table(cls: type) -> str:
    """The Markdown table of one dataclass: field, default, meaning."""
    docs = field_docs(cls)
    lines = [
        f"`{cls.__module__}.{cls.__name__}`",
        "",
        "| field | default | meaning |",
        "|---|---|---|",
    ]
    for f in dataclasses.fields(cls):
        if f.name.startswith("_"):
            continue
        doc = docs.get(f.name, "").replace("|", "\\|")
        lines.append(f"| `{f.name}` | {_default(f)} | {doc} |")
    return "\n".join(lines)


GENERATED = re.compile(r"^\*Generated with `\.venv/bin/python scripts/param_tables\.py (.+)`\.\*$")


def resolve(spec: str) -> type:
    """``module:Class`` to the dataclass; ValueError naming the spec otherwise."""
    module, sep, name = spec.partition(":")
    if not sep:
        raise ValueError(f"{spec}: expected module:Class")
    cls = getattr(importlib.import_module(module), name, None)
    if cls is None or not dataclasses.is_dataclass(cls):
        raise ValueError(f"{spec}: not a dataclass")
    return cls  # type: ignore[return-value]


def tables(specs: list[str]) -> str:
    return "\n\n".join(table(resolve(s)) for s in specs)


def update_page(text: str, source: str = "page") -> str:
    """The page with every generated block rewritten from the current dataclasses."""
    lines = text.split("\n")
    i = 0
    while i < len(lines):
        m = GENERATED.match(lines[i])
        if m:
            specs = m.group(1).split()
            cls = resolve(specs[0])
            head = f"`{cls.__module__}.{cls.__name__}`"
            start = max((k for k in range(i) if lines[k] == head), default=None)
            if start is None:
                raise ValueError(f"{source}:{i + 1}: no {head} line above this generated block")
            new = tables(specs).split("\n") + [""]
            lines[start:i] = new
            i = start + len(new)
        i += 1
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    try:
        if argv[0] in ("--update", "--check"):
            stale = []
            for name in argv[1:]:
                path = Path(name)
                old = path.read_text(encoding="utf-8")
                new = update_page(old, name)
                if new != old:
                    stale.append(name)
                    if argv[0] == "--update":
                        path.write_text(new, encoding="utf-8")
            if stale and argv[0] == "--check":
                print(
                    f"stale parameter tables in {', '.join(stale)}: run "
                    "scripts/param_tables.py --update on them",
                    file=sys.stderr,
                )
                return 1
            return 0
        print(tables(argv))
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
