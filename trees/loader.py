"""Load BehaviorTree.CPP v4 XML mission trees into py_trees.

The tree is built by py_trees 2.6's ``py_trees.parsers.behaviour_tree_xml`` from an explicit node
registry (``behaviors.NODES``; ports declared on each class). Because that parser is experimental
and reports errors without positions, a validation pass runs first on a line-numbered copy of the
file (expat) and turns every problem into one line ``file:line: <Tag name='...'>: reason``:
malformed XML, unknown node, unknown or missing port, a value of the wrong type, a wrong number
of children, a blackboard key that a node reads and no node writes, an unknown subtree.
"""

from __future__ import annotations

import inspect
import os
import re
import tempfile
import typing
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.parsers import expat

import py_trees
from py_trees.ports import PortsMixin
from py_trees.ports_utils import convert_str_to_type

TREES_DIR = Path(__file__).resolve().parent
"""Folder of the shipped trees (``trees/*.xml``)."""

_KEY = re.compile(r"^\{([A-Za-z_][A-Za-z0-9_/.]*)\}$")

BUILTIN_COMPOSITES = {
    "Sequence": ("memory",),
    "Fallback": ("memory",),
    "Selector": ("memory",),
    "Parallel": ("policy",),
}
"""Composites py_trees' parser builds itself, with the attributes it understands."""

BUILTIN_DECORATORS = {"Inverter": ()}
"""Decorators from py_trees the trees may use by their BT.CPP name."""

SKIPPED_SECTIONS = {"TreeNodesModel"}
"""Top-level sections BT.CPP/Groot2 write that carry no behaviour."""


class TreeError(ValueError):
    """A tree file problem; the message names file, line and node."""


@dataclass
class XNode:
    """One XML element with the line it starts on."""

    tag: str
    attrib: dict[str, str]
    line: int
    file: str
    children: list[XNode] = field(default_factory=list)
    auto_named: bool = False
    """True when the loader gave the node its name (error messages then show the tag only)."""

    def where(self) -> str:
        name = None if self.auto_named else (self.attrib.get("name") or self.attrib.get("ID"))
        label = f"<{self.tag} name='{name}'>" if name else f"<{self.tag}>"
        return f"{self.file}:{self.line}: {label}"


@dataclass
class LoadedTree:
    """A built tree and where each of its nodes came from."""

    root: py_trees.behaviour.Behaviour
    path: Path
    main_tree_id: str
    node_lines: dict[str, tuple[str, int]]
    """py_trees node name -> (file, line) of its XML element."""

    def where(self, node: py_trees.behaviour.Behaviour) -> str:
        file, line = self.node_lines.get(node.name, (str(self.path), 0))
        return f"{file}:{line}: <{type(node).__name__} name='{node.name.split('.')[-1]}'>"


# --- reading --------------------------------------------------------------------------------------
def parse_xml(text: str | bytes, file: str) -> XNode:
    """Parse XML keeping line numbers; malformed or truncated XML raises TreeError(file:line)."""
    parser = expat.ParserCreate()
    stack: list[XNode] = []
    roots: list[XNode] = []

    def start(tag: str, attrs: dict[str, str]) -> None:
        node = XNode(tag, dict(attrs), parser.CurrentLineNumber, file)
        (stack[-1].children if stack else roots).append(node)
        stack.append(node)

    def end(tag: str) -> None:
        stack.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        raise TreeError(
            f"{file}:{exc.lineno}: malformed XML: {expat.ErrorString(exc.code)}"
        ) from None
    if not roots:
        raise TreeError(f"{file}:1: empty tree file")
    return roots[0]


def resolve_tree_path(name: str | os.PathLike) -> Path:
    """A path, or the name of a shipped tree (``inspect_columns`` or ``inspect_columns.xml``)."""
    p = Path(name)
    if p.exists():
        return p
    if p.parent == Path("."):
        for cand in (TREES_DIR / p.name, TREES_DIR / f"{p.name}.xml"):
            if cand.is_file():
                return cand
    raise FileNotFoundError(f"tree file not found: {name} (shipped: {', '.join(shipped_trees())})")


def shipped_trees() -> list[str]:
    """Names of the shipped mission trees (files with a ``main_tree_to_execute``)."""
    return sorted(
        p.stem for p in TREES_DIR.glob("*.xml") if "main_tree_to_execute" in p.read_text()
    )


def _read_with_includes(path: Path, seen: set[Path] | None = None) -> tuple[XNode, list[XNode]]:
    """Root element of ``path`` and all BehaviorTree elements, includes (``<include path=...>``,
    ``<Include file=...>``, ``<Import src=...>``) inlined."""
    seen = seen or set()
    rpath = path.resolve()
    if rpath in seen:
        return XNode("root", {}, 0, str(path)), []
    seen.add(rpath)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"tree file not found: {path}") from None
    root = parse_xml(data, str(path))
    if root.tag != "root":
        raise TreeError(f'{root.where()}: the top element must be <root BTCPP_format="4">')
    fmt = root.attrib.get("BTCPP_format")
    if fmt is not None and fmt != "4":
        raise TreeError(f'{root.where()}: BTCPP_format="{fmt}" is not supported (use 4)')
    trees: list[XNode] = []
    for child in root.children:
        if child.tag == "BehaviorTree":
            trees.append(child)
        elif child.tag.lower() in ("include", "import"):
            src = child.attrib.get("path") or child.attrib.get("file") or child.attrib.get("src")
            if not src:
                raise TreeError(f"{child.where()}: needs a path attribute")
            inc = (path.parent / src) if not Path(src).is_absolute() else Path(src)
            if not inc.exists():
                raise TreeError(f"{child.where()}: included file not found: {src}")
            trees.extend(_read_with_includes(inc, seen)[1])
        elif child.tag in SKIPPED_SECTIONS:
            continue
        else:
            raise TreeError(
                f"{child.where()}: unexpected top-level element (BehaviorTree, include or TreeNodesModel)"
            )
    return root, trees


# --- validation -----------------------------------------------------------------------------------
@dataclass
class _Ctx:
    registry: Mapping[str, type]
    trees: dict[str, XNode]
    writes: dict[str, list[XNode]] = field(default_factory=dict)
    reads: list[tuple[str, XNode, str]] = field(default_factory=list)
    node_lines: dict[str, tuple[str, int]] = field(default_factory=dict)


def _type_name(t: Any) -> str:
    return getattr(t, "__name__", str(t))


def _check_value(node: XNode, attr: str, value: str, data_type: Any) -> None:
    if data_type in (typing.Any, object) or not isinstance(data_type, type):
        return
    if data_type is bool:
        if value.strip().lower() not in ("true", "false", "1", "0"):
            raise TreeError(f'{node.where()}: {attr}="{value}" is not a bool (true/false)')
        return
    if data_type in (int, float, str):
        try:
            data_type(value)
        except ValueError:
            raise TreeError(
                f'{node.where()}: {attr}="{value}" is not a {data_type.__name__}'
            ) from None
        return
    ok, _ = convert_str_to_type(value, data_type)
    if not ok:
        raise TreeError(
            f'{node.where()}: {attr}="{value}" is a constant, but port type {_type_name(data_type)} '
            "must come from the blackboard ({key})"
        )


def _resolve(key: str, remap: dict[str, str], ns: str) -> str:
    return remap.get(key, ns.rstrip("/") + "/" + key)


def _ctor_params(cls: type) -> dict[str, Any]:
    init = getattr(cls, "__init__")  # noqa: B009 - mypy: no unsound instance access
    sig = inspect.signature(cls)
    try:
        hints = typing.get_type_hints(init)
    except Exception:
        hints = {}
    skip = {"self", "name", "child", "children", "kwargs", "args", "behaviour_class_name"}
    return {p: hints.get(p, str) for p in sig.parameters if p not in skip}


def _visit(
    node: XNode, ctx: _Ctx, remap: dict[str, str], ns: str, prefix: str, stack: tuple[str, ...]
) -> None:
    tag = node.tag
    name = node.attrib.get("name", "")
    full = f"{prefix}.{name}" if prefix else name
    if tag == "SubTree":
        tid = node.attrib.get("ID")
        if not tid:
            raise TreeError(f"{node.where()}: SubTree needs an ID")
        if tid not in ctx.trees:
            raise TreeError(
                f"{node.where()}: unknown subtree ID '{tid}' (known: {', '.join(sorted(ctx.trees))})"
            )
        if tid in stack:
            raise TreeError(f"{node.where()}: subtree '{tid}' includes itself")
        if node.children:
            raise TreeError(f"{node.where()}: SubTree takes no children")
        sub_remap: dict[str, str] = {}
        for attr, value in node.attrib.items():
            if attr in ("ID", "name"):
                continue
            if attr == "_autoremap":
                raise TreeError(
                    f"{node.where()}: _autoremap is not supported; remap each port explicitly"
                )
            m = _KEY.match(value)
            if m:
                sub_remap[attr] = _resolve(m.group(1), remap, ns)
        sub_ns = ns.rstrip("/") + "/" + name
        ctx.node_lines[full] = (node.file, node.line)
        bt = ctx.trees[tid]
        if len(bt.children) != 1:
            raise TreeError(
                f"{bt.where()}: a BehaviorTree holds exactly one root node, found {len(bt.children)}"
            )
        _visit(bt.children[0], ctx, sub_remap, sub_ns, full, stack + (tid,))
        return
    ctx.node_lines[full] = (node.file, node.line)
    n_children = len(node.children)
    if tag in BUILTIN_COMPOSITES or tag in BUILTIN_DECORATORS:
        allowed = ("name",) + (BUILTIN_COMPOSITES.get(tag) or BUILTIN_DECORATORS.get(tag) or ())
        for attr, value in node.attrib.items():
            if attr not in allowed:
                raise TreeError(
                    f"{node.where()}: unknown attribute '{attr}' (allowed: {', '.join(allowed)})"
                )
            if attr == "memory":
                _check_value(node, attr, value, bool)
        if tag in BUILTIN_DECORATORS and n_children != 1:
            raise TreeError(
                f"{node.where()}: a decorator takes exactly one child, found {n_children}"
            )
        if tag in BUILTIN_COMPOSITES and n_children == 0:
            raise TreeError(f"{node.where()}: a composite needs at least one child")
    elif tag in ctx.registry:
        cls = ctx.registry[tag]
        if not (inspect.isclass(cls) and issubclass(cls, PortsMixin)):
            raise TreeError(f"{node.where()}: registry entry for '{tag}' is not a ported behaviour")
        is_dec = issubclass(cls, py_trees.decorators.Decorator)
        is_comp = issubclass(cls, py_trees.composites.Composite)
        if is_dec and n_children != 1:
            raise TreeError(
                f"{node.where()}: a decorator takes exactly one child, found {n_children}"
            )
        if not (is_dec or is_comp) and n_children:
            raise TreeError(f"{node.where()}: {tag} is a leaf and takes no children")
        if tag == "RecoveryNode" and n_children != 2:
            raise TreeError(
                f"{node.where()}: RecoveryNode takes exactly 2 children (action, recovery), found {n_children}"
            )
        ins, outs = cls.input_ports(), cls.output_ports()
        ctor = _ctor_params(cls) if (is_dec or is_comp) else {}
        for attr, value in node.attrib.items():
            if attr == "name":
                continue
            m = _KEY.match(value)
            if "{" in value and not m:
                raise TreeError(
                    f'{node.where()}: {attr}="{value}" is not a valid {{key}} reference'
                )
            if attr in ins:
                if m:
                    ctx.reads.append((_resolve(m.group(1), remap, ns), node, attr))
                else:
                    _check_value(node, attr, value, ins[attr].data_type)
            elif attr in outs:
                if not m:
                    raise TreeError(
                        f"{node.where()}: output port '{attr}' must name a blackboard key, e.g. {attr}=\"{{{attr}}}\""
                    )
                ctx.writes.setdefault(_resolve(m.group(1), remap, ns), []).append(node)
            elif attr in ctor:
                if m:
                    raise TreeError(f"{node.where()}: {attr} must be a constant")
                _check_value(node, attr, value, ctor[attr])
            else:
                known = sorted(set(ins) | set(outs) | set(ctor))
                raise TreeError(
                    f"{node.where()}: unknown port '{attr}' (ports: {', '.join(known) if known else 'none'})"
                )
        for port_name, info in ins.items():
            if info.required and not info.has_default and port_name not in node.attrib:
                raise TreeError(f"{node.where()}: missing required port '{port_name}'")
        for port_name, info in outs.items():
            if info.required and port_name not in node.attrib:
                raise TreeError(
                    f"{node.where()}: missing output port '{port_name}' (where to write it)"
                )
    else:
        known = sorted(
            set(ctx.registry) | set(BUILTIN_COMPOSITES) | set(BUILTIN_DECORATORS) | {"SubTree"}
        )
        raise TreeError(f"{node.where()}: unknown node '{tag}' (known: {', '.join(known)})")
    for child in node.children:
        _visit(child, ctx, remap, ns, full, stack)


def _name_nodes(node: XNode) -> None:
    """Give every element a name unique among its siblings (tag, tag_2 ...), so py_trees names
    are readable and each maps back to its line."""
    used: dict[str, int] = {}
    for child in node.children:
        if "name" not in child.attrib or not child.attrib["name"]:
            base = child.attrib.get("ID", child.tag) if child.tag == "SubTree" else child.tag
            k = used.get(base, 0) + 1
            used[base] = k
            child.attrib["name"] = base if k == 1 else f"{base}_{k}"
            child.auto_named = True
        else:
            used[child.attrib["name"]] = used.get(child.attrib["name"], 0) + 1
        _name_nodes(child)
    seen: dict[str, XNode] = {}
    for child in node.children:
        n = child.attrib["name"]
        if n in seen:
            raise TreeError(
                f"{child.where()}: another sibling (line {seen[n].line}) has the same name '{n}'"
            )
        seen[n] = child


def _to_et(node: XNode) -> ET.Element:
    el = ET.Element(node.tag, dict(node.attrib))
    for c in node.children:
        el.append(_to_et(c))
    return el


def validate(
    path: Path, registry: Mapping[str, type], provided_keys: Iterable[str] = ()
) -> tuple[ET.Element, str, dict[str, tuple[str, int]]]:
    """Validate ``path``; returns the normalised document for py_trees, the main tree ID and the
    node-name -> (file, line) map."""
    root, trees_list = _read_with_includes(path)
    trees: dict[str, XNode] = {}
    for bt in trees_list:
        tid = bt.attrib.get("ID")
        if not tid:
            raise TreeError(f"{bt.where()}: BehaviorTree needs an ID")
        if tid in trees:
            raise TreeError(
                f"{bt.where()}: BehaviorTree ID '{tid}' defined twice (line {trees[tid].line})"
            )
        trees[tid] = bt
    if not trees:
        raise TreeError(f"{root.where()}: no <BehaviorTree> in the file")
    main = root.attrib.get("main_tree_to_execute") or (
        next(iter(trees)) if len(trees) == 1 else None
    )
    if main is None:
        raise TreeError(f"{root.where()}: several trees; say which runs with main_tree_to_execute")
    if main not in trees:
        raise TreeError(
            f"{root.where()}: main_tree_to_execute='{main}' is not a BehaviorTree ID here"
        )
    for bt in trees.values():
        for attr in bt.attrib:
            if attr != "ID":
                raise TreeError(f"{bt.where()}: BehaviorTree attribute '{attr}' is not supported")
        _name_nodes(bt)
    ctx = _Ctx(registry=registry, trees=trees)
    main_bt = trees[main]
    if len(main_bt.children) != 1:
        raise TreeError(
            f"{main_bt.where()}: a BehaviorTree holds exactly one root node, found {len(main_bt.children)}"
        )
    _visit(main_bt.children[0], ctx, {}, "/", "", (main,))
    provided = {k if k.startswith("/") else "/" + k for k in provided_keys}
    for key, node, attr in ctx.reads:
        if key not in ctx.writes and key not in provided:
            raise TreeError(
                f"{node.where()}: port '{attr}' reads blackboard key '{key}', which no node writes"
            )
    doc = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": main})
    for bt in trees.values():
        doc.append(_to_et(bt))
    return doc, main, ctx.node_lines


def load_tree(
    path_or_name: str | os.PathLike,
    registry: Mapping[str, type] | None = None,
    provided_keys: Iterable[str] = (),
) -> LoadedTree:
    """Validate and build a tree file (a path or a shipped tree's name). ``registry`` defaults to
    ``behaviors.NODES``; add your own ported classes with ``{**NODES, "MyNode": MyNode}``."""
    from py_trees.parsers.behaviour_tree_xml import parse_behaviour_tree_xml

    if registry is None:
        from behaviors import NODES

        registry = NODES
    path = resolve_tree_path(path_or_name)
    doc, main, node_lines = validate(path, registry, provided_keys)
    fd, tmp = tempfile.mkstemp(suffix=".xml", prefix="tree_")
    try:
        with os.fdopen(fd, "wb") as f:
            ET.ElementTree(doc).write(f, encoding="utf-8", xml_declaration=True)
        try:
            root = parse_behaviour_tree_xml(tmp, main_tree_id=main, node_registry=dict(registry))
        except TreeError:
            raise
        except Exception as exc:  # the parser's own checks: map back to the file as well as we can
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            line = next((ln for n, (_, ln) in node_lines.items() if n and n in msg), 0)
            raise TreeError(f"{path}:{line}: {msg}") from exc
    finally:
        os.unlink(tmp)
    return LoadedTree(root=root, path=path, main_tree_id=main, node_lines=node_lines)


def load_tree_string(
    xml: str, registry: Mapping[str, type] | None = None, provided_keys: Iterable[str] = ()
) -> LoadedTree:
    """Build a tree from XML text (tests, notebooks); errors name ``<string>``."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "tree.xml"
        p.write_text(xml)
        try:
            return load_tree(p, registry, provided_keys)
        except TreeError as exc:
            raise TreeError(str(exc).replace(str(p), "<string>")) from None
