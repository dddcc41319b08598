"""Print the table of which leaf reads or writes which belief (docs/architecture.md, "Seams").

    .venv/bin/python scripts/belief_table.py                              # print the table
    .venv/bin/python scripts/belief_table.py --update docs/architecture.md   # rewrite it there
    .venv/bin/python scripts/belief_table.py --check docs/architecture.md    # exit 1 if stale

The rows come from each registered leaf's ``BELIEFS`` declaration (``behaviors.MISSION_NODES``),
the same declaration that registers its blackboard keys, so the page cannot drift from the code.
In a page, the generated block starts at the table's header line (``| leaf |``) and ends with the
line ``*Generated with `.venv/bin/python scripts/belief_table.py`.*``.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

FOOTER = "*Generated with `.venv/bin/python scripts/belief_table.py`.*"
HEADER_START = "| leaf |"


def table() -> str:
    """The Markdown table: one row per leaf tag, one column per belief (read / write / blank)."""
    from py_trees.common import Access

    from behaviors import MISSION_NODES
    from behaviors.beliefs import BELIEF_KEYS

    names = list(BELIEF_KEYS)
    lines = [
        HEADER_START + " " + " | ".join(f"`{BELIEF_KEYS[n]}`" for n in names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for tag in sorted(MISSION_NODES):
        beliefs = getattr(MISSION_NODES[tag], "BELIEFS", {})
        cells = []
        for n in names:
            access = beliefs.get(n)
            cells.append("" if access is None else "write" if access is Access.WRITE else "read")
        lines.append(f"| `{tag}` | " + " | ".join(cells) + " |")
    return "\n".join(lines + ["", FOOTER]) + "\n"


def update_text(text: str, path: str = "page") -> str:
    """``text`` with its generated block replaced by the current table; ValueError naming
    ``path`` when the page has no block."""
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if ln.startswith(HEADER_START)), None)
    end = next(
        (i for i, ln in enumerate(lines) if ln.strip() == FOOTER and (start or 0) <= i), None
    )
    if start is None or end is None:
        raise ValueError(f"{path}: no belief table (a '{HEADER_START}' line ... '{FOOTER}')")
    return "".join(lines[:start]) + table() + "".join(lines[end + 1 :])


def main(argv: list[str]) -> int:
    if not argv:
        sys.stdout.write(table())
        return 0
    mode, *paths = argv
    if mode not in ("--update", "--check") or not paths:
        print("usage: belief_table.py [--update | --check] PAGE.md ...", file=sys.stderr)
        return 2
    stale = []
    for p in paths:
        try:
            text = Path(p).read_text(encoding="utf-8")
            new = update_text(text, p)
        except (OSError, ValueError) as exc:
            print(exc, file=sys.stderr)
            return 2
        if new != text:
            stale.append(p)
            if mode == "--update":
                Path(p).write_text(new, encoding="utf-8")
    if mode == "--check" and stale:
        print(f"stale belief table: {', '.join(stale)} (run with --update)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
