"""Load BehaviorTree.CPP v4 XML mission trees into py_trees.

The tree is built by py_trees 2.6's ``py_trees.parsers.behaviour_tree_xml`` from an explicit node
registry (``behaviors.NODES``; ports declared on each class). Because that parser is experimental
and reports errors without positions, a validation pass (``trees.validate``) runs first on a
line-numbered copy of the file and turns every problem into one line
``file:line: <Tag name='...'>: reason``. After py_trees has built the tree, the loader binds what
its parser does not know: the scope (namespace, remappings, ``_autoremap``) in which each
``Script`` resolves variables, and each node's pre/post-condition scripts.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import py_trees

from behaviors.scripting import BlackboardEnv, Conditioned, Script, with_conditions
from trees.source import (
    TREE_PATH_ENV,
    TREES_DIR,
    TreeError,
    XNode,
    find_include,
    include_search_path,
    parse_xml,
    read_with_includes,
    resolve_tree_path,
    shipped_trees,
)
from trees.validate import Validation, validate

__all__ = [
    "TREES_DIR",
    "TREE_PATH_ENV",
    "LoadedTree",
    "TreeCheck",
    "TreeError",
    "XNode",
    "check_tree",
    "find_include",
    "include_search_path",
    "load_tree",
    "load_tree_string",
    "parse_xml",
    "resolve_tree_path",
    "shipped_trees",
    "validate",
]


@dataclass
class LoadedTree:
    """A built tree and where each of its nodes came from."""

    root: py_trees.behaviour.Behaviour
    path: Path
    main_tree_id: str
    node_lines: dict[str, tuple[str, int]]
    """py_trees node name -> (file, line) of its XML element."""
    includes: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    """Data-flow warnings (a key read before any node writes it, in tick order)."""

    def where(self, node: py_trees.behaviour.Behaviour) -> str:
        file, line = self.node_lines.get(node.name, (str(self.path), 0))
        return f"{file}:{line}: <{type(node).__name__} name='{node.name.split('.')[-1]}'>"


def _default_registry() -> Mapping[str, type]:
    from behaviors import NODES

    return NODES


def _build(path: Path, v: Validation, registry: Mapping[str, type]) -> py_trees.behaviour.Behaviour:
    from py_trees.parsers.behaviour_tree_xml import parse_behaviour_tree_xml

    reg = dict(registry)
    for tag in v.conditioned_tags:
        reg[tag] = with_conditions(reg[tag])
    fd, tmp = tempfile.mkstemp(suffix=".xml", prefix="tree_")
    try:
        with os.fdopen(fd, "wb") as f:
            ET.ElementTree(v.doc).write(f, encoding="utf-8", xml_declaration=True)
        try:
            root = parse_behaviour_tree_xml(tmp, main_tree_id=v.main, node_registry=reg)
        except TreeError:
            raise
        except Exception as exc:  # the parser's own checks: map back to the file as well as we can
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            line = next((ln for n, (_, ln) in v.node_lines.items() if n and n in msg), 0)
            raise TreeError(f"{path}:{line}: {msg}") from exc
    finally:
        os.unlink(tmp)
    _bind(path, root, v)
    return root


def _bind(path: Path, root: py_trees.behaviour.Behaviour, v: Validation) -> None:
    """Give Script nodes their scope and conditioned nodes their scripts, by py_trees name."""
    bound = 0
    for node in root.iterate():
        scope = v.scopes.get(node.name)
        if isinstance(node, Script):
            if scope is None:
                raise TreeError(f"{path}:0: Script '{node.name}' has no scope (loader bug)")
            node.bind_scope(scope.resolve)
        cond = v.conditions.get(node.name)
        if cond is not None:
            if not isinstance(node, Conditioned):
                raise TreeError(f"{path}:0: '{node.name}' cannot take conditions (loader bug)")
            node.bind_conditions(cond[1], BlackboardEnv(cond[0].resolve))
            bound += 1
    if bound != len(v.conditions):
        missing = sorted(set(v.conditions) - {n.name for n in root.iterate()})
        raise TreeError(f"{path}:0: pre/post-conditions not bound to {missing} (loader bug)")


def load_tree(
    path_or_name: str | os.PathLike,
    registry: Mapping[str, type] | None = None,
    provided_keys: Iterable[str] = (),
) -> LoadedTree:
    """Validate and build a tree file (a path or a shipped tree's name). ``registry`` defaults to
    ``behaviors.NODES``; add your own ported classes with ``{**NODES, "MyNode": MyNode}``."""
    registry = _default_registry() if registry is None else registry
    path = resolve_tree_path(path_or_name)
    v = validate(path, registry, provided_keys)
    root = _build(path, v, registry)
    return LoadedTree(
        root=root,
        path=path,
        main_tree_id=v.main,
        node_lines=v.node_lines,
        includes=v.includes,
        warnings=v.warnings,
    )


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


@dataclass
class TreeCheck:
    """What ``bridge-inspect tree check`` reports on one file."""

    path: Path
    problems: list[str]
    warnings: list[str]
    includes: list[Path]
    nodes: int
    """Nodes of the built tree (0 when it does not build)."""

    @property
    def ok(self) -> bool:
        return not self.problems


def check_tree(
    path_or_name: str | os.PathLike,
    registry: Mapping[str, type] | None = None,
    provided_keys: Iterable[str] = (),
) -> TreeCheck:
    """Validate a tree without running it: every problem found (not only the first), the
    data-flow warnings, the includes; the tree is built (nothing is set up) when it validates.
    A file of subtrees without a main tree (``recoveries.xml``) has each of its trees checked,
    the keys a subtree reads and never writes taken as its inputs (its caller writes them)."""
    registry = _default_registry() if registry is None else registry
    path = resolve_tree_path(path_or_name)
    try:
        src = read_with_includes(path)
    except TreeError as exc:
        return TreeCheck(path, [str(exc)], [], [], 0)
    mains: list[str | None] = [None]
    if "main_tree_to_execute" not in src.root.attrib and len(src.trees) > 1:
        mains = [bt.attrib.get("ID") for bt in src.trees if bt.file == str(path)]
    report = TreeCheck(path, [], [], src.includes, 0)
    for main in mains:
        try:
            v = validate(
                path, registry, provided_keys, collect=True, main_tree=main, caller_keys=bool(main)
            )
        except TreeError as exc:
            report.problems.append(str(exc))
            continue
        report.problems += [p for p in v.problems if p not in report.problems]
        report.warnings += [w for w in v.warnings if w not in report.warnings]
        if not v.problems:
            try:
                root = _build(path, v, registry)
            except TreeError as exc:
                report.problems.append(str(exc))
                continue
            report.nodes += sum(1 for _ in root.iterate())
    if report.problems:
        report.nodes = 0
    return report
