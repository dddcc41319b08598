"""A campaign's attempts on a Ray cluster (``bridge-inspect eval --ray ADDRESS``).

The same missions as the local process pool, with the same environment: one CPU per attempt
(``num_cpus=1``; renderer and network on one thread, ``OMP_NUM_THREADS=1``), a fresh worker
process per attempt (``max_calls=1``), run in the driver's working directory so that a relative
``--out``, ``--tree`` or world file means the same on every node. The run folders are written by
the node that ran the attempt: on a multi-machine cluster ``OUT`` must be on a filesystem every
node mounts at the same path (docs/evaluation.md). Ctrl-C cancels the queued attempts and asks
the running ones to stop (their missions end with outcome ``interrupted``, which ``--skip-done``
runs again).
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from executive.evaluation.attempts import (
    INTERRUPTED,
    Attempt,
    Progress,
    _status_text,
    one_thread_each,
    worker_env,
)

CHECKOUT = Path(__file__).resolve().parents[2]
"""The repository root: on every node's worker ``sys.path``, so ``executive`` imports from it."""
STOP_GRACE_S = 60.0
"""How long interrupted missions get to write their summary before their workers are killed."""
POLL_S = 1.0
"""Longest wait on the cluster between two checks for Ctrl-C, in seconds."""


def worker_pythonpath(environ: Mapping[str, str] | None = None) -> str:
    """``PYTHONPATH`` for the workers: this checkout, then whatever the driver's adds."""
    extra = (os.environ if environ is None else environ).get("PYTHONPATH", "")
    return os.pathsep.join(p for p in (str(CHECKOUT), extra) if p)


def run_in(
    cwd: str, runner: Callable[[Attempt], dict[str, Any]], attempt: Attempt
) -> dict[str, Any]:
    """One attempt on a Ray worker, from the driver's working directory ``cwd``; the record
    names the node (Ray node id and host) it ran on."""
    import ray

    node = {"node_id": ray.get_runtime_context().get_node_id(), "host": socket.gethostname()}
    if not os.path.isdir(cwd):
        return {
            "attempt": asdict(attempt),
            "ok": False,
            "error": f"{cwd}: the driver's working directory is not on host {node['host']}; "
            "start every node from the same checkout path",
            "node": node,
        }
    os.chdir(cwd)  # the worker runs this one attempt only (max_calls=1)
    return {**runner(attempt), "node": node}


CONNECT_TIMEOUT_S = 5.0
"""How long the cluster's address may take to accept a TCP connection (``ray.init`` itself waits
minutes on an address where nothing listens)."""


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """One line (ValueError) when nothing accepts connections at ``HOST:PORT`` or
    ``ray://HOST:PORT``; ``auto`` and ``local`` are left to Ray."""
    if address in ("auto", "local"):
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"--ray {address}: expected HOST:PORT, ray://HOST:PORT, auto or local")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ValueError(
            f"--ray {address}: no Ray cluster answers there ({exc.strerror or exc}); "
            "start its head with 'ray start --head' and use the address it prints"
        ) from None


def connect(address: str, local_cpus: int = 1) -> bool:
    """``ray.init`` for ``address`` (``local``: a private instance of ``local_cpus`` CPUs) unless
    this process is connected already; True when it connected here. A cluster that cannot be
    reached is bad input: one line naming the address."""
    try:
        import ray
    except ModuleNotFoundError:
        raise ValueError(
            "--ray needs the optional extra 'cluster' (make venv-cluster, or "
            "pip install 'bridge-inspector[cluster]')"
        ) from None
    if ray.is_initialized():
        return False
    check_reachable(address)
    runtime_env = {"env_vars": {**worker_env(), "PYTHONPATH": worker_pythonpath()}}
    try:
        if address == "local":
            ray.init(
                num_cpus=local_cpus,
                include_dashboard=False,
                runtime_env=runtime_env,
                log_to_driver=False,
            )
        else:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
    except Exception as exc:  # ConnectionError, AuthenticationError, a bad address ...
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ValueError(f"--ray {address}: cannot connect to a Ray cluster: {first}") from exc
    return True


def run_on_ray(
    attempts: Sequence[Attempt],
    address: str,
    runner: Callable[[Attempt], dict[str, Any]],
    progress: Progress,
    local_cpus: int = 1,
) -> list[dict[str, Any]]:
    """Every attempt as a Ray task on the cluster at ``address``; the records in order."""
    import ray

    attempts = one_thread_each(attempts)  # each task holds one CPU, as each --jobs process does
    started = connect(address, local_cpus)
    results: dict[int, dict[str, Any]] = {}
    try:
        # no retries: a worker or node that died leaves a partial folder, which --skip-done
        # keeps (renamed) and runs again, rather than a retry writing over it
        remote = ray.remote(num_cpus=1, max_calls=1, max_retries=0)(run_in)
        cwd = os.getcwd()
        refs = {remote.remote(cwd, runner, a): i for i, a in enumerate(attempts)}
        try:
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1, timeout=POLL_S)
                for ref in done:
                    i = refs.pop(ref)
                    results[i] = _record(ray, ref, attempts[i])
                    progress.update(_status_text(results[i]))
        except KeyboardInterrupt:
            _stop(ray, refs, attempts, results)
            INTERRUPTED.set()
        return [results[i] for i in range(len(attempts))]
    finally:
        if started:
            ray.shutdown()


def _record(ray: Any, ref: Any, attempt: Attempt) -> dict[str, Any]:
    """The task's record; a task that died, or whose run folder the driver cannot see, failed."""
    try:
        rec = ray.get(ref)
    except ray.exceptions.TaskCancelledError:
        return {"attempt": asdict(attempt), "ok": False, "error": "interrupted"}
    except Exception as exc:  # the worker process died, or the runner could not be unpickled
        first = (str(exc).strip().splitlines() or [""])[0]
        return {"attempt": asdict(attempt), "ok": False, "error": f"{type(exc).__name__}: {first}"}
    rec = {**rec, "attempt": asdict(attempt)}  # as the driver planned it
    if rec.get("ok") and not (Path(attempt.out_dir) / "summary.json").exists():
        host = (rec.get("node") or {}).get("host", "?")
        rec = {
            **rec,
            "ok": False,
            "error": f"finished on host {host}, but {attempt.out_dir} has no summary.json here: "
            "OUT must be on a filesystem every node mounts at the same path",
        }
    return rec


def _stop(ray: Any, refs: dict[Any, int], attempts: Sequence[Attempt], results: dict) -> None:
    """After Ctrl-C: queued attempts never start, running missions end cleanly (their summary
    says ``interrupted``); a worker still busy after ``STOP_GRACE_S`` is killed."""
    for ref in refs:
        ray.cancel(ref, force=False)  # a KeyboardInterrupt (SIGINT) in the running mission
    finished, _ = ray.wait(list(refs), num_returns=len(refs), timeout=STOP_GRACE_S)
    for ref in set(refs) - set(finished):
        ray.cancel(ref, force=True)
    for ref, i in refs.items():
        rec = _record(ray, ref, attempts[i]) if ref in finished else None
        results[i] = rec or {"attempt": asdict(attempts[i]), "ok": False, "error": "interrupted"}
