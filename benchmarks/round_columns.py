"""A round pier end to end: on ``round_2`` (viaduct_2 with C1 a 1 m cylinder beside the 1 m
square C2) the real stack should map C1 as a cylinder and C2 as a box and image all eight faces
(C1's four quadrant views) within 25 cm of their true goals, without a collision.

    python -m benchmarks.round_columns                     # one mission, seed 0 (~9 CPU-minutes)
    python -m benchmarks.round_columns --seeds 0,1,2 --results docs/results

A whole mission costs about nine CPU-minutes at 320x240, too much for the test suite's budget;
the pieces (world parsing, cylinder mesh and collisions, reachability, the circle fit, quadrant
goals) are unit-tested in tests/sim and tests/mapping. Each check is printed with its measured
value; the exit status is 1 when one fails.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from executive.cli import main as cli_main
from executive.evaluation.tables import reached_goals
from executive.io.provenance import provenance, write_result
from sim.world import load_world, true_face_goals


def one_mission(seed: int, out: Path) -> dict[str, Any]:
    """Run the shipped tree on round_2 and check what the issue asks of a round pier."""
    argv = ["run", "--world", "round_2", "--preset", "quick", "--segmenter", "oracle"]
    rc = cli_main([*argv, "--seed", str(seed), "--max-sim-time", "300", "-q", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    columns = json.loads((out / "map.json").read_text())["columns"]
    shapes = sorted(str(c.get("shape", "box")) for c in columns)
    rounds = [c for c in columns if c.get("shape") == "round"]
    captures = [json.loads(x) for x in (out / "captures.jsonl").read_text().splitlines() if x]
    goals = true_face_goals(load_world("round_2"), float(summary["standoff_m"]))
    reached = reached_goals(captures, goals, 0.25)
    checks = {
        "completed": rc == 0 and summary.get("outcome") == "completed",
        "no collision": summary.get("collisions") == 0,
        "one round, one box": shapes == ["box", "round"],
        "diameter within 10 cm": bool(rounds) and abs(float(rounds[0]["size"][0]) - 1.0) <= 0.1,
        "8/8 faces within 25 cm": len(reached) == 8,
    }
    return {
        "seed": seed,
        "outcome": summary.get("outcome"),
        "collisions": summary.get("collisions"),
        "shapes": shapes,
        "round_diameter_m": float(rounds[0]["size"][0]) if rounds else None,
        "faces_within_25cm": len(reached),
        "robot_time_s": summary.get("sim_time_s"),
        "checks": checks,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0", help="comma-separated seeds")
    ap.add_argument("--out", type=Path, default=None, help="keep the run folders here")
    ap.add_argument(
        "--results", type=Path, default=None, help="write round_columns.md/.json in this folder"
    )
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        print(f"--seeds {args.seeds}: expected comma-separated integers", file=sys.stderr)
        return 2
    root = args.out or Path(tempfile.mkdtemp(prefix="round_columns_"))
    rows = [one_mission(s, root / f"seed-{s}") for s in seeds]
    ok = all(all(r["checks"].values()) for r in rows)
    lines = ["| seed | outcome | collisions | shapes | diameter (m) | faces within 25 cm |"]
    lines.append("|---|---|---|---|---|---|")
    for r in rows:
        d = "–" if r["round_diameter_m"] is None else f"{r['round_diameter_m']:.2f}"
        lines.append(
            f"| {r['seed']} | {r['outcome']} | {r['collisions']} | {', '.join(r['shapes'])} | "
            f"{d} | {r['faces_within_25cm']} / 8 |"
        )
        for name, passed in r["checks"].items():
            print(f"seed {r['seed']}: {name}: {'yes' if passed else 'NO'}")
    print("\n".join(lines))
    if args.results is not None:
        body = "\n".join(lines) + "\n"
        data = {"rows": rows, "provenance": provenance()}
        write_result(
            "round_columns", data, "Round columns end to end (round_2)", body, args.results
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
