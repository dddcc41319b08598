"""Tests for executive.evaluation.cluster (eval --ray) and the resume rules it relies on.

The Ray tests share one private local instance (the ``local_ray`` fixture of this folder's
conftest.py); they skip where the optional extra 'cluster' is not installed.
"""

from __future__ import annotations

import io
import json
import os
import signal
import socket
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from executive.evaluation import cluster
from executive.evaluation.evaluate import (
    INTERRUPTED,
    Attempt,
    EvalConfig,
    Progress,
    evaluate,
    pending_attempts,
    plan_attempts,
    worker_env,
)
from tests.executive.evaluation.test_evaluate import fake_runner


def test_workers_get_the_checkout_root_on_their_path():
    first = cluster.worker_pythonpath({"PYTHONPATH": "/opt/extra"}).split(os.pathsep)
    assert (Path(first[0]) / "executive" / "__init__.py").is_file()
    assert (Path(first[0]) / "pyproject.toml").is_file()
    assert first[1:] == ["/opt/extra"]
    assert cluster.worker_pythonpath({}) == first[0]


def test_worker_threads_are_capped_unless_the_driver_sets_them():
    assert worker_env({}) == {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    assert worker_env({"OMP_NUM_THREADS": "4"})["OMP_NUM_THREADS"] == "4"


def _summary(d: Path, outcome: str) -> None:
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps({"outcome": outcome}))


def test_an_interrupted_attempt_runs_again_on_skip_done(tmp_path):
    plan = plan_attempts(EvalConfig(worlds=("viaduct_2",), attempts=3, out=tmp_path))
    runs = tmp_path / "runs" / "viaduct_2"
    _summary(runs / "attempt-1", "timeout")  # finished, whatever its outcome
    _summary(runs / "attempt-2", "interrupted")  # Ctrl-C cut it short: not a result
    todo = pending_attempts(plan, skip_done=True)
    assert [a.index for a in todo] == [2, 3]
    kept = runs / "attempt-2.incomplete-1" / "summary.json"
    assert json.loads(kept.read_text())["outcome"] == "interrupted"  # kept, not deleted
    assert (runs / "attempt-1" / "summary.json").exists()
    # without --skip-done an interrupted folder is no reason to refuse the campaign
    _summary(tmp_path / "b" / "runs" / "viaduct_2" / "attempt-1", "interrupted")
    fresh = plan_attempts(EvalConfig(worlds=("viaduct_2",), attempts=1, out=tmp_path / "b"))
    assert [a.index for a in pending_attempts(fresh, skip_done=False)] == [1]


def test_ray_missing_or_unreachable_is_one_line(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ModuleNotFoundError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ValueError, match="optional extra 'cluster'"):
        cluster.connect("auto")


def test_an_address_where_nothing_listens_is_one_line_at_once():
    with socket.socket() as s:  # a port that was free a moment ago and has no listener
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=f"--ray 127.0.0.1:{port}: no Ray cluster answers"):
        cluster.check_reachable(f"127.0.0.1:{port}")
    assert time.monotonic() - t0 < cluster.CONNECT_TIMEOUT_S + 1
    with pytest.raises(ValueError, match="expected HOST:PORT"):
        cluster.check_reachable("head-node")


# --- on a local Ray instance -----------------------------------------------------------------


def env_runner(attempt: Attempt) -> dict:
    """Reports what a mission process on the worker would see, then writes a finished run."""
    rec = fake_runner(attempt)
    return {
        **rec,
        "threads": attempt.options.get("threads"),
        "omp": os.environ.get("OMP_NUM_THREADS"),
        "openblas": os.environ.get("OPENBLAS_NUM_THREADS"),
        "cwd": os.getcwd(),
    }


@pytest.mark.slow
def test_ray_workers_run_like_jobs_processes(local_ray, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plan = plan_attempts(EvalConfig(worlds=("viaduct_2",), attempts=2, out=Path("camp")))
    assert not Path(plan[0].out_dir).is_absolute()
    recs = cluster.run_on_ray(plan, "local", env_runner, Progress(2, io.StringIO()))
    assert [r["ok"] for r in recs] == [True, True]
    for r in recs:  # one thread per library, in the driver's directory, as --jobs 2 has it
        assert (r["threads"], r["omp"], r["openblas"]) == (1, "1", "1")
        assert r["cwd"] == str(tmp_path)
        assert r["node"]["node_id"] == local_ray.get_runtime_context().get_node_id()
    assert (tmp_path / "camp" / "runs" / "viaduct_2" / "attempt-2" / "summary.json").exists()


def lost_folder_runner(attempt: Attempt) -> dict:
    """A mission that finished on another machine: its folder is not on this filesystem."""
    return {"attempt": {"index": attempt.index}, "ok": True, "outcome": "completed"}


@pytest.mark.slow
def test_a_run_folder_the_driver_cannot_see_is_a_failure(local_ray, tmp_path):
    plan = plan_attempts(EvalConfig(worlds=("viaduct_2",), attempts=1, out=tmp_path))
    (rec,) = cluster.run_on_ray(plan, "local", lost_folder_runner, Progress(1, io.StringIO()))
    assert not rec["ok"] and "every node mounts at the same path" in rec["error"]


def finishing_runner(attempt: Attempt) -> dict:
    """``fake_runner``'s finished run for any seed (it has hand-made captures for seeds 1, 2)."""
    return fake_runner(replace(attempt, seed=1 + (attempt.seed - 1) % 2))


def stoppable_runner(attempt: Attempt) -> dict:
    """Attempt 1 finishes at once; the others run until SIGINT, then end as a mission does on
    Ctrl-C (summary.json with outcome ``interrupted``)."""
    if attempt.index == 1:
        return finishing_runner(attempt)
    stop = threading.Event()
    old = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        d = Path(attempt.out_dir)
        d.mkdir(parents=True, exist_ok=True)
        (d / "started").write_text("")
        t0 = time.monotonic()
        while not stop.is_set() and time.monotonic() - t0 < 400:
            time.sleep(0.05)
        (d / "summary.json").write_text(json.dumps({"outcome": "interrupted"}))
        return {"attempt": {"index": attempt.index}, "ok": True, "outcome": "interrupted"}
    finally:
        signal.signal(signal.SIGINT, old)


@pytest.mark.slow
def test_ctrl_c_on_ray_stops_cleanly_and_skip_done_finishes_it(local_ray, tmp_path, monkeypatch):
    monkeypatch.setattr(cluster, "STOP_GRACE_S", 30.0)
    # 4 attempts on 2 CPUs: 1 finishes, 2 and 3 run until Ctrl-C, 4 is still queued then
    cfg = EvalConfig(worlds=("viaduct_2",), attempts=4, out=tmp_path, jobs=2, ray_address="local")
    runs = tmp_path / "runs" / "viaduct_2"

    def ctrl_c_when_two_are_running() -> None:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 300:  # fresh Ray workers start slowly on a loaded machine
            started = [(runs / f"attempt-{k}" / "started").exists() for k in (2, 3)]
            if (runs / "attempt-1" / "summary.json").exists() and sum(started) >= 1:
                break
            time.sleep(0.1)
        time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=ctrl_c_when_two_are_running, daemon=True).start()
    first = evaluate(cfg, runner=stoppable_runner, stream=io.StringIO())
    assert INTERRUPTED.is_set() and first["campaign"]["interrupted"]
    outcomes = {
        k: json.loads((runs / f"attempt-{k}" / "summary.json").read_text())["outcome"]
        for k in range(1, 5)
        if (runs / f"attempt-{k}" / "summary.json").exists()
    }
    assert outcomes[1] == "completed"
    assert set(outcomes.values()) - {"completed"} <= {"interrupted"}
    assert len(outcomes) < 4  # attempt 4 (or 3) was queued and never started
    # resumed: only the attempts that did not finish run, now to the end
    err = io.StringIO()
    results = evaluate(replace(cfg, skip_done=True), runner=finishing_runner, stream=err)
    assert "3/3" in err.getvalue()  # attempts 2, 3 and 4, not 1
    assert not results["campaign"]["interrupted"]
    assert results["worlds"]["viaduct_2"]["finished"] == 4
    assert set(results["campaign"]["nodes"]) == {f"viaduct_2 #{k}" for k in (2, 3, 4)}
    assert any(p.name.startswith("attempt-2.incomplete-") for p in runs.iterdir())
