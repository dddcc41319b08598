"""The layering of docs/architecture.md holds: no module imports another that imports it back.

The package layers and purity rules are import-linter contracts (pyproject.toml, `make lint`);
this test finds module-level import cycles inside and across packages, which contracts between
packages do not see.
"""

from __future__ import annotations

import sys

import pytest

grimp = pytest.importorskip("grimp")

PACKAGES = (
    "core",
    "behaviors",
    "trees",
    "perception",
    "mapping",
    "navigation",
    "robots",
    "sim",
    "executive",
)


def _cycles(graph: object) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    mods = sorted(graph.modules)  # type: ignore[attr-defined]
    adj = {
        m: [x for x in graph.find_modules_directly_imported_by(m) if x in graph.modules]
        for m in mods
    }  # type: ignore[attr-defined]
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in adj[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for m in mods:
        if m not in index:
            visit(m)
    return out


def test_no_module_import_cycles():
    graph = grimp.build_graph(*PACKAGES, exclude_type_checking_imports=True)
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    class G:
        modules = {"a", "b", "c"}

        def find_modules_directly_imported_by(self, m):
            return {"a": {"b"}, "b": {"a"}, "c": {"a"}}[m]

    assert _cycles(G()) == [["a", "b"]]
