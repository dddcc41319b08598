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
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import sys
from pathlib import Path
from typing import Any

from executive.commands.eval import parse_options
from executive.evaluation.evaluate import EvalConfig, evaluate
from executive.io.provenance import write_result

TARGETS = {"640x480": 1.0, "320x240": 3.0}
"""Real-time factor each camera size must reach (issue 27)."""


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
    args = ap.parse_args()
    figs: dict[str, dict[str, Any]] = {}
    commands: dict[str, str] = {}
    for size in args.sizes.split(","):
        try:
            w, h = (int(x) for x in size.lower().split("x"))
        except ValueError:
            print(f"--sizes: {size!r} is not WIDTHxHEIGHT", file=sys.stderr)
            return 2
        out = args.out / size
        sets = [f"robot.width={w}", f"robot.height={h}", *args.options]
        argv = ["--worlds", args.world, "--attempts", str(args.attempts), "--jobs", "1"]
        argv += ["--out", str(out)] + [x for s in sets for x in ("--set", s)]
        commands[size] = "bridge-inspect eval " + " ".join(shlex.quote(p) for p in argv)
        config = EvalConfig(
            worlds=(args.world,),
            attempts=args.attempts,
            out=out,
            jobs=1,
            options=parse_options(sets),
        )
        before = _load()
        results = evaluate(config, command=commands[size])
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
