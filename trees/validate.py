"""Validation of a tree file before py_trees builds it: every problem is one line
``file:line: <Tag name='...'>: reason`` (malformed XML, unknown node, unknown or missing port,
a value of the wrong type, out of range or not finite, a wrong number of children, a blackboard
key that a node reads and no node writes, an unknown subtree, a script that does not parse).

The pass also normalises the document for py_trees' parser: ``<Action ID="X">`` becomes ``<X>``,
pre/post-condition attributes and ``_autoremap`` are taken out (the loader binds them itself),
an autoremapped SubTree gets an explicit ``key="{key}"`` for every key its subtree uses, and
every node gets a name unique among its siblings.
"""

from __future__ import annotations

import inspect
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import py_trees
from py_trees.ports import PortsMixin

from behaviors.script import Program, ScriptError, parse
from behaviors.scripting import POST_CONDITIONS, PRE_CONDITIONS, Script
from trees.ports import check_value, node_params
from trees.source import TreeError, XNode, read_with_includes

_KEY = re.compile(r"^\{(@?[A-Za-z_][A-Za-z0-9_/.]*)\}$")

GENERIC_TAGS = ("Action", "Condition", "Decorator", "Control")
"""BT.CPP's generic spellings: ``<Action ID="Perceive"/>`` is ``<Perceive/>``."""

CONDITION_ATTRS = PRE_CONDITIONS + POST_CONDITIONS


@dataclass
class Scope:
    """Where a (sub)tree's keys live: its namespace, the SubTree's remappings and, for an
    ``_autoremap`` SubTree, the parent scope that any other key falls through to."""

    ns: str
    remap: dict[str, str]
    parent: Scope | None = None
    fallthrough: set[str] = field(default_factory=set)

    def resolve(self, key: str) -> str:
        """Absolute blackboard key of ``{key}`` (or a script variable) in this scope."""
        if key.startswith("@"):
            return "/" + key[1:]
        if key in self.remap:
            return self.remap[key]
        if self.parent is not None:
            self.fallthrough.add(key)
            return self.parent.resolve(key)
        return self.ns.rstrip("/") + "/" + key


@dataclass(frozen=True)
class _Access:
    key: str
    node: XNode
    what: str
    """``port 'x'``, ``code`` or a condition attribute."""
    order: tuple[int, int]
    name: str


@dataclass
class Validation:
    """A validated tree: the document for py_trees and what the loader binds after building."""

    doc: ET.Element
    main: str
    node_lines: dict[str, tuple[str, int]]
    """py_trees node name -> (file, line) of its XML element."""
    scopes: dict[str, Scope]
    """py_trees node name -> the scope its keys and script variables resolve in."""
    conditions: dict[str, tuple[Scope, dict[str, Program]]]
    """py_trees node name -> its pre/post-condition scripts and the scope they run in."""
    conditioned_tags: set[str]
    includes: list[Path]
    problems: list[str]
    warnings: list[str]


@dataclass
class _Ctx:
    registry: Mapping[str, type]
    trees: dict[str, XNode]
    collect: bool
    writes: dict[str, list[_Access]] = field(default_factory=dict)
    reads: list[_Access] = field(default_factory=list)
    node_lines: dict[str, tuple[str, int]] = field(default_factory=dict)
    scopes: dict[str, Scope] = field(default_factory=dict)
    conditions: dict[str, tuple[Scope, dict[str, Program]]] = field(default_factory=dict)
    conditioned_tags: set[str] = field(default_factory=set)
    problems: list[str] = field(default_factory=list)
    order: int = 0

    def fail(self, exc: TreeError) -> None:
        if not self.collect:
            raise exc
        if str(exc) not in self.problems:
            self.problems.append(str(exc))


def _parse_script(node: XNode, what: str, code: str) -> Program:
    try:
        return parse(code)
    except ScriptError as exc:
        raise TreeError(f"{node.where()}: {what}: {exc}") from None


def _record_script(
    prog: Program, node: XNode, what: str, scope: Scope, order: int, ctx: _Ctx
) -> None:
    for i, acc in enumerate(prog.accesses):
        a = _Access(scope.resolve(acc.name), node, what, (order, i), acc.name)
        if acc.write:
            ctx.writes.setdefault(a.key, []).append(a)
        else:
            ctx.reads.append(a)


SUBTREE_NODES: dict[str, str] = {"AlignToFace": "align.xml"}
"""Former leaves that are shipped subtrees now, with the tree file that holds each."""


# --- the walk -------------------------------------------------------------------------------------
def _check_node(node: XNode, ctx: _Ctx, scope: Scope, order: int) -> None:
    tag = node.tag
    n_children = len(node.children)
    if tag not in ctx.registry and (tag in ctx.trees or tag in SUBTREE_NODES):
        where = f' (<include path="{SUBTREE_NODES[tag]}"/>)' if tag not in ctx.trees else ""
        raise TreeError(
            f"{node.where()}: '{tag}' is a subtree, not a node: write "
            f'<SubTree ID="{tag}" .../>{where}'
        )
    if tag not in ctx.registry:
        known = sorted(set(ctx.registry) | {"SubTree"})
        raise TreeError(f"{node.where()}: unknown node '{tag}' (known: {', '.join(known)})")
    cls = ctx.registry[tag]
    if not (inspect.isclass(cls) and issubclass(cls, PortsMixin)):
        raise TreeError(f"{node.where()}: registry entry for '{tag}' is not a ported behaviour")
    is_dec = issubclass(cls, py_trees.decorators.Decorator)
    is_comp = issubclass(cls, py_trees.composites.Composite)
    if is_dec and n_children != 1:
        raise TreeError(f"{node.where()}: a decorator takes exactly one child, found {n_children}")
    if is_comp and n_children == 0:
        raise TreeError(f"{node.where()}: a composite needs at least one child")
    if not (is_dec or is_comp) and n_children:
        raise TreeError(f"{node.where()}: {tag} is a leaf and takes no children")
    if tag == "RecoveryNode" and n_children != 2:
        raise TreeError(
            f"{node.where()}: RecoveryNode takes exactly 2 children (action, recovery), found {n_children}"
        )
    ins, outs, params = cls.input_ports(), cls.output_ports(), node_params(cls)
    for attr, value in node.attrib.items():
        if attr == "name":
            continue
        m = _KEY.match(value)
        if "{" in value and not m:
            raise TreeError(f'{node.where()}: {attr}="{value}" is not a valid {{key}} reference')
        if attr in ins:
            if m:
                key = scope.resolve(m.group(1))
                ctx.reads.append(_Access(key, node, f"port '{attr}'", (order, 0), m.group(1)))
            else:
                check_value(node, attr, value, ins[attr])
        elif attr in outs:
            if not m:
                raise TreeError(
                    f"{node.where()}: output port '{attr}' must name a blackboard key, e.g. {attr}=\"{{{attr}}}\""
                )
            key = scope.resolve(m.group(1))
            acc = _Access(key, node, f"port '{attr}'", (order, 1), m.group(1))
            ctx.writes.setdefault(key, []).append(acc)
        elif attr in params:
            if m:
                raise TreeError(f"{node.where()}: {attr} must be a constant")
            check_value(node, attr, value, params[attr])
            if attr == "code" and issubclass(cls, Script):
                _record_script(_parse_script(node, "code", value), node, "code", scope, order, ctx)
        else:
            known = sorted(set(ins) | set(outs) | set(params))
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
    for port_name, info in params.items():
        if info.required and port_name not in node.attrib:
            raise TreeError(f"{node.where()}: missing required attribute '{port_name}'")


def _conditions(node: XNode, ctx: _Ctx, scope: Scope, order: int) -> dict[str, Program]:
    progs: dict[str, Program] = {}
    for attr, code in node.conditions.items():
        try:
            prog = _parse_script(node, attr, code)
        except TreeError as exc:
            ctx.fail(exc)
            continue
        progs[attr] = prog
        if attr in PRE_CONDITIONS:
            _record_script(prog, node, attr, scope, order, ctx)
    return progs


def _record_post(progs: dict[str, Program], node: XNode, scope: Scope, ctx: _Ctx) -> None:
    ctx.order += 1
    for attr, prog in progs.items():
        if attr in POST_CONDITIONS:
            _record_script(prog, node, attr, scope, ctx.order, ctx)


def _bind_conditions(
    ctx: _Ctx, full: str, tag: str, scope: Scope, progs: dict[str, Program], node: XNode
) -> None:
    if not progs:
        return
    if full in ctx.conditions:
        raise TreeError(
            f"{node.where()}: both the SubTree and its subtree's root carry pre/post-conditions; keep one"
        )
    ctx.conditions[full] = (scope, progs)
    ctx.conditioned_tags.add(tag)


def _visit(node: XNode, ctx: _Ctx, scope: Scope, prefix: str, stack: tuple[str, ...]) -> None:
    name = node.attrib.get("name", "")
    full = f"{prefix}.{name}" if prefix else name
    ctx.order += 1
    order = ctx.order
    if node.tag == "SubTree":
        try:
            _visit_subtree(node, ctx, scope, full, order, stack)
        except TreeError as exc:
            ctx.fail(exc)
        return
    ctx.node_lines[full] = (node.file, node.line)
    ctx.scopes[full] = scope
    try:
        _check_node(node, ctx, scope, order)
    except TreeError as exc:
        ctx.fail(exc)
    progs = _conditions(node, ctx, scope, order)
    try:
        _bind_conditions(ctx, full, node.tag, scope, progs, node)
    except TreeError as exc:
        ctx.fail(exc)
    for child in node.children:
        _visit(child, ctx, scope, full, stack)
    _record_post(progs, node, scope, ctx)


def _visit_subtree(
    node: XNode, ctx: _Ctx, scope: Scope, full: str, order: int, stack: tuple[str, ...]
) -> None:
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
    bt = ctx.trees[tid]
    if len(bt.children) != 1:
        raise TreeError(
            f"{bt.where()}: a BehaviorTree holds exactly one root node, found {len(bt.children)}"
        )
    name = node.attrib["name"]
    sub_ns = scope.ns.rstrip("/") + "/" + name
    sub_remap: dict[str, str] = {}
    for attr, value in node.attrib.items():
        if attr in ("ID", "name"):
            continue
        m = _KEY.match(value)
        if "{" in value and not m:
            raise TreeError(f'{node.where()}: {attr}="{value}" is not a valid {{key}} reference')
        if m:
            sub_remap[attr] = scope.resolve(m.group(1))
        else:  # a constant handed to the subtree: py_trees stores it under its own key
            sub_remap[attr] = f"{sub_ns}/__const__/{attr}"
            acc = _Access(sub_remap[attr], node, f"port '{attr}'", (order, 0), attr)
            ctx.writes.setdefault(sub_remap[attr], []).append(acc)
    ctx.node_lines[full] = (node.file, node.line)
    sub_scope = Scope(sub_ns, sub_remap, parent=scope if node.autoremap else None)
    progs = _conditions(node, ctx, scope, order)
    root = bt.children[0]
    _bind_conditions(ctx, f"{full}.{root.attrib['name']}", root.tag, scope, progs, node)
    _visit(root, ctx, sub_scope, full, stack + (tid,))
    _record_post(progs, node, scope, ctx)
    for key in sorted(sub_scope.fallthrough):
        if key not in node.attrib and "/" not in key and "." not in key:
            node.attrib[key] = "{" + key + "}"


# --- preparation ----------------------------------------------------------------------------------
def _prepare(node: XNode, ctx: _Ctx) -> None:
    """Generic tags to their ID, condition and ``_autoremap`` attributes out of ``attrib``."""
    for child in node.children:
        try:
            if child.tag in GENERIC_TAGS:
                tid = child.attrib.pop("ID", None)
                if not tid:
                    raise TreeError(f'{child.where()}: <{child.tag}> needs ID="<node>"')
                child.tag = tid
            for attr in [a for a in child.attrib if a.startswith("_")]:
                value = child.attrib.pop(attr)
                if attr in CONDITION_ATTRS:
                    child.conditions[attr] = value
                elif attr == "_autoremap" and child.tag == "SubTree":
                    flag = value.strip().lower()
                    if flag not in ("true", "false", "1", "0"):
                        raise TreeError(f'{child.where()}: _autoremap="{value}" is not a bool')
                    child.autoremap = flag in ("true", "1")
                else:
                    known = ", ".join(CONDITION_ATTRS + ("_autoremap (SubTree)",))
                    raise TreeError(f"{child.where()}: unknown attribute '{attr}' ({known})")
        except TreeError as exc:
            ctx.fail(exc)
        _prepare(child, ctx)


def _name_nodes(node: XNode, ctx: _Ctx) -> None:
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
            if "." in child.attrib["name"]:
                ctx.fail(TreeError(f"{child.where()}: a name cannot contain '.'"))
        _name_nodes(child, ctx)
    seen: dict[str, XNode] = {}
    for child in node.children:
        n = child.attrib["name"]
        if n in seen:
            ctx.fail(
                TreeError(
                    f"{child.where()}: another sibling (line {seen[n].line}) has the same name '{n}'"
                )
            )
        seen[n] = child


def _to_et(node: XNode) -> ET.Element:
    el = ET.Element(node.tag, dict(node.attrib))
    for c in node.children:
        el.append(_to_et(c))
    return el


def _data_flow(ctx: _Ctx, provided: set[str], caller_keys: bool = False) -> list[str]:
    """Keys read and never written are problems (``caller_keys``: inputs the caller of a
    library subtree writes); read before the first write (in tick order, depth first) is a
    warning (ports fall back to their defaults, scripts fail)."""
    warnings: list[str] = []
    for acc in ctx.reads:
        if acc.key in provided:
            continue
        writers = ctx.writes.get(acc.key)
        if not writers and caller_keys:
            continue
        if not writers:
            if acc.what.startswith("port"):
                msg = f"{acc.node.where()}: {acc.what} reads blackboard key '{acc.key}', which no node writes"
            else:
                msg = f"{acc.node.where()}: {acc.what}: variable '{acc.name}' (blackboard key '{acc.key}') is read but no node writes it"
            ctx.fail(TreeError(msg))
            continue
        first = min(writers, key=lambda w: w.order)
        if first.order > acc.order:
            msg = (
                f"{acc.node.where()}: {acc.what} reads '{acc.key}' before any node writes it "
                f"(in tick order; first written by {first.node.where().split(': ', 1)[1]} "
                f"at line {first.node.line})"
            )
            if msg not in warnings:
                warnings.append(msg)
    return warnings


def validate(
    path: Path,
    registry: Mapping[str, type],
    provided_keys: Iterable[str] = (),
    collect: bool = False,
    main_tree: str | None = None,
    caller_keys: bool = False,
) -> Validation:
    """Validate ``path``. ``collect``: gather every problem in ``problems`` instead of raising at
    the first (``bridge-inspect tree check``); malformed XML and includes still raise.
    ``main_tree``: validate that BehaviorTree instead of the file's main tree; ``caller_keys``:
    it is a library subtree, so keys it reads and never writes come from its caller."""
    src = read_with_includes(path)
    root, trees_list = src.root, src.trees
    trees: dict[str, XNode] = {}
    ctx = _Ctx(registry=registry, trees=trees, collect=collect)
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
    main = (
        main_tree
        or root.attrib.get("main_tree_to_execute")
        or (next(iter(trees)) if len(trees) == 1 else None)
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
                ctx.fail(
                    TreeError(f"{bt.where()}: BehaviorTree attribute '{attr}' is not supported")
                )
        _prepare(bt, ctx)
        _name_nodes(bt, ctx)
    main_bt = trees[main]
    if len(main_bt.children) != 1:
        raise TreeError(
            f"{main_bt.where()}: a BehaviorTree holds exactly one root node, found {len(main_bt.children)}"
        )
    _visit(main_bt.children[0], ctx, Scope("/", {}), "", (main,))
    provided = {k if k.startswith("/") else "/" + k for k in provided_keys}
    warnings = _data_flow(ctx, provided, caller_keys)
    doc = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": main})
    for bt in trees.values():
        doc.append(_to_et(bt))
    return Validation(
        doc=doc,
        main=main,
        node_lines=ctx.node_lines,
        scopes=ctx.scopes,
        conditions=ctx.conditions,
        conditioned_tags=ctx.conditioned_tags,
        includes=src.includes,
        problems=ctx.problems,
        warnings=warnings,
    )
