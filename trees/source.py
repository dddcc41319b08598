"""Reading tree files: line-numbered XML, the include search path, shipped tree names.

Includes (``<include path="..."/>``, also ``<Include file=...>`` / ``<Import src=...>``) are looked
up in the including file's folder, then in each folder of ``BRIDGE_INSPECT_TREE_PATH``
(``os.pathsep``-separated), then in the shipped ``trees/`` folder, so a shipped tree copied
anywhere still finds ``recoveries.xml``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

TREES_DIR = Path(__file__).resolve().parent
"""Folder of the shipped trees (``trees/*.xml``)."""

TREE_PATH_ENV = "BRIDGE_INSPECT_TREE_PATH"
"""Environment variable: extra folders searched for included (and named) tree files."""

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
    conditions: dict[str, str] = field(default_factory=dict)
    """Pre/post-condition scripts (``_skipIf`` ...), moved out of ``attrib`` by the loader."""
    autoremap: bool = False
    """``_autoremap="true"`` on a SubTree (moved out of ``attrib``)."""

    def where(self) -> str:
        name = None if self.auto_named else (self.attrib.get("name") or self.attrib.get("ID"))
        label = f"<{self.tag} name='{name}'>" if name else f"<{self.tag}>"
        return f"{self.file}:{self.line}: {label}"

    def iter(self) -> list[XNode]:
        """This element and all below it, in document order."""
        out = [self]
        for c in self.children:
            out.extend(c.iter())
        return out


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


def tree_path_dirs() -> list[Path]:
    """The folders of ``BRIDGE_INSPECT_TREE_PATH``, in order."""
    return [Path(d) for d in os.environ.get(TREE_PATH_ENV, "").split(os.pathsep) if d]


def include_search_path(including_file: Path) -> list[Path]:
    """Where an include of ``including_file`` is looked for, in order."""
    dirs = [including_file.parent, *tree_path_dirs(), TREES_DIR]
    out: list[Path] = []
    for d in dirs:
        if d.resolve() not in {o.resolve() for o in out}:
            out.append(d)
    return out


def find_include(src: str, including_file: Path) -> Path | None:
    """The file an include names (absolute, or the first hit on the search path)."""
    if Path(src).is_absolute():
        return Path(src) if Path(src).is_file() else None
    for d in include_search_path(including_file):
        if (d / src).is_file():
            return d / src
    return None


def resolve_tree_path(name: str | os.PathLike) -> Path:
    """A path, or the name of a tree (``inspect_columns`` or ``inspect_columns.xml``) in a
    ``BRIDGE_INSPECT_TREE_PATH`` folder or among the shipped trees."""
    p = Path(name)
    if p.exists():
        return p
    if p.parent == Path("."):
        for d in (*tree_path_dirs(), TREES_DIR):
            for cand in (d / p.name, d / f"{p.name}.xml"):
                if cand.is_file():
                    return cand
    raise FileNotFoundError(f"tree file not found: {name} (shipped: {', '.join(shipped_trees())})")


def shipped_trees() -> list[str]:
    """Names of the shipped mission trees (files with a ``main_tree_to_execute``)."""
    return sorted(
        p.stem for p in TREES_DIR.glob("*.xml") if "main_tree_to_execute" in p.read_text()
    )


@dataclass
class TreeSource:
    """A tree file read with its includes: the root element, every BehaviorTree element, and the
    files it pulled in (in the order they were first included)."""

    root: XNode
    trees: list[XNode]
    includes: list[Path]


def read_with_includes(path: Path, seen: set[Path] | None = None) -> TreeSource:
    """Root element of ``path`` and all BehaviorTree elements, includes inlined."""
    seen = seen if seen is not None else set()
    rpath = path.resolve()
    if rpath in seen:
        return TreeSource(XNode("root", {}, 0, str(path)), [], [])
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
    includes: list[Path] = []
    for child in root.children:
        if child.tag == "BehaviorTree":
            trees.append(child)
        elif child.tag.lower() in ("include", "import"):
            src = child.attrib.get("path") or child.attrib.get("file") or child.attrib.get("src")
            if not src:
                raise TreeError(f"{child.where()}: needs a path attribute")
            inc = find_include(src, path)
            if inc is None:
                where = ", ".join(str(d) for d in include_search_path(path))
                raise TreeError(
                    f"{child.where()}: included file not found: {src} (searched: {where})"
                )
            sub = read_with_includes(inc, seen)
            trees.extend(sub.trees)
            includes.extend(p for p in (inc, *sub.includes) if p not in includes)
        elif child.tag in SKIPPED_SECTIONS:
            continue
        else:
            raise TreeError(
                f"{child.where()}: unexpected top-level element (BehaviorTree, include or TreeNodesModel)"
            )
    return TreeSource(root, trees, includes)
