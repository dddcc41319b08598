"""How much of a mission's tick time the live view costs (issue 10: <= 10 %).

Runs the same short sim mission (same world, seed and length) with ``--viz off`` and with
``--rrd``, and reports

* the time spent inside the ``MissionViz`` calls, as a share of the mission loop's wall time
  (a timing proxy wraps the view the runner creates), and
* the wall time per simulated second of both runs (A/B), which also catches the cost of rerun's
  background encoder and writer threads.

    .venv/bin/python -m benchmarks.viz_overhead [--world viaduct_2] [--sim-s 15] [--width 320]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from executive.viz import MissionViz


class TimedViz:
    """Forwards every call to the real view and adds up the seconds spent in each method."""

    def __init__(self, inner: MissionViz) -> None:
        self._inner = inner
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.longest: dict[str, float] = defaultdict(float)
        self.cpu: dict[str, float] = defaultdict(float)

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._inner, name)
        if not callable(attr) or not name.startswith(("log_", "close")):
            return attr

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return attr(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                self.seconds[name] += dt
                self.cpu[name] += time.thread_time() - c0
                self.calls[name] += 1
                self.longest[name] = max(self.longest[name], dt)

        return timed


def run(world: str, sim_s: float, mode: str, out: Path, width: int | None, seed: int) -> dict:
    from executive.config import build
    from executive.mission.runner import run_mission

    created: list[TimedViz] = []
    original = MissionViz.create

    def create(*args: Any, **kwargs: Any) -> Any:
        proxy = TimedViz(original(*args, **kwargs))
        created.append(proxy)
        return proxy

    MissionViz.create = staticmethod(create)  # type: ignore[method-assign]
    try:
        height = None if width is None else width * 3 // 4
        cfg = build(
            {
                "world": world,
                "seed": seed,
                "out": out,
                "segmentation.kind": "oracle",
                "max_sim_time_s": sim_s,
                "viz.mode": mode,
                "viz.rrd_path": out / "mission.rrd" if mode == "rrd" else None,
                "robot.width": width,
                "robot.height": height,
                "progress": False,
            }
        )
        t0, c0 = time.perf_counter(), time.process_time()
        summary = run_mission(cfg)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        MissionViz.create = original  # type: ignore[method-assign]
    proxy = created[0]
    rrd = out / "mission.rrd"
    return {
        "mode": mode,
        "wall_s": wall,
        "process_cpu_s": cpu,
        "viz_cpu_s": sum(proxy.cpu.values()),
        "loop_wall_s": float(summary.wall_time_s or 0.0),
        "sim_s": float(summary.sim_time_s or 0.0),
        "ticks": int(summary.ticks or 0),
        "viz_s": sum(proxy.seconds.values()),
        "per_method": dict(proxy.seconds),
        "cpu": dict(proxy.cpu),
        "calls": dict(proxy.calls),
        "longest": dict(proxy.longest),
        "rrd_mb": rrd.stat().st_size / 1e6 if rrd.exists() else 0.0,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--world", default="viaduct_2")
    ap.add_argument("--sim-s", type=float, default=15.0, help="simulated seconds per run")
    ap.add_argument("--width", type=int, default=320, help="camera width (0 = the world's)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    width = args.width or None
    with tempfile.TemporaryDirectory() as tmp:
        # warm-up: the first mission in a process pays for lazy imports and model loading
        run(args.world, 0.5, "rrd", Path(tmp) / "warmup", width, args.seed)
        off = run(args.world, args.sim_s, "off", Path(tmp) / "off", width, args.seed)
        rrd = run(args.world, args.sim_s, "rrd", Path(tmp) / "rrd", width, args.seed)
    ticks = max(rrd["ticks"], 1)
    tick_off = 1e3 * off["loop_wall_s"] / max(off["ticks"], 1)
    tick_rrd = 1e3 * rrd["loop_wall_s"] / ticks
    call_cpu_ms = 1e3 * rrd["viz_cpu_s"] / ticks
    call_wall_ms = 1e3 * rrd["viz_s"] / ticks
    extra_cpu_ms = 1e3 * (rrd["process_cpu_s"] - off["process_cpu_s"]) / ticks
    share = call_cpu_ms / tick_off
    print(f"world {args.world}, {args.sim_s:g} s simulated, camera width {width or 'world'}")
    print(f"{'':32}{'viz off':>12}{'--rrd':>12}")
    print(f"{'ticks':32}{off['ticks']:>12}{rrd['ticks']:>12}")
    print(f"{'mission loop wall (s)':32}{off['loop_wall_s']:>12.1f}{rrd['loop_wall_s']:>12.1f}")
    print(f"{'wall ms per tick':32}{tick_off:>12.1f}{tick_rrd:>12.1f}")
    print(
        f"{'process CPU (s, all threads)':32}{off['process_cpu_s']:>12.1f}{rrd['process_cpu_s']:>12.1f}"
    )
    print(f"{'recording size (MB)':32}{'':>12}{rrd['rrd_mb']:>12.1f}")
    print(f"  {'per method':<18}{'cpu s':>9}{'wall s':>9}{'calls':>7}{'longest ms':>12}")
    for name, s in sorted(rrd["cpu"].items(), key=lambda kv: -kv[1]):
        longest = 1e3 * rrd["longest"][name]
        print(
            f"  {name:<18}{s:>9.3f}{rrd['per_method'][name]:>9.3f}{rrd['calls'][name]:>7}"
            f"{longest:>12.1f}"
        )
    print(
        f"logging cost: {call_cpu_ms:.2f} ms CPU per tick in MissionViz calls = {100 * share:.1f} % "
        f"of the {tick_off:.0f} ms tick (wall in calls {call_wall_ms:.2f} ms, inflated by other "
        f"processes on a shared machine)"
    )
    print(
        f"A/B: {extra_cpu_ms:+.2f} ms process CPU per tick with --rrd (rerun's threads included) = "
        f"{100 * extra_cpu_ms / tick_off:.1f} % of the tick; wall per tick "
        f"{100 * (tick_rrd / tick_off - 1):+.1f} %"
    )
    ok = share <= 0.10
    print("PASS" if ok else "FAIL", "(target <= 10 % of tick time)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
