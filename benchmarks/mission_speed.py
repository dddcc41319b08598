"""Mission robot time against the kinematic bound (issue 27): the paper's tree and the fast one.

    .venv/bin/python -m benchmarks.mission_speed [--world viaduct_6] [--attempts 5] [--jobs 2]
        [--out out/bench_speed] [--set KEY=VALUE ...] [--skip-done] [--publish]

Runs two campaigns through the same code as ``bridge-inspect eval`` (attempt k with seed k):
``paper`` — the default tree (``inspect_columns``) with the default configuration — and
``fast`` — ``inspect_columns_tour`` (the fastest face tour, quick settles) with the navigator's
turns at ``FAST_SETTINGS``. For each: the medians over the attempts of the robot time, the
kinematic bound (``navigation.tour``, the mission's own solver), their ratio, the share of true
face goals with an image taken within 25 cm, the collisions, and the robot time per activity
(``summary.json``'s ``time_budget``). The figure: the fast tree at <= 1.5x the bound with >= 99 %
of the faces within 25 cm and no collision. ``--publish`` writes docs/results/mission_speed.md
and .json. Robot time does not depend on the machine; wall time does (it is listed, and the
machine is usually shared).
"""

from __future__ import annotations

import argparse
import json
import shlex
import statistics
import sys
from pathlib import Path
from typing import Any

from executive.commands.eval import parse_options
from executive.evaluation.evaluate import EvalConfig, evaluate
from executive.io.provenance import write_result
from executive.mission.time_budget import ACTIVITIES

FAST_SETTINGS = ("navigation.max_w_radps=1.2", "navigation.rotate_max_w=1.4")
"""Turn rates of the fast campaign: in-place turns at 1.2 rad/s instead of 0.8."""
CAMPAIGNS: dict[str, tuple[str | None, tuple[str, ...]]] = {
    "paper": (None, ()),
    "fast": ("inspect_columns_tour", FAST_SETTINGS),
}
TARGET_RATIO, TARGET_WITHIN, TOL_M = 1.5, 0.99, 0.25


def _median(xs: list[float]) -> float | None:
    return float(statistics.median(xs)) if xs else None


def campaign_figures(world: dict[str, Any]) -> dict[str, Any]:
    """Medians over one world's scored attempts (``results.json``'s world entry)."""
    runs = world["runs"]
    goals = 4 * int(world["n_columns"])
    counts = world["table5"]["counts"]["low"]  # (attempts, columns) faces within 25 cm
    within = [sum(row) / goals for row in counts] if goals else []
    budget: dict[str, list[float]] = {a: [] for a in ACTIVITIES}
    for r in runs:
        summary = json.loads((Path(r["run"]) / "summary.json").read_text())
        by = (summary.get("time_budget") or {}).get("by_activity_s") or {}
        for a in ACTIVITIES:
            budget[a].append(float(by.get(a, 0.0)))
    m = [r["mission"] for r in runs]
    ratios = [float(x["time_over_bound"]) for x in m if x.get("time_over_bound") is not None]
    return {
        "attempts": world["attempts"],
        "completed": sum(x.get("outcome") == "completed" for x in m),
        "robot_time_s": _median([float(x["sim_time_s"]) for x in m if x.get("sim_time_s")]),
        "bound_s": _median([float(x["lower_bound_s"]) for x in m]),
        "time_over_bound": _median(ratios),
        "within_25cm": _median(within),
        "collisions": int(sum(int(x.get("collisions") or 0) for x in m)),
        "wall_time_s": _median([float(x["wall_time_s"]) for x in m if x.get("wall_time_s")]),
        "by_activity_s": {a: _median(v) for a, v in budget.items()},
    }


def _fmt(x: Any, fmt: str) -> str:
    return "—" if x is None else fmt.format(x)


def markdown(world: str, figs: dict[str, dict[str, Any]], commands: dict[str, str]) -> str:
    names = list(figs)
    rows = [
        ("robot time (s)", "robot_time_s", "{:.0f}"),
        ("kinematic bound (s)", "bound_s", "{:.0f}"),
        ("robot time / bound", "time_over_bound", "{:.2f}"),
        ("faces within 25 cm", "within_25cm", "{:.1%}"),
        ("collisions (all attempts)", "collisions", "{}"),
        ("completed", "completed", "{}"),
        ("wall time (s, shared machine)", "wall_time_s", "{:.0f}"),
    ]
    out = [f"World `{world}`, medians over the attempts.", ""]
    out.append("| | " + " | ".join(names) + " |")
    out.append("|---|" + "---|" * len(names))
    for label, key, fmt in rows:
        out.append(f"| {label} | " + " | ".join(_fmt(figs[n][key], fmt) for n in names) + " |")
    for a in ACTIVITIES:
        vals = [figs[n]["by_activity_s"][a] for n in names]
        out.append(f"| {a} (s) | " + " | ".join(_fmt(v, "{:.1f}") for v in vals) + " |")
    out += ["", "Campaigns:", ""]
    out += [f"- `{n}`: `{c}`" for n, c in commands.items()]
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--world", default="viaduct_6")
    ap.add_argument("--attempts", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/bench_speed"))
    ap.add_argument("--set", dest="options", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--only", choices=sorted(CAMPAIGNS), help="run one of the two campaigns")
    ap.add_argument("--skip-done", action="store_true", help="keep finished attempts")
    ap.add_argument("--publish", action="store_true", help="write docs/results/mission_speed.*")
    args = ap.parse_args()
    figs: dict[str, dict[str, Any]] = {}
    commands: dict[str, str] = {}
    for name, (tree, settings) in CAMPAIGNS.items():
        if args.only and name != args.only:
            continue
        out = args.out / name
        sets = [*settings, *args.options]
        argv = ["--worlds", args.world, "--attempts", str(args.attempts), "--jobs", str(args.jobs)]
        argv += ["--out", str(out)] + (["--tree", tree] if tree else [])
        argv += [x for s in sets for x in ("--set", s)] + (
            ["--skip-done"] if args.skip_done else []
        )
        commands[name] = "bridge-inspect eval " + " ".join(shlex.quote(p) for p in argv)
        config = EvalConfig(
            worlds=(args.world,),
            attempts=args.attempts,
            out=out,
            jobs=args.jobs,
            tree=tree,
            options=parse_options(sets),
            skip_done=args.skip_done,
        )
        results = evaluate(config, command=commands[name])
        figs[name] = campaign_figures(results["worlds"][Path(args.world).stem])
    body = markdown(args.world, figs, commands)
    print(body)
    fast = figs.get("fast")
    ok = bool(
        fast
        and fast["completed"] == args.attempts
        and (fast["time_over_bound"] or 99.0) <= TARGET_RATIO
        and (fast["within_25cm"] or 0.0) >= TARGET_WITHIN
        and fast["collisions"] == 0
    )
    print(f"fast tree <= {TARGET_RATIO}x the bound, >= 99 % within 25 cm, 0 collisions: {ok}")
    if args.publish:
        data = {"world": args.world, "campaigns": figs, "ok": ok}
        j, m = write_result(
            "mission_speed", data, "Mission speed against the kinematic bound", body
        )
        print(f"wrote {m} and {j}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
