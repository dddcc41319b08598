"""Print a Markdown parameter table for each named dataclass (the tables in docs/).

    .venv/bin/python scripts/param_tables.py perception.slam.types:SlamParams [module:Class ...]

Each row is a field, its default and the docstring written under it in the source (the house
style documents every field that way), so a page's table is regenerated, not retyped.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import sys
import textwrap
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


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    out = []
    for spec in argv:
        module, sep, name = spec.partition(":")
        if not sep:
            print(f"{spec}: expected module:Class", file=sys.stderr)
            return 2
        cls = getattr(importlib.import_module(module), name, None)
        if cls is None or not dataclasses.is_dataclass(cls):
            print(f"{spec}: not a dataclass", file=sys.stderr)
            return 2
        out.append(table(cls))  # type: ignore[arg-type]
    print("\n\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
