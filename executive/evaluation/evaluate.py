"""The evaluation harness: N missions per world in parallel, then the paper's Tables 1-5 (issue 8).

``evaluate(EvalConfig(...))`` plans attempts (world x seed), runs each as
``executive.mission.runner.run_mission`` in its own process (``ProcessPoolExecutor``; or on a Ray cluster
with ``ray_address``), each into ``OUT/runs/<world>/attempt-<k>/``, then scores every run against
the world's ground truth and writes ``OUT/results.json`` and ``OUT/results.md``. Scoring alone
(``executive.evaluation.score.score_runs``) works on any folder of finished runs.
"""

from __future__ import annotations

import io
import json
import os
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

from executive.evaluation import tables as tables
from executive.evaluation import worker
from executive.evaluation.attempts import (
    INTERRUPTED,
    ONE_THREAD_ENV,
    Attempt,
    Progress,
    _status_text,
    one_thread_each,
    worker_env,
)
from executive.evaluation.runs import nan_to_none
from executive.evaluation.score import score_runs, world_label
from executive.io.summary import MissionSummary, Outcome, SummaryError


@dataclass(frozen=True)
class EvalConfig:
    """One evaluation campaign."""

    worlds: tuple[str, ...]
    """World names or files (``viaduct_6``, ``sim/worlds/skewed_6.yaml``)."""
    attempts: int = 5
    """Missions per world, each with its own seed."""
    out: Path = Path("out/eval")
    jobs: int = 1
    """Local worker processes."""
    tree: str | None = None
    """Mission tree file (None: the runner's default tree)."""
    lab: bool = False
    """Use the laboratory tolerances (12.5 / 25 cm) instead of the synthetic ones (25 / 50 cm)."""
    ray_address: str | None = None
    """Spread attempts over this Ray cluster (``auto``, ``HOST:6379`` as ``ray start --head``
    prints it, ``ray://HOST:10001``, or ``local`` for a private instance of ``jobs`` CPUs)."""
    base_seed: int = 0
    """Attempt k (1-based) runs with seed ``base_seed + k``."""
    options: dict[str, Any] = field(default_factory=dict)
    """Mission configuration keys (``slam.compass``, or the old flat names such as
    ``max_sim_time_s``) with their values, set on every attempt (``executive.config.build``)."""
    skip_done: bool = False
    """Keep attempts that already hold a summary.json and run only the others (a resumed
    campaign); without it such a folder is an error, so no finished run is ever overwritten."""

    @property
    def tolerances_m(self) -> tuple[float, float]:
        return tables.LAB_TOLERANCES_M if self.lab else tables.PAPER_TOLERANCES_M


def plan_attempts(config: EvalConfig) -> list[Attempt]:
    """Every (world, attempt) of ``config``, attempt folders under ``out/runs``."""
    if config.attempts < 1:
        raise ValueError(f"--attempts {config.attempts}: need at least 1")
    if not config.worlds:
        raise ValueError("--worlds: name at least one world")
    out = []
    for world in config.worlds:
        for k in range(1, config.attempts + 1):
            d = config.out / "runs" / world_label(world) / f"attempt-{k}"
            out.append(
                Attempt(world, k, config.base_seed + k, str(d), config.tree, dict(config.options))
            )
    return out


def mission_kwargs(attempt: Attempt) -> dict[str, Any]:
    """The configuration keys of an attempt for ``executive.config.build`` (its progress lines
    stay quiet)."""
    kwargs: dict[str, Any] = {"progress": False, **attempt.options}
    kwargs.update(world=attempt.world, seed=attempt.seed, out=Path(attempt.out_dir))
    if attempt.tree:
        kwargs["tree"] = attempt.tree
    return kwargs


def _finished(run_dir: Path) -> bool:
    """Whether a run folder holds a finished mission: a summary.json whose outcome is not
    ``interrupted`` (a mission Ctrl-C cut short wrote its summary too, but did not finish)."""
    path = run_dir / "summary.json"
    if not path.exists():
        return False
    try:
        outcome = MissionSummary.read(path).outcome
    except SummaryError:
        return False  # a torn or foreign summary: not a result to keep
    return outcome != Outcome.INTERRUPTED


def pending_attempts(attempts: Sequence[Attempt], skip_done: bool) -> list[Attempt]:
    """The attempts still to run. A finished one (summary.json, outcome not ``interrupted``) is
    kept with ``skip_done`` and is an error otherwise; an unfinished or interrupted folder is
    renamed ``attempt-<k>.incomplete-<n>`` (kept, never deleted) and the attempt runs again."""
    todo = []
    for a in attempts:
        d = Path(a.out_dir)
        if _finished(d):
            if skip_done:
                continue
            raise ValueError(
                f"{d} holds a finished mission: use --skip-done to keep it, --rescore to score "
                "the runs as they are, or another --out"
            )
        if d.exists():
            n = 1
            while d.with_name(f"{d.name}.incomplete-{n}").exists():
                n += 1
            d.rename(d.with_name(f"{d.name}.incomplete-{n}"))
        todo.append(a)
    return todo


def run_attempt(attempt: Attempt) -> dict[str, Any]:
    """Run one mission (in a worker process) and return a small status record. Ctrl-C before
    the mission started (``executive.evaluation.worker``) is an ``interrupted`` record."""
    t0 = time.monotonic()
    try:
        with worker.task():
            from executive.config import build
            from executive.mission.runner import run_mission

            cfg = build(mission_kwargs(attempt), source="--set")
            summary = run_mission(cfg, stream=io.StringIO())
        return {
            "attempt": asdict(attempt),
            "ok": True,
            "outcome": summary.outcome.value if summary.outcome is not None else None,
            "wall_s": time.monotonic() - t0,
        }
    except KeyboardInterrupt:  # not a crash: no error.txt, and no traceback on the terminal
        return {
            "attempt": asdict(attempt),
            "ok": False,
            "error": "interrupted",
            "wall_s": time.monotonic() - t0,
        }
    except Exception as exc:  # a crashed mission is a result, not the end of the campaign
        Path(attempt.out_dir).mkdir(parents=True, exist_ok=True)
        (Path(attempt.out_dir) / "error.txt").write_text(traceback.format_exc(), encoding="utf-8")
        return {
            "attempt": asdict(attempt),
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "wall_s": time.monotonic() - t0,
        }


def run_all(
    attempts: Sequence[Attempt],
    jobs: int = 1,
    ray_address: str | None = None,
    runner: Callable[[Attempt], dict[str, Any]] = run_attempt,
    stream: TextIO | None = None,
) -> list[dict[str, Any]]:
    """Run every attempt, ``jobs`` at a time in fresh processes (or on Ray); records in order."""
    progress = Progress(len(attempts), stream)
    if ray_address:
        from executive.evaluation.cluster import run_on_ray

        return run_on_ray(attempts, ray_address, runner, progress, local_cpus=max(1, jobs))
    results: dict[int, dict[str, Any]] = {}
    import multiprocessing as mp

    env_before = {k: os.environ.get(k) for k in ONE_THREAD_ENV}
    if jobs > 1:  # one core per mission: threaded libraries must not oversubscribe
        os.environ.update(worker_env())
        attempts = one_thread_each(attempts)
    try:
        with ProcessPoolExecutor(
            max_workers=max(1, jobs),
            mp_context=mp.get_context("spawn"),
            max_tasks_per_child=1,
            initializer=worker.init,  # Ctrl-C: no traceback from a waiting or importing worker
        ) as pool:
            # at most ``jobs`` submitted at a time: after Ctrl-C nothing queued starts
            queue = iter(enumerate(attempts))
            pending: dict[Future[dict[str, Any]], int] = {}

            def submit_next() -> None:
                nxt = next(queue, None)
                if nxt is not None:
                    pending[pool.submit(runner, nxt[1])] = nxt[0]

            try:
                for _ in range(max(1, jobs)):  # Ctrl-C may come while the workers start
                    submit_next()
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        i = pending.pop(fut)
                        try:
                            rec = fut.result()
                        except Exception as exc:  # the worker process itself died
                            rec = {"attempt": asdict(attempts[i]), "ok": False, "error": repr(exc)}
                        results[i] = rec
                        progress.update(_status_text(rec))
                        submit_next()
            except KeyboardInterrupt:
                # Ctrl-C reached the workers too: their missions end cleanly (outcome
                # "interrupted", summary written); queued attempts never start
                pool.shutdown(wait=True, cancel_futures=True)
                for fut, i in pending.items():  # what the running workers reported at the end
                    if fut.done() and not fut.cancelled() and fut.exception() is None:
                        results[i] = fut.result()
                for i in range(len(attempts)):  # running, queued, or caught mid-submit
                    if i in results:
                        continue
                    results[i] = {
                        "attempt": asdict(attempts[i]),
                        "ok": False,
                        "error": "interrupted",
                    }
                INTERRUPTED.set()
    finally:
        for k, v in env_before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return [results[i] for i in range(len(attempts))]


def evaluate(
    config: EvalConfig,
    runner: Callable[[Attempt], dict[str, Any]] = run_attempt,
    run: bool = True,
    stream: TextIO | None = None,
    command: str | None = None,
) -> dict[str, Any]:
    """Run the campaign (unless ``run`` is False), score it, write results.json and results.md."""
    from executive.evaluation.report import provenance, results_markdown

    config.out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    records: list[dict[str, Any]] = []
    INTERRUPTED.clear()
    if run:
        todo = pending_attempts(plan_attempts(config), config.skip_done)
        records = run_all(todo, config.jobs, config.ray_address, runner, stream)
    results = score_runs(
        config.out, config.worlds, config.tolerances_m, config.lab, config.attempts if run else None
    )
    results["campaign"] = {
        "command": command,
        "attempts_per_world": config.attempts,
        "jobs": config.jobs,
        "ray": config.ray_address,
        "tree": config.tree,
        "wall_time_s": time.monotonic() - t0 if run else None,
        "crashed": [r for r in records if not r.get("ok")],
        "nodes": {  # on Ray: which node ran each attempt (Ray node id)
            f"{world_label(r['attempt']['world'])} #{r['attempt']['index']}": r["node"]["node_id"]
            for r in records
            if r.get("node")
        },
        "interrupted": INTERRUPTED.is_set(),
        "cpu_count": os.cpu_count(),
        **provenance(),
    }
    previous = config.out / "results.json"
    if not run and previous.exists():  # re-scored: the campaign that made the runs stays on record
        try:
            old = json.loads(previous.read_text(encoding="utf-8")).get("campaign") or {}
        except json.JSONDecodeError:
            old = {}
        if old.get("wall_time_s") is not None:
            results["campaign"] = {**old, "rescored_with": command}
    from executive.io.tum import write_text_atomic

    write_text_atomic(config.out / "results.json", json.dumps(nan_to_none(results), indent=1))
    write_text_atomic(config.out / "results.md", results_markdown(results))
    return results
