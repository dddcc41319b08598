"""How much of a mission's tick time the live view costs (issue 10: <= 10 %).

Runs the same short sim mission (same world, seed and length) with ``--viz off`` and with
``--rrd``, and reports

* the time spent inside the ``MissionViz`` calls, as a share of the mission loop's wall time
  (a timing proxy wraps the view the runner creates), and
* the wall time per simulated second of both runs (A/B), which also catches the cost of rerun's
  background encoder and writer threads.

    .venv/bin/python benchmarks/viz_overhead.py [--world viaduct_2] [--sim-s 15] [--width 320]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from executive.viz import MissionViz  # noqa: E402


class TimedViz:
    """Forwards every call to the real view and adds up the seconds spent in each method."""

    def __init__(self, inner: MissionViz) -> None:
        self._inner = inner
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.longest: dict[str, float] = defaultdict(float)

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._inner, name)
        if not callable(attr) or not name.startswith(("log_", "close")):
            return attr

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return attr(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                self.seconds[name] += dt
                self.calls[name] += 1
                self.longest[name] = max(self.longest[name], dt)

        return timed


def run(world: str, sim_s: float, mode: str, out: Path, width: int | None, seed: int) -> dict:
    from executive.runner import MissionConfig, run_mission

    created: list[TimedViz] = []
    original = MissionViz.create

    def create(*args: Any, **kwargs: Any) -> Any:
        proxy = TimedViz(original(*args, **kwargs))
        created.append(proxy)
        return proxy

    MissionViz.create = staticmethod(create)  # type: ignore[method-assign]
    try:
        height = None if width is None else width * 3 // 4
        cfg = MissionConfig(
            world=world,
            seed=seed,
            out=out,
            segmenter="oracle",
            max_sim_time_s=sim_s,
            viz=mode,
            rrd_path=str(out / "mission.rrd") if mode == "rrd" else None,
            width=width,
            height=height,
            progress=False,
        )
        t0 = time.perf_counter()
        summary = run_mission(cfg)
        wall = time.perf_counter() - t0
    finally:
        MissionViz.create = original  # type: ignore[method-assign]
    proxy = created[0]
    rrd = out / "mission.rrd"
    return {
        "mode": mode,
        "wall_s": wall,
        "loop_wall_s": float(summary["wall_time_s"]),
        "sim_s": float(summary["sim_time_s"]),
        "ticks": int(summary.get("ticks", 0)),
        "viz_s": sum(proxy.seconds.values()),
        "per_method": dict(proxy.seconds),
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
        off = run(args.world, args.sim_s, "off", Path(tmp) / "off", width, args.seed)
        rrd = run(args.world, args.sim_s, "rrd", Path(tmp) / "rrd", width, args.seed)
    share = rrd["viz_s"] / rrd["loop_wall_s"]
    per_tick_ms = 1e3 * rrd["viz_s"] / max(rrd["ticks"], 1)
    tick_off = 1e3 * off["loop_wall_s"] / max(off["ticks"], 1)
    tick_rrd = 1e3 * rrd["loop_wall_s"] / max(rrd["ticks"], 1)
    print(f"world {args.world}, {args.sim_s:g} s simulated, camera width {width or 'world'}")
    print(f"{'':28}{'viz off':>12}{'--rrd':>12}")
    print(f"{'ticks':28}{off['ticks']:>12}{rrd['ticks']:>12}")
    print(f"{'mission loop wall (s)':28}{off['loop_wall_s']:>12.1f}{rrd['loop_wall_s']:>12.1f}")
    print(f"{'wall ms per tick':28}{tick_off:>12.1f}{tick_rrd:>12.1f}")
    print(f"{'time in MissionViz calls (s)':28}{off['viz_s']:>12.3f}{rrd['viz_s']:>12.3f}")
    print(f"{'recording size (MB)':28}{'':>12}{rrd['rrd_mb']:>12.1f}")
    print(f"  {'per method':<18}{'total s':>9}{'calls':>7}{'longest ms':>12}")
    for name, s in sorted(rrd["per_method"].items(), key=lambda kv: -kv[1]):
        longest = 1e3 * rrd["longest"][name]
        print(f"  {name:<18}{s:>9.3f}{rrd['calls'][name]:>7}{longest:>12.1f}")
    ab = tick_rrd / tick_off - 1.0
    print(
        f"logging cost: {per_tick_ms:.2f} ms per tick = {100 * share:.1f} % of tick time "
        f"(A/B wall per tick {100 * ab:+.1f} %, noisy on a shared machine)"
    )
    ok = share <= 0.10
    print("PASS" if ok else "FAIL", "(target <= 10 % of tick time)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
