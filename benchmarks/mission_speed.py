"""Mission robot time against the kinematic bound (issue 27): the paper's tree and the fast one.

    .venv/bin/python -m benchmarks.mission_speed [--world viaduct_6] [--attempts 5] [--jobs 2]
        [--out out/bench_speed] [--set KEY=VALUE ...] [--skip-done] [--publish]
    .venv/bin/python -m benchmarks.mission_speed --drive [--world viaduct_2] [--publish]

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

``--drive``: the navigator alone, in seconds of CPU, on the world's true geometry
(``navigation.testing.UnicycleSim``, the columns and the clutter as boxes on a known-free grid):
it drives the bound's own tour through the true face goals at the mission's tolerances, once
with the navigator's goal approach and turns of before issue 27 (``BASELINE_NAV``), once as
configured and once with the fast campaign's turn rates (``FAST_SETTINGS``), and reports each
against the bound: driving and turning time without perception,
alignment or capture, so the change the navigator makes is measured apart from the rest of the
mission. ``--publish`` then writes docs/results/mission_speed_drive.md and .json.
"""

from __future__ import annotations

import argparse
import json
import shlex
import statistics
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from executive.commands.eval import parse_options
from executive.evaluation.evaluate import EvalConfig, evaluate
from executive.io.provenance import write_result
from executive.mission.time_budget import ACTIVITIES

FAST_SETTINGS = ("navigation.max_w_radps=1.8", "navigation.rotate_max_w=1.8")
"""Turn rates of the fast campaign: 1.8 rad/s, driving and in place, instead of 0.8."""
CAMPAIGNS: dict[str, tuple[str | None, tuple[str, ...]]] = {
    "paper": (None, ()),
    "fast": ("inspect_columns_tour", FAST_SETTINGS),
}
TARGET_RATIO, TARGET_WITHIN, TOL_M = 1.5, 0.99, 0.25
BASELINE_NAV = (
    "navigation.brake_to_goal=false",
    "navigation.fast_turns=false",
    "navigation.dwa.arrival_time=false",
)
"""The navigator before issue 27: DWB's end-point goal critic with the 0.8 m/s-per-metre
slow-down near the goal, and turns in place with the 2 rad/s-per-radian tail."""
DRIVE_VARIANTS: dict[str, tuple[str, ...]] = {
    "baseline": BASELINE_NAV,
    "current": (),
    "fast": FAST_SETTINGS,
}
DRIVE_XY_TOL_M, DRIVE_YAW_TOL_RAD = 0.08, 0.1
"""The mission's goal tolerances (``mission.goal_xy_tol_m``, ``mission.goal_yaw_tol_rad``)."""
MOVING_MPS, TURNING_RADPS = 0.02, 0.05
"""What counts as driving and as turning in place (``executive.mission.time_budget``)."""


def run_campaign(
    world: str,
    attempts: int,
    jobs: int,
    out: Path,
    sets: list[str],
    tree: str | None = None,
    skip_done: bool = False,
) -> tuple[str, dict[str, Any]]:
    """One ``bridge-inspect eval`` campaign on ``world`` (attempt k with seed k) through the
    same code as the command: the command line that repeats it, and its results (``results.json``
    as a dict)."""
    argv = ["--worlds", world, "--attempts", str(attempts), "--jobs", str(jobs), "--out", str(out)]
    argv += (["--tree", tree] if tree else []) + [x for s in sets for x in ("--set", s)]
    argv += ["--skip-done"] if skip_done else []
    command = "bridge-inspect eval " + " ".join(shlex.quote(p) for p in argv)
    config = EvalConfig(
        worlds=(world,),
        attempts=attempts,
        out=out,
        jobs=jobs,
        tree=tree,
        options=parse_options(sets),
        skip_done=skip_done,
    )
    return command, evaluate(config, command=command)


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


def drive_tour(world_name: str, settings: tuple[str, ...] = ()) -> dict[str, Any]:
    """Drive the bound's tour of ``world_name``'s true face goals with the mission's navigator
    (configuration plus ``settings``) on the unicycle model; robot time per activity (s), the
    bound (s), their ratio, the distance driven (m), collisions and navigation failures."""
    from executive import config as C
    from executive.evaluation.runs import start_pose
    from navigation.footprint import Footprint
    from navigation.limits import KinematicLimits
    from navigation.navigator import Navigator
    from navigation.testing import BoxObstacle, UnicycleSim, drive
    from navigation.tour import leg_costs, plan_tour, tour_cost
    from robots.spec import TurtleBot3Spec
    from sim.world import load_world, true_face_goals

    world = load_world(world_name)
    cfg = C.build(C.parse_set(settings))
    spec = TurtleBot3Spec.by_name(world.robot.model)
    limits = KinematicLimits.from_spec(spec)
    boxes = [BoxObstacle((c.x, c.y), (c.width, c.depth), c.yaw_rad) for c in world.columns]
    boxes += [BoxObstacle((k.x, k.y), (k.size[0], k.size[1]), k.yaw_rad) for k in world.clutter]
    start = start_pose(world)
    goals = np.array([[g.x, g.y, g.yaw] for g in true_face_goals(world, cfg.mission.standoff_m)])
    tour = plan_tour(start, goals, limits.max_v, limits.max_w)
    pts = np.vstack([np.array(start[:2]), goals[:, :2]])
    lo, hi = pts.min(axis=0) - 2.5, pts.max(axis=0) + 2.5
    bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    class _Logged(UnicycleSim):
        log: list[tuple[float, float, float]]

        def step(self, v_cmd: float, w_cmd: float, dt: float, substeps: int = 5) -> None:
            x0 = self.pose.copy()
            super().step(v_cmd, w_cmd, dt, substeps)
            ds = float(np.hypot(*(self.pose[:2] - x0[:2])))
            self.log.append((dt, ds / dt, abs(float(self.pose[2] - x0[2])) / dt))

    sim = _Logged(limits, np.array(start, dtype=float), boxes)
    sim.log = []
    nav = Navigator(limits, cfg.navigation, Footprint.by_model(spec.model))
    failures: list[str] = []
    for i in tour.order:
        res = drive(
            sim, nav, tuple(goals[i]), sim.t + 120.0, bounds, 0.1, DRIVE_XY_TOL_M,
            DRIVE_YAW_TOL_RAD, grid_params=replace(cfg.grid, assume_free=True),
        )  # fmt: skip
        failures += [e.value for _, e in res.failures]
        if res.status.state.name != "SUCCEEDED":
            failures.append(f"goal {i}: {res.status.error.value}")
    log = np.array(sim.log, dtype=float).reshape(-1, 3)
    dt, v, w = log.T
    moving = v > MOVING_MPS
    turning = ~moving & (w > TURNING_RADPS)
    capped = leg_costs(start, goals, limits.max_v, min(limits.max_w, cfg.navigation.max_w_radps))
    return {
        "settings": list(settings),
        "robot_time_s": float(sim.t),
        "bound_s": tour.time_s,
        "bound_at_turn_cap_s": tour_cost(capped, tour.order),
        "time_over_bound": float(sim.t) / tour.time_s,
        "driving_s": float(dt[moving].sum()),
        "turning_s": float(dt[turning].sum()),
        "standing_s": float(dt[~moving & ~turning].sum()),
        "distance_m": float((dt * v).sum()),
        "bound_distance_m": tour.distance_m,
        "below_half_speed_s": float(dt[moving & (v < 0.5 * limits.max_v)].sum()),
        "collisions": int(sim.collisions),
        "failures": failures,
        "goals": len(goals),
    }


def drive_markdown(world: str, figs: dict[str, dict[str, Any]]) -> str:
    names = list(figs)
    rows = [
        ("robot time (s)", "robot_time_s", "{:.1f}"),
        ("kinematic bound (s)", "bound_s", "{:.1f}"),
        ("bound with the mission's turn cap (s)", "bound_at_turn_cap_s", "{:.1f}"),
        ("robot time / bound", "time_over_bound", "{:.2f}"),
        ("driving (s)", "driving_s", "{:.1f}"),
        ("of which below half speed (s)", "below_half_speed_s", "{:.1f}"),
        ("turning in place (s)", "turning_s", "{:.1f}"),
        ("standing (s)", "standing_s", "{:.1f}"),
        ("distance driven (m)", "distance_m", "{:.1f}"),
        ("bound's distance (m)", "bound_distance_m", "{:.1f}"),
        ("collisions", "collisions", "{}"),
    ]
    out = [
        f"World `{world}`: the navigator alone drives the bound's tour of the "
        f"{figs[names[0]]['goals']} true face goals (unicycle model, true geometry; no "
        "perception, alignment or capture). Robot time; it does not depend on the machine.",
        "",
        "| | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    out += _rows(figs, names, rows)
    fails = " | ".join(", ".join(figs[n]["failures"]) or "none" for n in names)
    out.append(f"| navigation failures | {fails} |")
    if "baseline" in figs:
        base = figs["baseline"]["robot_time_s"]
        out += ["", "Robot time relative to `baseline`: " + ", ".join(
            f"`{n}` {figs[n]['robot_time_s'] / base:.3f}" for n in names
        )]  # fmt: skip
    out += ["", "Variants (`--set` keys on the default configuration):", ""]
    out += [f"- `{n}`: `{' '.join(figs[n]['settings']) or '(defaults)'}`" for n in names]
    return "\n".join(out)


def main_drive(args: argparse.Namespace) -> int:
    figs = {
        name: drive_tour(args.world, (*settings, *args.options))
        for name, settings in DRIVE_VARIANTS.items()
    }
    body = drive_markdown(args.world, figs)
    print(body)
    cur = figs["current"]
    ok = cur["collisions"] == 0 and not cur["failures"]
    ok = ok and cur["robot_time_s"] < figs["baseline"]["robot_time_s"]
    print(f"current faster than baseline, 0 collisions, no failures: {ok}")
    if args.publish:
        data = {"world": args.world, "variants": figs, "ok": ok}
        j, m = write_result(
            "mission_speed_drive", data, "The navigator alone on the tour of the face goals", body
        )
        print(f"wrote {m} and {j}")
    return 0 if ok else 1


def _fmt(x: Any, fmt: str) -> str:
    return "—" if x is None else fmt.format(x)


def _rows(
    figs: dict[str, dict[str, Any]], names: list[str], rows: list[tuple[str, str, str]]
) -> list[str]:
    """One markdown table row per (label, key, format): each variant's figure in a column."""
    return [
        f"| {label} | " + " | ".join(_fmt(figs[n][key], fmt) for n in names) + " |"
        for label, key, fmt in rows
    ]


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
    out += _rows(figs, names, rows)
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
    ap.add_argument("--drive", action="store_true", help="the navigator alone (see above)")
    args = ap.parse_args()
    if args.drive:
        return main_drive(args)
    figs: dict[str, dict[str, Any]] = {}
    commands: dict[str, str] = {}
    for name, (tree, settings) in CAMPAIGNS.items():
        if args.only and name != args.only:
            continue
        commands[name], results = run_campaign(
            args.world, args.attempts, args.jobs, args.out / name,
            [*settings, *args.options], tree, args.skip_done,
        )  # fmt: skip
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
