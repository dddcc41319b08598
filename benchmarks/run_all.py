"""Run every benchmark script in this folder, one after the other (``make bench``).

Each script prints its own table; docs/results/ keeps them with the command, commit and machine.
A failing benchmark is reported and the others still run; the exit code is non-zero if any failed.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ORDER = (
    "sim_speed",
    "slam",
    "segmentation",
    "mapping",
    "navigation",
    "viz_overhead",
    "ros_latency",
    "faults",
)
"""Cheap, foundational benchmarks first; anything else found here runs after these."""


def main() -> int:
    scripts = [HERE / f"{name}.py" for name in ORDER if (HERE / f"{name}.py").is_file()]
    scripts += sorted(
        p for p in HERE.glob("*.py") if p not in scripts and p.name != Path(__file__).name
    )
    failed = []
    for script in scripts:
        print(f"\n=== {script.name} ===", flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, str(script)], cwd=HERE.parent)
        print(f"=== {script.name}: exit {rc} in {time.monotonic() - t0:.0f} s ===", flush=True)
        if rc != 0:
            failed.append(script.name)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
