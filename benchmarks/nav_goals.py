"""Navigation benchmark: every reachable true face goal of the shipped worlds, driven in the sim.

For each world in ``sim/worlds/*.yaml`` the robot (``sim.robot.SimRobot``, PyBullet collisions)
visits the ground-truth face goals (``sim.world.true_face_goals``, stand-off 1.0 m) one after the
other, column by column, as a mission would. The planner sees a grid built from the world's TRUE
geometry (the scene's collision primitives: columns, clutter, walls, scenery) and the robot's
ground-truth pose — this measures navigation alone, not SLAM or mapping. A goal is reachable when
its cell is free and the global planner finds a path from the robot's start.

Reported per world: goals reached within 10 cm and 5 deg (ground truth), collisions, failures
the navigator reported (and whether a Nav2-style recovery saved the goal), the planner cycle
(``Navigator.update`` wall time at 10 Hz, global replans included) median / 95th percentile, and
the grid build time.

    .venv/bin/python -m benchmarks.nav_goals [--worlds viaduct_6 ...] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from mapping.grid import (
    INSCRIBED_COST,
    GridBuilder,
    GridParams,
    OccupancyGrid,
    build_grid,
)
from navigation.errors import NavState
from navigation.limits import KinematicLimits
from navigation.navigator import Navigator
from navigation.planner import GlobalPlanner, plan_path
from navigation.recovery import BackUp, Spin

ROOT = Path(__file__).resolve().parent.parent

XY_TOL_M, YAW_TOL_RAD = 0.10, math.radians(5.0)
STANDOFF_M = 1.0
DT_S = 0.1
GOAL_TIMEOUT_S = 150.0
MAX_RETRIES = 2


def true_grid(world: Any, radius_m: float) -> tuple[OccupancyGrid, float]:
    """Grid from the scene's collision primitives that reach into the robot's height band;
    returns (grid, build ms). Cylinders are rasterised as filled discs of points."""
    from sim.scene import build_scene

    prims = build_scene(world).primitives
    boxes, pts = [], []
    band_top = GridParams().z_max_m
    for p in prims:
        z0 = p.center[2] - p.size[2] / 2
        if z0 > band_top:
            continue
        if p.kind == "box":
            boxes.append((p.center[:2], p.size[:2], p.yaw_rad))
        else:
            r = p.size[0] / 2
            g = np.arange(-r, r + 1e-9, 0.02)
            xx, yy = np.meshgrid(g, g)
            keep = xx**2 + yy**2 <= r * r
            disc = np.stack([xx[keep] + p.center[0], yy[keep] + p.center[1]], 1)
            pts.append(np.c_[disc, np.full(len(disc), 0.5)])
    from sim.world import deck_footprint

    corners = deck_footprint(world.deck)  # the robot works under the deck; 4 m margin
    lo, hi = corners.min(0) - 4.0, corners.max(0) + 4.0
    bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    xyz = np.concatenate(pts) if pts else np.zeros((0, 3))
    params = GridParams(assume_free=True)
    t0 = time.perf_counter()
    grid = build_grid(xyz, boxes, params, radius_m, bounds)
    return grid, (time.perf_counter() - t0) * 1e3


def yaw_err(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def run_world(name: str) -> dict[str, Any]:
    from sim.robot import SimRobot
    from sim.world import load_world, true_face_goals

    world = load_world(name)
    robot = SimRobot(world, seed=0, width=160, height=120)
    lim = KinematicLimits.from_spec(robot.spec)
    grid, grid_ms = true_grid(world, lim.radius_m)
    nav = Navigator(lim)
    start = robot.ground_truth_pose()
    goals = true_face_goals(world, STANDOFF_M)
    rows: list[dict[str, Any]] = []
    cycles: list[float] = []
    cycles_cpu: list[float] = []
    for g in goals:
        row: dict[str, Any] = {"column": g.column_id, "face": g.face, "goal": [g.x, g.y, g.yaw]}
        if grid.cost_at((g.x, g.y)) >= INSCRIBED_COST:
            row.update(reachable=False, why="goal in an obstacle's inflation")
            rows.append(row)
            continue
        if plan_path(grid, (start.x, start.y), (g.x, g.y)) is None:
            row.update(reachable=False, why="no path from the start")
            rows.append(row)
            continue
        c0, t_start = robot.collisions(), robot.now()
        failures: list[str] = []
        state = NavState.RUNNING
        for _attempt in range(MAX_RETRIES + 1):
            nav.set_goal((g.x, g.y, g.yaw), XY_TOL_M, YAW_TOL_RAD)
            t_goal = robot.now()
            while robot.now() - t_goal < GOAL_TIMEOUT_S:
                p = robot.ground_truth_pose()
                t0, c0_cpu = time.perf_counter(), time.process_time()
                st = nav.update(robot.now(), (p.x, p.y, p.yaw), robot.velocity, grid)
                cycles.append(time.perf_counter() - t0)
                cycles_cpu.append(time.process_time() - c0_cpu)
                state = st.state
                if state != NavState.RUNNING:
                    break
                robot.drive(st.v, st.w)
                robot.step(DT_S)
            robot.stop()
            robot.step(0.5)  # settle (the sim's acceleration limits) before judging the pose
            if state == NavState.SUCCEEDED:
                break
            failures.append(str(st.error) if state == NavState.FAILED else "timeout")
            for rec in (BackUp(0.15, 0.05, lim), Spin(math.pi / 2, lim)):
                p = robot.ground_truth_pose()
                rec.start(robot.now(), (p.x, p.y, p.yaw))
                while True:
                    p = robot.ground_truth_pose()
                    v, w, rs = rec.step(robot.now(), (p.x, p.y, p.yaw), grid)
                    if rs != "running":
                        break
                    robot.drive(v, w)
                    robot.step(DT_S)
                robot.stop()
        p = robot.ground_truth_pose()
        d = math.hypot(p.x - g.x, p.y - g.y)
        e = yaw_err(p.yaw, g.yaw)
        row.update(
            reachable=True,
            succeeded=state == NavState.SUCCEEDED,
            within_tol=bool(d <= XY_TOL_M and e <= YAW_TOL_RAD),
            xy_err_m=round(d, 4),
            yaw_err_deg=round(math.degrees(e), 2),
            time_s=round(robot.now() - t_start, 1),
            collisions=robot.collisions() - c0,
            failures=failures,
        )
        rows.append(row)
    robot.close()
    reach = [r for r in rows if r["reachable"]]
    return {
        "world": name,
        "goals": len(rows),
        "reachable": len(reach),
        "reached": sum(r["within_tol"] for r in reach),
        "first_try": sum(r["within_tol"] and not r["failures"] for r in reach),
        "collisions": sum(r["collisions"] for r in reach),
        "failures": sum(len(r["failures"]) for r in reach),
        "median_xy_err_m": float(np.median([r["xy_err_m"] for r in reach])) if reach else None,
        "max_xy_err_m": float(max(r["xy_err_m"] for r in reach)) if reach else None,
        "max_yaw_err_deg": float(max(r["yaw_err_deg"] for r in reach)) if reach else None,
        "sim_time_s": round(sum(r["time_s"] for r in reach), 1),
        "cycle_ms_median": float(np.median(cycles) * 1e3) if cycles else None,
        "cycle_ms_p95": float(np.percentile(cycles, 95) * 1e3) if cycles else None,
        "cycle_cpu_ms_median": float(np.median(cycles_cpu) * 1e3) if cycles else None,
        "cycle_cpu_ms_p95": float(np.percentile(cycles_cpu, 95) * 1e3) if cycles else None,
        "n_cycles": len(cycles),
        "grid_ms": grid_ms,
        "grid_shape": list(grid.shape),
        "rows": rows,
    }


def _median_ms(fn, n: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """(wall, CPU) median milliseconds of ``fn()``; CPU time is what the call itself used, so it
    stays meaningful on a machine shared with other jobs."""
    wall, cpu = [], []
    for _ in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall) * 1e3), float(np.median(cpu) * 1e3)


def speed() -> dict[str, Any]:
    """Grid build and global search times on synthetic SLAM-like maps (seeded)."""
    rng = np.random.default_rng(0)
    cols = [(x, y) for x in (3.0, 9.0, 15.0, 21.0) for y in (-2.5, 2.5)]
    parts = []
    for cx, cy in cols:  # points on the four faces of 1 x 1 m columns, 0..4 m high
        s = rng.uniform(-0.5, 0.5, 3500)
        side = rng.integers(0, 4, 3500)
        x = np.where(side == 0, 0.5, np.where(side == 2, -0.5, s))
        y = np.where(side == 1, 0.5, np.where(side == 3, -0.5, s))
        parts.append(np.c_[cx + x, cy + y, rng.uniform(0, 4, 3500)])
    parts.append(
        np.c_[rng.uniform(-5, 25, 11000), rng.uniform(-10, 10, 11000), rng.normal(0, 0.01, 11000)]
    )  # floor
    parts.append(
        np.c_[rng.uniform(-3, 23, 11000), rng.uniform(-3.5, 3.5, 11000), np.full(11000, 4.0)]
    )  # soffit
    pts = np.concatenate(parts)
    boxes = [((x, y), (1.0, 1.0), 0.0) for x, y in cols]
    bounds = (-5.0, -10.0, 25.0, 10.0)  # 30 x 20 m: 600 x 400 cells of 5 cm
    p = GridParams()
    full = _median_ms(lambda: build_grid(pts, boxes, p, 0.1, bounds), 15)
    b = GridBuilder(p, 0.1, extent=(-40, -40, 40, 40))
    traj = np.stack([np.linspace(-1, 20, 200), np.zeros(200)], 1)
    b.build(pts, boxes, bounds, free_xy=traj, free_radius_m=0.1)
    extra = [pts]

    def add_frame() -> None:  # a frame adds ~300 new points near one column
        cx, cy = cols[rng.integers(len(cols))]
        extra.append(
            np.c_[rng.normal(cx, 0.6, 300), rng.normal(cy, 0.6, 300), rng.uniform(0.1, 2, 300)]
        )
        b.build(np.concatenate(extra), boxes, bounds, free_xy=traj, free_radius_m=0.1)

    incr = _median_ms(add_frame, 15)
    same = _median_ms(
        lambda: b.build(np.concatenate(extra), boxes, bounds, free_xy=traj, free_radius_m=0.1), 15
    )
    grid = build_grid(pts, boxes, p, 0.1, bounds)

    def search() -> None:  # a fresh Dijkstra each time (new planner, no cached cost-to-go)
        assert GlobalPlanner().plan(grid, (-4.0, 0.0), (24.0, 4.0)) is not None

    planner = GlobalPlanner()
    planner.plan(grid, (-4.0, 0.0), (24.0, 4.0))
    reuse = _median_ms(lambda: planner.plan(grid, (-3.0, 0.5), (24.0, 4.0)), 15)
    return {
        "points": int(len(pts)),
        "grid_shape": list(grid.shape),
        "build_full_ms": full,
        "builder_incremental_ms": incr,
        "builder_unchanged_ms": same,
        "search_ms": _median_ms(search, 9),
        "replan_same_grid_ms": reuse,
    }


def deadlocks() -> list[dict[str, Any]]:
    """The unicycle test scenes with the wheels slipping for 14 s from t = 3 s (a deadlock the
    grid cannot show): when the progress checker fires, how the Nav2-style recovery ends."""
    from navigation.testing import UnicycleSim, drive, standard_recovery, standard_scenes

    lim = KinematicLimits()
    out = []
    for name, sc in standard_scenes().items():
        stall = (3.0, 17.0)
        sim = UnicycleSim(lim, np.array(sc.start, dtype=float), list(sc.obstacles), stalls=[stall])
        res = drive(
            sim, Navigator(lim), sc.goal, sc.t_max_s + 30, sc.bounds, on_failure=standard_recovery()
        )
        d = math.hypot(res.pose[0] - sc.goal[0], res.pose[1] - sc.goal[1])
        e = yaw_err(float(res.pose[2]), sc.goal[2])
        out.append(
            {
                "scene": name,
                "detected_after_s": round(res.failures[0][0] - stall[0], 2)
                if res.failures
                else None,
                "reason": res.failures[0][1] if res.failures else None,
                "recovered": res.status.state == NavState.SUCCEEDED
                and d <= XY_TOL_M
                and e <= YAW_TOL_RAD,
                "time_s": round(res.t, 1),
                "collisions": res.collisions,
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", nargs="*", help="world names (default: every sim/worlds/*.yaml)")
    ap.add_argument("--json", type=Path, help="write the full results here")
    ap.add_argument(
        "--speed-only", action="store_true", help="only the timings and the deadlock scenes"
    )
    args = ap.parse_args(argv)
    sp = speed()
    print(
        f"grid: {sp['points']} points, {sp['grid_shape'][0]}x{sp['grid_shape'][1]} cells (30 x 20 m"
        " at 5 cm); milliseconds wall / CPU:\n"
        f"  build_grid {sp['build_full_ms'][0]:.1f} / {sp['build_full_ms'][1]:.1f}\n"
        f"  GridBuilder update after a frame {sp['builder_incremental_ms'][0]:.1f} / "
        f"{sp['builder_incremental_ms'][1]:.1f}, unchanged {sp['builder_unchanged_ms'][0]:.1f} / "
        f"{sp['builder_unchanged_ms'][1]:.1f}\n"
        f"  global search over 28 m {sp['search_ms'][0]:.1f} / {sp['search_ms'][1]:.1f}, "
        f"replan on the same grid {sp['replan_same_grid_ms'][0]:.2f} / "
        f"{sp['replan_same_grid_ms'][1]:.2f}",
        flush=True,
    )
    dl = deadlocks()
    print(
        "\n| scene (unicycle, wheels stalled 3–17 s) | detected after | reason | goal reached "
        "after recovery | collisions |\n|---|---|---|---|---|"
    )
    for r in dl:
        print(
            f"| {r['scene']} | {r['detected_after_s']} s | {r['reason']} | "
            f"{'yes' if r['recovered'] else 'NO'} ({r['time_s']} s) | {r['collisions']} |"
        )
    print(flush=True)
    if args.speed_only:
        return 0
    names = args.worlds or sorted(p.stem for p in (ROOT / "sim" / "worlds").glob("*.yaml"))
    results = []
    t0 = time.monotonic()
    for name in names:
        r = run_world(name)
        results.append(r)
        for row in r["rows"]:
            if row["reachable"] and (not row["within_tol"] or row["failures"]):
                print(f"  {name} {row['column']} f{row['face']}: {row}", flush=True)
        print(
            f"{name}: {r['reached']}/{r['reachable']} reached ({r['goals']} goals), "
            f"collisions {r['collisions']}, failures {r['failures']}, "
            f"cycle {r['cycle_ms_median']:.2f} ms median (CPU {r['cycle_cpu_ms_median']:.2f} ms)",
            flush=True,
        )
    wall = time.monotonic() - t0
    cycles_all = [r["cycle_ms_median"] for r in results]
    cycles_cpu = [r["cycle_cpu_ms_median"] for r in results]
    print()
    print(
        "| world | goals | reachable | reached ≤10 cm/5° | 1st try | collisions | nav failures "
        "| median / max xy err (cm) | max yaw err (°) | cycle wall median / p95 (ms) "
        "| cycle CPU median / p95 (ms) | grid build (ms) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        print(
            f"| {r['world']} | {r['goals']} | {r['reachable']} | {r['reached']} | {r['first_try']} "
            f"| {r['collisions']} | {r['failures']} "
            f"| {100 * r['median_xy_err_m']:.1f} / {100 * r['max_xy_err_m']:.1f} "
            f"| {r['max_yaw_err_deg']:.1f} "
            f"| {r['cycle_ms_median']:.2f} / {r['cycle_ms_p95']:.2f} "
            f"| {r['cycle_cpu_ms_median']:.2f} / {r['cycle_cpu_ms_p95']:.2f} "
            f"| {r['grid_ms']:.1f} ({r['grid_shape'][0]}×{r['grid_shape'][1]}) |"
        )
    tot = {k: sum(r[k] for r in results) for k in ("goals", "reachable", "reached", "collisions")}
    print(
        f"\nall: {tot['reached']}/{tot['reachable']} reachable goals reached "
        f"({tot['goals']} goals), {tot['collisions']} collisions, "
        f"cycle median of medians {np.median(cycles_all):.2f} ms wall, "
        f"{np.median(cycles_cpu):.2f} ms CPU; benchmark wall {wall:.0f} s"
    )
    if args.json:
        args.json.write_text(
            json.dumps({"speed": sp, "deadlocks": dl, "worlds": results}, indent=1)
        )
    ok = tot["reached"] == tot["reachable"] and tot["collisions"] == 0
    ok = ok and all(r["recovered"] for r in dl)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
