"""The table of ``summary.json``'s keys in docs/run-folder.md, made from ``MissionSummary``'s
fields and their docstrings: ``python -m executive.mission.summary_doc`` prints it."""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

from executive.config import field_docs
from executive.io.summary import Face, MissionSummary, Outcome


def markdown_table() -> str:
    """The fields as a Markdown table (docs/run-folder.md "The keys of summary.json" is it)."""
    docs = field_docs(MissionSummary)
    hints = typing.get_type_hints(MissionSummary)
    rows = ["| key | JSON type | meaning |", "|---|---|---|"]
    for f in dataclasses.fields(MissionSummary):
        if f.name == "extra":
            continue
        doc = docs.get(f.name, "").replace("``", "`").replace("|", "\\|")
        rows.append(f"| `{f.name}` | {_type_cell(hints[f.name])} | {doc} |")
    return "\n".join(rows) + "\n"


def _type_cell(tp: Any) -> str:
    nullable = isinstance(tp, types.UnionType) and type(None) in typing.get_args(tp)
    if nullable:
        tp = next(a for a in typing.get_args(tp) if a is not type(None))
    if tp == list[Face]:
        name = "[[column, face], ...]"
    elif tp is Outcome:
        name = " \\| ".join(f"`{o.value}`" for o in Outcome)
    else:
        origin = typing.get_origin(tp) or tp
        if isinstance(origin, type) and issubclass(origin, dict):
            name = "object"
        else:
            name = {str: "string", int: "int", float: "number", bool: "bool", list: "list"}.get(
                origin, "any"
            )
    return f"{name} or null" if nullable and name != "any" else name


if __name__ == "__main__":
    print(markdown_table(), end="")
