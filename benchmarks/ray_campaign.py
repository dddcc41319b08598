"""``eval --ray`` on a real local Ray cluster against ``eval --jobs 2`` (issue 27, item 4).

What it starts, all on this machine, all under ``nice`` and with a private temporary folder
(``--temp-dir``) and its own token file (``RAY_AUTH_TOKEN_PATH``; Ray 2.5x requires token
authentication), so it cannot join or disturb anyone else's Ray:

- ``ray start --head --node-ip-address 127.0.0.1 --port P --num-cpus 1`` (GCS, raylet), and
- ``ray start --address 127.0.0.1:P --num-cpus 1``: a second raylet, i.e. a second node of the
  same cluster on the same host (``--nodes 1``: a single head node with ``--num-cpus 2``).

Then the same campaign (``--worlds``, ``--attempts`` seeds, the shipped tree, the ``quick``
preset's keys, ``max_sim_time_s``, inline bundle adjustment) runs three times:

1. ``bridge-inspect eval --jobs 2``;
2. ``bridge-inspect eval --ray 127.0.0.1:P``: its scores must equal run 1's exactly;
3. ``eval --ray`` again, SIGINT to the eval process once the first mission has finished, then
   ``eval --ray --skip-done``: only the missions that had not finished may run again, and the
   final scores must equal run 1's.

"Scores" are every per-world figure of results.json except those that measure the machine
(wall time, real-time factor, per-frame milliseconds): Tables 1, 2, 3 and 5, collisions, faces,
images, robot time. Bundle adjustment runs inline (``slam.ba_async=false``): in its worker
process its results reach the tracker at a frame that depends on the machine's load, which no
two runs, on any engine, would share. Afterwards the cluster's own processes (those naming the
private folder, and their children) are stopped, also on failure or Ctrl-C; not ``ray stop``,
which ends every Ray process on the host, other users' included.

    .venv/bin/python -m benchmarks.ray_campaign                  # viaduct_2, 4 seeds, 30 s missions
    .venv/bin/python -m benchmarks.ray_campaign --attempts 2 --max-sim-time 20 --no-publish
"""

from __future__ import annotations

import argparse
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
MACHINE_KEYS = {"wall_time_s", "real_time_factor", "tick_ms", "segmentation_ms", "slam_ms"}
"""Figures that measure the machine, not the mission: left out of the comparison."""
MACHINE_KEY_PARTS = ("_ms", "wall", "real_time")


def score_view(results: dict[str, Any]) -> dict[str, Any]:
    """The per-world figures of a results.json that a deterministic mission reproduces: all but
    timings (keys naming milliseconds, wall time or the real-time factor) and file paths."""

    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {
                k: strip(v)
                for k, v in x.items()
                if not any(p in k for p in MACHINE_KEY_PARTS) and k not in ("path", "run")
            }
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return strip(results["worlds"])


def differences(a: Any, b: Any, where: str = "") -> list[str]:
    """Where two score views differ (``worlds.viaduct_2.table5.low[1]: 0.25 != 0.5``)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}.{k}: only in {'first' if k in a else 'second'}")
            else:
                out += differences(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{where}[{i}]")]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"]


class LocalCluster:
    """A Ray cluster of ``nodes`` raylets on this host, one CPU each (one node: two CPUs),
    in a private temporary folder; ``stop()`` ends exactly its processes."""

    def __init__(self, nodes: int, nice: int) -> None:
        self.nodes, self.nice = nodes, nice
        self.tmp = Path(tempfile.mkdtemp(prefix="bi-ray-"))  # short: Ray's socket paths
        token = self.tmp / "auth_token"
        token.write_text(secrets.token_hex(32))
        token.chmod(0o600)
        self.env = {
            **os.environ,
            "RAY_AUTH_TOKEN_PATH": str(token),
            "RAY_USAGE_STATS_ENABLED": "0",
        }
        self.port = _free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.commands: list[str] = []

    def _ray(self, *args: str) -> None:
        cmd = ["nice", "-n", str(self.nice), str(Path(sys.executable).parent / "ray"), *args]
        self.commands.append(" ".join(["ray", *args]).replace(str(self.tmp), "$TMP"))
        proc = subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=180)
        if proc.returncode != 0:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            raise RuntimeError(f"{' '.join(cmd[3:5])} failed: " + " | ".join(tail))

    def start(self) -> None:
        common = [
            "--temp-dir",
            str(self.tmp),
            "--object-store-memory",
            str(100 * 1024 * 1024),
            "--disable-usage-stats",
        ]
        head_cpus = "1" if self.nodes > 1 else "2"
        self._ray(
            "start",
            "--head",
            "--node-ip-address",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--num-cpus",
            head_cpus,
            "--include-dashboard=false",
            *common,
        )
        for _ in range(self.nodes - 1):
            self._ray("start", "--address", self.address, "--num-cpus", "1", *common)

    def stop(self) -> list[int]:
        """SIGTERM then SIGKILL to every process whose arguments name this cluster's folder,
        and their children; the pids it stopped."""
        import psutil

        me = psutil.Process()
        spare = {me.pid, *(p.pid for p in me.parents())}
        tag = str(self.tmp)
        roots = []
        for p in psutil.process_iter(["cmdline"]):
            try:
                args = p.info["cmdline"] or []
                if p.pid not in spare and any(a.startswith("-") and tag in a for a in args):
                    roots.append(p)
            except psutil.Error:
                continue
        procs: dict[int, Any] = {}
        for r in roots:
            try:
                for p in [r, *r.children(recursive=True)]:
                    if p.pid not in spare:
                        procs[p.pid] = p
            except psutil.Error:
                continue
        for p in procs.values():
            try:
                p.terminate()
            except psutil.Error:
                pass
        _, alive = psutil.wait_procs(list(procs.values()), timeout=20)
        for p in alive:
            try:
                p.kill()
            except psutil.Error:
                pass
        psutil.wait_procs(alive, timeout=10)
        shutil.rmtree(self.tmp, ignore_errors=True)
        return sorted(procs)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def eval_command(args: argparse.Namespace, out: Path, *engine: str) -> list[str]:
    """The ``bridge-inspect eval`` command of one campaign (as ``python -m executive.cli``)."""
    from executive.config import PRESETS

    keys = {**PRESETS["quick"], "max_sim_time_s": args.max_sim_time, "slam.ba_async": "false"}
    sets = [x for k, v in keys.items() for x in ("--set", f"{k}={v}")]
    return [
        "nice",
        "-n",
        str(args.nice),
        sys.executable,
        "-m",
        "executive.cli",
        "eval",
        "--worlds",
        *args.worlds,
        "--attempts",
        str(args.attempts),
        "--out",
        str(out),
        *sets,
        *engine,
    ]


def shown(cmd: list[str]) -> str:
    """A command as the page shows it: ``bridge-inspect eval ...`` without nice and the venv."""
    i = cmd.index("eval")
    return " ".join(["bridge-inspect", *cmd[i:]]).replace(str(REPO) + os.sep, "")


def run_campaign(cmd: list[str], env: dict[str, str], log: Path) -> dict[str, Any]:
    """Run one eval to the end: exit code, wall time, results.json, attempts that ran."""
    t0 = time.monotonic()
    with log.open("w") as f:
        rc = subprocess.run(cmd, env=env, cwd=REPO, stdout=f, stderr=subprocess.STDOUT).returncode
    wall = time.monotonic() - t0
    return {"rc": rc, "wall_s": wall, **_outcome(cmd, log)}


def _outcome(cmd: list[str], log: Path) -> dict[str, Any]:
    out = Path(cmd[cmd.index("--out") + 1])
    if not out.is_absolute():
        out = REPO / out
    text = log.read_text(errors="replace")
    ran = re.findall(r"eval \[[#-]*\] (\d+)/(\d+)  (\S+ #\d+): (.*?)  elapsed", text)
    results = (
        json.loads((out / "results.json").read_text()) if (out / "results.json").exists() else None
    )
    return {"ran": [f"{label}: {what}" for _, _, label, what in ran], "results": results}


def run_interrupted(cmd: list[str], env: dict[str, str], log: Path, runs: Path) -> dict[str, Any]:
    """Start the campaign, SIGINT the eval process once one mission has finished (its summary
    written with an outcome other than ``interrupted``), wait for it to exit."""
    t0 = time.monotonic()
    with log.open("w") as f:
        proc = subprocess.Popen(cmd, env=env, cwd=REPO, stdout=f, stderr=subprocess.STDOUT)
        sent_at = None
        while proc.poll() is None:
            if sent_at is None and _finished(runs):
                time.sleep(2.0)  # let its record reach the driver
                proc.send_signal(signal.SIGINT)
                sent_at = time.monotonic() - t0
            time.sleep(0.5)
    before = {d.name: _summary_outcome(d) for d in sorted(runs.glob("attempt-*"))}
    return {
        "rc": proc.returncode,
        "wall_s": time.monotonic() - t0,
        "sigint_at_s": sent_at,
        "folders": before,
        **_outcome(cmd, log),
    }


def _summary_outcome(d: Path) -> str | None:
    try:
        return json.loads((d / "summary.json").read_text()).get("outcome")
    except (OSError, json.JSONDecodeError):
        return None


def _finished(runs: Path) -> list[str]:
    return [
        d.name
        for d in runs.glob("attempt-*")
        if d.name[8:].isdigit() and _summary_outcome(d) not in (None, "interrupted")
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", nargs="+", default=["viaduct_2"])
    ap.add_argument("--attempts", type=int, default=4, help="missions (seeds 1..N) per world")
    ap.add_argument("--max-sim-time", type=float, default=30.0, help="robot seconds per mission")
    ap.add_argument("--nodes", type=int, choices=(1, 2), default=2, help="raylets on this host")
    ap.add_argument("--nice", type=int, default=10, help="niceness of Ray and the missions")
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_ray")
    ap.add_argument("--no-interrupt", action="store_true", help="skip the Ctrl-C / resume run")
    ap.add_argument("--no-publish", action="store_true", help="do not write docs/results/ray.*")
    args = ap.parse_args(argv)
    try:
        import ray
    except ModuleNotFoundError:
        print("ray_campaign: needs the extra 'cluster' (make venv-cluster)", file=sys.stderr)
        return 2
    if args.out.exists():
        shutil.rmtree(args.out)  # the benchmark's own scratch folder: every run starts afresh
    args.out.mkdir(parents=True)
    load_before = os.getloadavg()
    cluster = LocalCluster(args.nodes, args.nice)
    report: dict[str, Any] = {"ray_version": ray.__version__, "campaigns": {}}
    ok = False
    try:
        jobs_cmd = eval_command(args, args.out / "jobs", "--jobs", "2")
        print("campaign 1/3: --jobs 2", flush=True)
        jobs = run_campaign(jobs_cmd, dict(os.environ), args.out / "jobs.log")
        cluster.start()
        print(f"cluster: {cluster.nodes} node(s) at {cluster.address}", flush=True)
        ray_cmd = eval_command(args, args.out / "ray", "--ray", cluster.address)
        print("campaign 2/3: --ray", flush=True)
        on_ray = run_campaign(ray_cmd, cluster.env, args.out / "ray.log")
        report["campaigns"] = {
            "jobs": {"command": shown(jobs_cmd), **_brief(jobs)},
            "ray": {"command": shown(ray_cmd), **_brief(on_ray)},
        }
        checks = {"jobs_ok": jobs["rc"] == 0, "ray_ok": on_ray["rc"] == 0}
        diff = (
            differences(score_view(jobs["results"]), score_view(on_ray["results"]), "worlds")
            if jobs["results"] and on_ray["results"]
            else ["a campaign wrote no results.json"]
        )
        checks["ray_equals_jobs"] = not diff
        report["ray_vs_jobs_differences"] = diff[:20]
        if not args.no_interrupt:
            print(
                "campaign 3/3: --ray, SIGINT after the first mission, then --skip-done", flush=True
            )
            out3 = args.out / "ray_resume"
            cut_cmd = eval_command(args, out3, "--ray", cluster.address)
            runs = out3 / "runs" / args.worlds[0]
            cut = run_interrupted(cut_cmd, cluster.env, args.out / "ray_cut.log", runs)
            finished_before = sorted(
                k for k, v in cut["folders"].items() if v not in (None, "interrupted")
            )
            resume_cmd = [*cut_cmd, "--skip-done"]
            resumed = run_campaign(resume_cmd, cluster.env, args.out / "ray_resume.log")
            planned = args.attempts * len(args.worlds)
            rerun = [r.split(":")[0] for r in resumed["ran"]]
            kept = [f"{_label(args.worlds[0])} #{k[8:]}" for k in finished_before]
            rdiff = (
                differences(score_view(jobs["results"]), score_view(resumed["results"]), "worlds")
                if jobs["results"] and resumed["results"]
                else ["no results.json after the resume"]
            )
            checks.update(
                interrupted_exit_130=cut["rc"] == 130,
                some_finished_before=bool(finished_before) and len(finished_before) < planned,
                only_missing_reran=sorted(rerun)
                == sorted(
                    f"{_label(w)} #{k}"
                    for w in args.worlds
                    for k in range(1, args.attempts + 1)
                    if f"{_label(w)} #{k}" not in kept
                ),
                resumed_equals_jobs=not rdiff,
            )
            report["campaigns"]["ray_interrupted"] = {
                "command": shown(cut_cmd) + "   # SIGINT after the first finished mission",
                "sigint_at_s": cut["sigint_at_s"],
                "folders_after_sigint": cut["folders"],
                **_brief(cut),
            }
            report["campaigns"]["ray_resumed"] = {"command": shown(resume_cmd), **_brief(resumed)}
            report["resumed_vs_jobs_differences"] = rdiff[:20]
        report["checks"] = checks
        ok = all(checks.values())
    finally:
        stopped = cluster.stop()
        report["cluster"] = {
            "nodes": cluster.nodes,
            "cpus": 2,
            "started_with": cluster.commands,
            "processes_stopped": len(stopped),
        }
    report["load_average_1min"] = {"before": load_before[0], "after": os.getloadavg()[0]}
    report["scores"] = score_view(jobs["results"]) if jobs.get("results") else None
    print(json.dumps(report["checks"], indent=1))
    if not args.no_publish:
        from executive.io.provenance import write_result

        j, m = write_result("ray", report, "Campaigns on a Ray cluster", page(report, args))
        print(f"wrote {m} and {j}")
    return 0 if ok else 1


def _label(world: str) -> str:
    from executive.evaluation.score import world_label

    return world_label(world)


def _brief(c: dict[str, Any]) -> dict[str, Any]:
    res = c.get("results") or {}
    camp = res.get("campaign") or {}
    return {
        "rc": c["rc"],
        "wall_s": round(c["wall_s"], 1),
        "missions_ran": c["ran"],
        "nodes": camp.get("nodes") or {},
        "mission_wall_s": {
            f"{name} {Path(r.get('run', '?')).name}": (r.get("mission") or {}).get("wall_time_s")
            for name, w in res.get("worlds", {}).items()
            for r in w.get("runs", [])
        },
    }


def page(report: dict[str, Any], args: argparse.Namespace) -> str:
    """The markdown body of docs/results/ray.md."""
    c = report["campaigns"]
    checks = report["checks"]
    yes = {True: "**yes**", False: "**no**"}
    rows = [
        "| campaign | engine | exit | wall time (s) | missions run |",
        "|---|---|---|---|---|",
    ]
    for name, what in (
        ("jobs", "`--jobs 2` (local process pool)"),
        ("ray", "`--ray` (2-node cluster)"),
        ("ray_interrupted", "`--ray`, SIGINT after the first finished mission"),
        ("ray_resumed", "`--ray --skip-done`"),
    ):
        if name in c:
            rows.append(
                f"| {name} | {what} | {c[name]['rc']} | {c[name]['wall_s']:.0f} | "
                f"{len(c[name]['missions_ran'])} |"
            )
    w0: dict[str, Any] = next(iter((report.get("scores") or {}).values()), {})
    t5 = w0.get("table5", {})
    lines = [
        f"Ray {report['ray_version']}; {args.attempts} missions of {args.worlds} (seeds 1-"
        f"{args.attempts}, the shipped tree, the `quick` preset's 320x240 camera, "
        f"{args.max_sim_time:.0f} s of robot time each, inline bundle adjustment).",
        "",
        "The cluster: "
        + "; ".join(f"`{x}`" for x in report["cluster"]["started_with"])
        + " (one host, private `--temp-dir` and token; stopped by process id afterwards).",
        "",
        *rows,
        "",
        f"- Ray scores equal `--jobs 2` scores (Tables 1, 2, 3, 5, collisions, faces, images, "
        f"robot time; timings left out): {yes[checks['ray_equals_jobs']]}",
    ]
    if "interrupted_exit_130" in checks:
        cut = c["ray_interrupted"]
        lines += [
            f"- Ctrl-C (SIGINT at {cut['sigint_at_s']:.0f} s) ended the Ray campaign with exit 130: "
            f"{yes[checks['interrupted_exit_130']]}; run folders then: "
            + ", ".join(
                f"{k} {v or 'not finished'}" for k, v in cut["folders_after_sigint"].items()
            ),
            f"- `--skip-done` ran only the missions that had not finished "
            f"({', '.join(c['ray_resumed']['missions_ran']) or 'none'}): "
            f"{yes[checks['only_missing_reran']]}",
            f"- resumed campaign's scores equal the uninterrupted `--jobs 2` ones: "
            f"{yes[checks['resumed_equals_jobs']]}",
        ]
    lines += [
        "",
        f"Table 5 of the campaigns (25 cm / 50 cm): low {t5.get('low')}, high {t5.get('high')}.",
        "",
        f"Wall times on a 2-core machine shared with other engineers' work (1-min load average "
        f"{report['load_average_1min']['before']:.1f} before, "
        f"{report['load_average_1min']['after']:.1f} after): upper bounds, not the engines' "
        "speed; both engines run two missions at a time.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
