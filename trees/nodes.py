"""The node catalogue: every registered node with its ports (types, defaults, ranges,
descriptions), written as text, Markdown or a Groot2 ``TreeNodesModel``, and kept inside the
shipped tree files (``embed_model``) so Groot2 knows the custom nodes' ports.

Groot2 and BT.CPP already know their built-in nodes (Sequence, Delay, Script ...), so a model
lists the custom ones only unless asked for all (``BT.CPP``'s ``writeTreeNodesModelXML`` does
the same). Constructor arguments of control nodes (``number_of_retries`` ...) are input ports
there, as in BT.CPP.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape, quoteattr

import py_trees
from py_trees.ports import PortInformation

from behaviors.base import RangedPort
from trees.ports import node_params
from trees.source import parse_xml
from trees.validate import GENERIC_TAGS

BTCPP_BUILTINS = frozenset(
    {
        "AlwaysFailure",
        "AlwaysSuccess",
        "Delay",
        "Fallback",
        "ForceFailure",
        "ForceSuccess",
        "Inverter",
        "KeepRunningUntilFailure",
        "Parallel",
        "ReactiveFallback",
        "ReactiveSequence",
        "Repeat",
        "RetryUntilSuccessful",
        "Script",
        "ScriptCondition",
        "Sequence",
        "SubTree",
        "Timeout",
    }
)
"""Nodes BT.CPP v4 (and so Groot2) provides itself."""

CATEGORIES = ("Control", "Decorator", "Action", "Condition")

_CPP_TYPES = {float: "double", int: "int", bool: "bool", str: "std::string"}


@dataclass(frozen=True)
class PortDoc:
    """One port (or constructor argument) as people read it."""

    name: str
    direction: str
    """``input`` or ``output``."""
    type_name: str
    default: str | None
    required: bool
    range_text: str
    description: str


@dataclass(frozen=True)
class NodeDoc:
    """One registered node."""

    tag: str
    category: str
    builtin: bool
    summary: str
    ports: tuple[PortDoc, ...]
    alias_of: str | None = None


def _category(cls: type) -> str:
    declared = getattr(cls, "BT_CATEGORY", None)
    if declared in CATEGORIES:
        return str(declared)
    if issubclass(cls, py_trees.decorators.Decorator):
        return "Decorator"
    if issubclass(cls, py_trees.composites.Composite):
        return "Control"
    return "Action"


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def _port(name: str, direction: str, info: PortInformation) -> PortDoc:
    t = info.data_type
    type_name = _CPP_TYPES.get(t, getattr(t, "__name__", str(t)))
    rng = info.range_text() if isinstance(info, RangedPort) else ""
    return PortDoc(
        name=name,
        direction=direction,
        type_name=type_name,
        default=None if info.default_value is None else _text(info.default_value),
        required=info.required and info.default_value is None,
        range_text=rng,
        description=info.description,
    )


def _summary(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    return " ".join(doc.split("\n\n")[0].split())


def describe(tag: str, cls: type) -> NodeDoc:
    """The catalogue entry of one registered class."""
    ports = [_port(n, "input", i) for n, i in node_params(cls).items()]
    ports += [_port(n, "input", i) for n, i in cls.input_ports().items()]  # type: ignore[attr-defined]
    ports += [_port(n, "output", i) for n, i in cls.output_ports().items()]  # type: ignore[attr-defined]
    alias = cls.__name__ if cls.__name__ != tag else None
    return NodeDoc(tag, _category(cls), tag in BTCPP_BUILTINS, _summary(cls), tuple(ports), alias)


def catalogue(registry: Mapping[str, type]) -> list[NodeDoc]:
    """Every registered node, by category (Control, Decorator, Action, Condition), then tag."""
    docs = [describe(tag, cls) for tag, cls in registry.items()]
    return sorted(docs, key=lambda d: (CATEGORIES.index(d.category), d.tag))


# --- text and Markdown ----------------------------------------------------------------------------
def _port_line(p: PortDoc) -> str:
    value = " (required)" if p.required else (f" = {p.default}" if p.default is not None else "")
    rng = f"  [{p.range_text}]" if p.range_text else ""
    desc = f"  {p.description}" if p.description else ""
    return f"    {p.direction:<6} {p.name}: {p.type_name}{value}{rng}{desc}"


def as_text(nodes: Iterable[NodeDoc]) -> str:
    """What ``bridge-inspect tree nodes`` prints."""
    lines: list[str] = []
    for d in nodes:
        origin = "BT.CPP built-in" if d.builtin else "bridge-inspector"
        origin = f"alias of {d.alias_of}" if d.alias_of else origin
        lines.append(f"{d.tag} ({d.category}, {origin})")
        if d.summary:
            lines.append(f"    {d.summary}")
        lines.extend(_port_line(p) for p in d.ports)
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def as_markdown(nodes: Iterable[NodeDoc]) -> str:
    """The node list of ``docs/trees.md`` (``bridge-inspect tree nodes --markdown``)."""
    out: list[str] = []
    for d in nodes:
        origin = "BT.CPP built-in" if d.builtin else "custom"
        origin = f"alias of `{d.alias_of}`" if d.alias_of else origin
        out += [f"### `{d.tag}` ({d.category}, {origin})", ""]
        if d.summary:
            out += [_cell(d.summary), ""]
        if d.ports:
            out += [
                "| port | in/out | type | default | range | description |",
                "|---|---|---|---|---|---|",
            ]
            for p in d.ports:
                default = "required" if p.required else (f"`{p.default}`" if p.default else "")
                out.append(
                    f"| `{p.name}` | {p.direction} | {_cell(p.type_name)} | {_cell(default)} | "
                    f"{_cell(p.range_text)} | {_cell(p.description)} |"
                )
            out.append("")
    return "\n".join(out)


# --- Groot2 TreeNodesModel ------------------------------------------------------------------------
def model_lines(nodes: Iterable[NodeDoc], indent: str = "  ") -> list[str]:
    """``<TreeNodesModel>`` element lines, ``indent`` before the element itself."""
    lines = [f"{indent}<TreeNodesModel>"]
    for d in nodes:
        inner = indent * 2
        if not d.ports:
            lines.append(f"{inner}<{d.category} ID={quoteattr(d.tag)}/>")
            continue
        lines.append(f"{inner}<{d.category} ID={quoteattr(d.tag)}>")
        for p in d.ports:
            attrs = f"name={quoteattr(p.name)} type={quoteattr(p.type_name)}"
            if p.default is not None:
                attrs += f" default={quoteattr(p.default)}"
            desc = p.description + (f" ({p.range_text})" if p.range_text else "")
            tag = f"{p.direction}_port"
            body = f">{escape(desc)}</{tag}>" if desc else "/>"
            lines.append(f"{inner}{indent}<{tag} {attrs}{body}")
        lines.append(f"{inner}</{d.category}>")
    lines.append(f"{indent}</TreeNodesModel>")
    return lines


def groot_model(nodes: Iterable[NodeDoc]) -> str:
    """A stand-alone Groot2 node model file (load it in Groot2 with the tree files)."""
    body = "\n".join(model_lines(nodes))
    return f'<?xml version="1.0" encoding="UTF-8"?>\n<root BTCPP_format="4">\n{body}\n</root>\n'


def used_tags(path: Path) -> set[str]:
    """Node tags used in the BehaviorTree elements of one file (includes not followed)."""
    root = parse_xml(path.read_bytes(), str(path))
    tags: set[str] = set()
    for bt in root.children:
        if bt.tag != "BehaviorTree":
            continue
        for node in bt.iter()[1:]:
            tag = node.attrib.get("ID", "") if node.tag in GENERIC_TAGS else node.tag
            if tag and tag != "SubTree":
                tags.add(tag)
    return tags


def file_model(path: Path, registry: Mapping[str, type]) -> list[NodeDoc]:
    """The custom (non built-in) registered nodes one tree file uses."""
    tags = used_tags(path)
    return [d for d in catalogue(registry) if d.tag in tags and not d.builtin]


_MODEL_BLOCK = re.compile(
    r"\n?[ \t]*<!-- Groot2 node model[^>]*-->\n[ \t]*<TreeNodesModel>.*?</TreeNodesModel>[ \t]*\n?"
    r"|\n?[ \t]*<TreeNodesModel>.*?</TreeNodesModel>[ \t]*\n?",
    re.DOTALL,
)
MODEL_COMMENT = (
    "<!-- Groot2 node model of the custom nodes used here: regenerate it (docs/trees.md), "
    "do not edit -->"
)


def embedded_model(text: str) -> str | None:
    """The model block a tree file carries (comment and element), or None."""
    m = _MODEL_BLOCK.search(text)
    return m.group(0).strip("\n") if m else None


def model_block(nodes: Iterable[NodeDoc]) -> str:
    return "\n".join([f"  {MODEL_COMMENT}", *model_lines(nodes)])


def embed_model(path: Path, registry: Mapping[str, type]) -> bool:
    """Write the file's model into it (replacing an old one, else before ``</root>``), leaving
    the rest of the text as it is; True when the file changed."""
    text = path.read_text()
    block = model_block(file_model(path, registry))
    m = _MODEL_BLOCK.search(text)
    if m:
        before, after = text[: m.start()], text[m.end() :]
    else:
        end = text.rindex("</root>")
        before, after = text[:end], text[end:]
    new = before.rstrip("\n") + "\n\n" + block + "\n" + after.lstrip("\n")
    if new == text:
        return False
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(new)
    tmp.replace(path)
    return True
