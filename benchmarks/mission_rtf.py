"""Whole-mission real-time factor (issue 27): robot time over wall time, simulator included.

    .venv/bin/python -m benchmarks.mission_rtf [--world viaduct_2] [--attempts 1]
        [--sizes 640x480,320x240] [--out out/bench_rtf] [--set KEY=VALUE ...] [--publish]

For each camera size, one ``bridge-inspect eval`` campaign (attempt k with seed k, one job, so
the mission has both cores as it would on the robot's computer) of the shipped tree with the
shipped configuration, realistic sensor included. Per mission: robot (simulated) time, wall
time, their ratio (the real-time factor; >= 1 means the mission keeps up with a real robot), and
the medians over ticks of the tick's wall time and of the SLAM and segmentation times on the
ticks that took a frame (``ticks.jsonl``). The figure: >= 1.0x at 640x480 and >= 3.0x at
320x240 on two cores. The machine's load average before and after each campaign is printed
and published: a real-time factor measured beside other work is a lower bound.

``--profile S``: afterwards, one more mission per camera size under cProfile, S seconds of robot
time, and where its wall time went (``PARTS``: the simulator's camera and inspection camera, the
physics, SLAM, segmentation, the map update, navigation), as a share of the ticks' time. The
profiler slows Python-heavy parts more than native ones: the shares are a guide, the
real-time factors above come from the unprofiled missions.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks.mission_speed import run_campaign
from executive.io.provenance import write_result

TARGETS = {"640x480": 1.0, "320x240": 3.0}
"""Real-time factor each camera size must reach (issue 27)."""
PARTS: dict[str, tuple[str, str]] = {
    "camera frame (ray cast, shading, sensor model)": ("sim/robot.py", "get_frame"),
    "inspection images (full resolution)": ("sim/robot.py", "capture_image"),
    "physics": ("sim/robot.py", "step"),
    "SLAM": ("perception/slam/tracker.py", "track"),
    "segmentation": ("perception/segmentation/segmenter.py", "segment"),
    "map update (votes, instances, boxes, grid)": ("behaviors/perception.py", "_update_map"),
    "navigation (planner, local planner)": ("navigation/navigator.py", "update"),
}
"""Parts of a tick, by (file, function): cumulative wall time under cProfile. They do not
overlap (none calls another); what is left is the tree and the rest of the nodes."""
TICK = ("py_trees/behaviour.py", "tick_once")
"""The tree's tick (perception runs in it); the physics step comes after it in the loop."""


def _median(xs: list[float]) -> float | None:
    return float(statistics.median(xs)) if xs else None


def tick_figures(ticks: Path) -> dict[str, float | None]:
    """Medians (ms) over one mission's ticks: the whole tick, and SLAM / segmentation where
    the tick took a frame; and the 95th percentile of the tick."""
    tick, slam, seg = [], [], []
    with ticks.open() as f:
        for line in f:
            rec = json.loads(line)
            if "tick_ms" in rec:
                tick.append(float(rec["tick_ms"]))
            if "slam_ms" in rec:
                slam.append(float(rec["slam_ms"]))
                seg.append(float(rec.get("seg_ms", 0.0)))
    p95 = sorted(tick)[int(0.95 * (len(tick) - 1))] if tick else None
    return {
        "tick_ms": _median(tick),
        "tick_p95_ms": p95,
        "slam_ms": _median(slam),
        "seg_ms": _median(seg),
    }


def mission_figures(run: Path) -> dict[str, Any]:
    """One mission's robot time, wall time, real-time factor and tick medians."""
    s = json.loads((run / "summary.json").read_text())
    robot, wall = float(s["sim_time_s"]), float(s["wall_time_s"])
    return {
        "run": run.name,
        "seed": s.get("seed"),
        "outcome": s.get("outcome"),
        "robot_time_s": robot,
        "wall_time_s": wall,
        "rtf": robot / wall if wall > 0 else None,
        **tick_figures(run / "ticks.jsonl"),
    }


def profile_parts(size: tuple[int, int], world: str, sim_s: float, options: list[str]) -> dict:
    """Wall seconds per part (``PARTS``) of one mission of ``sim_s`` robot seconds, profiled."""
    from executive.cli import main as cli_main

    w, h = size
    with tempfile.TemporaryDirectory() as tmp:
        argv = ["run", "--world", world, "--seed", "1", "--resolution", f"{w}x{h}"]
        argv += ["--max-sim-time", str(sim_s), "--out", str(Path(tmp) / "run"), "-q"]
        argv += [x for s in options for x in ("--set", s)]
        prof = cProfile.Profile()
        prof.enable()
        try:
            cli_main(argv)
        finally:
            prof.disable()
    # {(file, line, func): (calls, primitive calls, own time, cumulative time, callers)}
    stats: Any = pstats.Stats(prof).stats  # type: ignore[attr-defined]

    def cumulative(file: str, func: str) -> float:
        return sum(v[3] for (f, _, fn), v in stats.items() if fn == func and f.endswith(file))

    ticks = cumulative(*TICK) + cumulative(*PARTS["physics"])
    parts = {name: cumulative(*where) for name, where in PARTS.items()}
    parts["tree, logs, other"] = max(0.0, ticks - sum(parts.values()))
    return {"sim_s": sim_s, "ticks_s": ticks, "parts_s": parts}


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"{one:.2f} / {five:.2f}"


def markdown(world: str, figs: dict[str, dict[str, Any]], commands: dict[str, str]) -> str:
    rows = [
        ("real-time factor (median)", "rtf", "{:.2f}x"),
        ("target", "target", ">= {:.1f}x"),
        ("robot time (s)", "robot_time_s", "{:.0f}"),
        ("wall time (s)", "wall_time_s", "{:.0f}"),
        ("tick, median (ms)", "tick_ms", "{:.1f}"),
        ("tick, 95th percentile (ms)", "tick_p95_ms", "{:.1f}"),
        ("SLAM per frame, median (ms)", "slam_ms", "{:.1f}"),
        ("segmentation per frame, median (ms)", "seg_ms", "{:.1f}"),
        ("load average before (1 / 5 min)", "load_before", "{}"),
        ("load average after (1 / 5 min)", "load_after", "{}"),
    ]
    names = list(figs)
    out = [
        f"World `{world}`, the shipped tree and configuration (realistic sensor on), one job; "
        "medians over the attempts. The simulator (physics, ray cast, sensor model) runs in "
        "the same process as the mission.",
        "",
        "| | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for label, key, fmt in rows:
        vals = ["—" if figs[n].get(key) is None else fmt.format(figs[n][key]) for n in names]
        out.append(f"| {label} | " + " | ".join(vals) + " |")
    out += ["", "Missions:", ""]
    for n in names:
        for m in figs[n]["missions"]:
            out.append(
                f"- {n} seed {m['seed']}: {m['outcome']}, {m['robot_time_s']:.0f} s robot / "
                f"{m['wall_time_s']:.0f} s wall = {m['rtf']:.2f}x"
            )
    profiled = {n: figs[n]["profile"] for n in names if figs[n].get("profile")}
    if profiled:
        first = next(iter(profiled.values()))
        out += [
            "",
            f"Where the wall time of a tick goes (one more mission per size, "
            f"{first['sim_s']:.0f} s of robot time under cProfile; share of the ticks' wall "
            "time, and ms per tick of 0.1 s robot time):",
            "",
            "| part | " + " | ".join(profiled) + " |",
            "|---|" + "---|" * len(profiled),
        ]
        for part in first["parts_s"]:
            cells = []
            for p in profiled.values():
                sec, n_ticks = p["parts_s"][part], p["sim_s"] / 0.1
                cells.append(f"{sec / p['ticks_s']:.0%} ({1e3 * sec / n_ticks:.1f} ms)")
            out.append(f"| {part} | " + " | ".join(cells) + " |")
    out += ["", "Campaigns:", ""]
    out += [f"- `{n}`: `{c}`" for n, c in commands.items()]
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--world", default="viaduct_2")
    ap.add_argument("--attempts", type=int, default=1)
    ap.add_argument("--sizes", default="640x480,320x240", help="camera sizes, WxH, comma-separated")
    ap.add_argument("--out", type=Path, default=Path("out/bench_rtf"))
    ap.add_argument("--set", dest="options", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--publish", action="store_true", help="write docs/results/mission_rtf.*")
    ap.add_argument(
        "--profile", type=float, default=0.0, metavar="S", help="profile S s of a mission per size"
    )
    args = ap.parse_args()
    figs: dict[str, dict[str, Any]] = {}
    commands: dict[str, str] = {}
    for size in args.sizes.split(","):
        try:
            w, h = (int(x) for x in size.lower().split("x"))
        except ValueError:
            print(f"--sizes: {size!r} is not WIDTHxHEIGHT", file=sys.stderr)
            return 2
        sets = [f"robot.width={w}", f"robot.height={h}", *args.options]
        before = _load()
        commands[size], results = run_campaign(args.world, args.attempts, 1, args.out / size, sets)
        runs = results["worlds"][Path(args.world).stem]["runs"]
        missions = [mission_figures(Path(r["run"])) for r in runs]
        figs[size] = {
            "missions": missions,
            "target": TARGETS.get(size),
            "load_before": before,
            "load_after": _load(),
            **{
                k: _median([float(m[k]) for m in missions if m.get(k) is not None])
                for k in ("rtf", "robot_time_s", "wall_time_s", "tick_ms", "tick_p95_ms")
                + ("slam_ms", "seg_ms")
            },
        }
    if args.profile > 0:
        for size in figs:
            w, h = (int(x) for x in size.split("x"))
            figs[size]["profile"] = profile_parts((w, h), args.world, args.profile, args.options)
    body = markdown(args.world, figs, commands)
    print(body)
    ok = all(
        figs[n]["rtf"] is not None and figs[n]["rtf"] >= t for n, t in TARGETS.items() if n in figs
    )
    print(f"real-time factor targets met: {ok}")
    if args.publish:
        data = {"world": args.world, "sizes": figs, "ok": ok}
        j, m = write_result("mission_rtf", data, "Whole-mission real-time factor", body)
        print(f"wrote {m} and {j}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
