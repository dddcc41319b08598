"""The evaluation figure of issue 8: ``eval`` of viaduct_6 x 5 attempts in <= 30 min on 2 cores.

    .venv/bin/python -m benchmarks.eval_viaduct6 [--attempts 5] [--jobs 2] [--out out/bench_eval]
        [--set segmenter=oracle] [--set max_sim_time_s=900] [--publish]

Runs the campaign through the same code as ``bridge-inspect eval``, prints Table 5 beside the
paper's, the kinematic bound beside the mission times, and the campaign's wall time against the
30-minute target. ``--publish`` writes the results to docs/results/evaluation.md and .json.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from executive.commands.eval import parse_options
from executive.evaluation.evaluate import EvalConfig, evaluate
from executive.evaluation.report import PAPER_TABLE5, publish

TARGET_MIN = 30.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--world", default="viaduct_6")
    ap.add_argument("--attempts", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/bench_eval"))
    ap.add_argument("--set", dest="options", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument(
        "--publish", action="store_true", help="write docs/results/evaluation.md and .json"
    )
    args = ap.parse_args()
    command = "bridge-inspect eval " + " ".join(
        shlex.quote(p)
        for p in [
            "--worlds",
            args.world,
            "--attempts",
            str(args.attempts),
            "--jobs",
            str(args.jobs),
            "--out",
            str(args.out),
            *[x for item in args.options for x in ("--set", item)],
        ]
    )
    config = EvalConfig(
        worlds=(args.world,),
        attempts=args.attempts,
        out=args.out,
        jobs=args.jobs,
        options=parse_options(args.options),
    )
    t0 = time.monotonic()
    results = evaluate(config, command=command)
    minutes = (time.monotonic() - t0) / 60
    w = results["worlds"][Path(args.world).stem]
    print(f"\n{command}")
    print(f"{'cols':>5}{'ours 25cm':>11}{'paper':>8}{'ours 50cm':>11}{'paper':>8}")
    for k in range(max(len(w["table5"]["low"]), 6)):

        def pct(xs: list[float], i: int = k) -> str:
            return f"{100 * xs[i]:.0f} %" if i < len(xs) else "-"

        print(
            f"{k + 1:>5}{pct(w['table5']['low']):>11}{pct(PAPER_TABLE5['low']):>8}"
            f"{pct(w['table5']['high']):>11}{pct(PAPER_TABLE5['high']):>8}"
        )
    for r in w["runs"]:
        m = r["mission"]
        print(
            f"{Path(r['run']).name}: {m['outcome']}, sim {m['sim_time_s']} s vs kinematic bound "
            f"{m['lower_bound_s']:.0f} s, wall {m['wall_time_s']} s, {m['images']} images, "
            f"{m['collisions']} collisions"
        )
    for f in w["failed"]:
        print(f"{Path(f['run']).name}: did not finish ({f['error']})")
    completed = sum(r["mission"]["outcome"] == "completed" for r in w["runs"])
    figure = args.world == "viaduct_6" and args.attempts == 5
    ok = figure and minutes <= TARGET_MIN and completed == args.attempts
    verdict = ("PASS" if ok else "FAIL") if figure else "not the figure's campaign (viaduct_6 x 5)"
    print(
        f"campaign: {minutes:.1f} min for {args.attempts} attempts with {args.jobs} jobs, "
        f"{completed} completed (target: 5 completed in <= {TARGET_MIN:.0f} min): {verdict}"
    )
    if args.publish:
        md, js = publish(args.out / "results.json")
        print(f"wrote {md} and {js}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
