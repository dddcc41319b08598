"""Run every benchmark module in this package, one after the other (``make bench``):
``python -m benchmarks.run_all``; ``--list`` shows the order, ``--only a,b`` runs a few.

Each script prints its own table; docs/results/ keeps them with the command, commit and machine.
A failing benchmark is reported and the others still run; the exit code is non-zero if any failed.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ORDER = (
    "sim_speed",
    "slam",
    "segmentation",
    "column_mapping",
    "nav_goals",
    "viz_overhead",
    "ros_latency",
    "faults",
)
"""Cheap, foundational benchmarks first; anything else found here runs after these."""


def modules() -> list[str]:
    """Benchmark module names in run order (``ORDER`` first, then the rest by name)."""
    found = {p.stem for p in HERE.glob("*.py") if not p.stem.startswith("_")}
    found.discard(Path(__file__).stem)
    return [n for n in ORDER if n in found] + sorted(found - set(ORDER))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="print the run order and exit")
    ap.add_argument("--only", default="", help="comma-separated module names to run")
    args = ap.parse_args(argv)
    names = modules()
    if args.only:
        wanted = [n.strip() for n in args.only.split(",") if n.strip()]
        unknown = [n for n in wanted if n not in names]
        if unknown:
            print(f"--only: no benchmark named {unknown[0]!r} (see --list)", file=sys.stderr)
            return 2
        names = [n for n in names if n in wanted]
    if args.list:
        print("\n".join(names))
        return 0
    failed = []
    for name in names:
        print(f"\n=== {name} ===", flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, "-m", f"benchmarks.{name}"], cwd=HERE.parent)
        print(f"=== {name}: exit {rc} in {time.monotonic() - t0:.0f} s ===", flush=True)
        if rc != 0:
            failed.append(name)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
