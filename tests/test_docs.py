"""The docs stay true: the README is a front page, the parameter tables match the dataclasses."""

from __future__ import annotations

import importlib.util
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _param_tables():
    spec = importlib.util.spec_from_file_location(
        "param_tables", ROOT / "scripts" / "param_tables.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["param_tables"] = module
    spec.loader.exec_module(module)
    return module


@dataclass(frozen=True)
class _Probe:
    """A dataclass documented the house way, for the generator."""

    speed_mps: float = 0.22
    """Top speed | of the base."""
    name: str = "burger"


def test_readme_is_a_front_page():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.encode("utf-8")) <= 12 * 1024
    assert "<!--" not in text  # no generated sections: results live in docs/results/
    for needed in ("make demo", "make test", "make lock", "docs/run-folder.md", "docs/ros2.md"):
        assert needed in text


def test_param_table_rows_come_from_fields_and_their_docstrings():
    pt = _param_tables()
    assert pt.table(_Probe).split("\n") == [
        "`tests.test_docs._Probe`",
        "",
        "| field | default | meaning |",
        "|---|---|---|",
        "| `speed_mps` | `0.22` | Top speed \\| of the base. |",
        "| `name` | `'burger'` |  |",
    ]


def test_update_page_rewrites_only_the_generated_block(monkeypatch):
    pt = _param_tables()
    monkeypatch.setitem(sys.modules, "tests.test_docs", sys.modules[__name__])
    page = textwrap.dedent(
        """\
        # Page

        `tests.test_docs._Probe`

        | field | default | meaning |
        |---|---|---|
        | `speed_mps` | `0.5` | stale |

        *Generated with `.venv/bin/python scripts/param_tables.py tests.test_docs:_Probe`.*

        After.
        """
    )
    new = pt.update_page(page)
    assert "| `speed_mps` | `0.22` | Top speed \\| of the base. |" in new and "stale" not in new
    assert new.startswith("# Page\n\n`tests.test_docs._Probe`\n") and new.endswith("\n\nAfter.\n")
    assert pt.update_page(new) == new


def test_docs_parameter_tables_match_the_code():
    pt = _param_tables()
    stale = []
    for page in sorted((ROOT / "docs").glob("*.md")):
        text = page.read_text(encoding="utf-8")
        if pt.update_page(text, page.name) != text:
            stale.append(page.name)
    assert not stale, f"run: .venv/bin/python scripts/param_tables.py --update docs/{stale[0]}"
