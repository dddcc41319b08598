"""The Ray instance the evaluation tests share (``eval --ray local``)."""

from __future__ import annotations

import os
import secrets

import pytest


@pytest.fixture(scope="session")
def local_ray(tmp_path_factory):
    """A private Ray instance of 2 CPUs for the whole session, with its own token file: no
    ~/.ray/auth_token is written, and no second instance starts (Ray keeps the first token it
    read for the life of the process). Skipped without the optional extra 'cluster'."""
    ray = pytest.importorskip("ray")
    from executive.evaluation import cluster

    token = tmp_path_factory.mktemp("ray") / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    before = os.environ.get("RAY_AUTH_TOKEN_PATH")
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
    assert cluster.connect("local", local_cpus=2)
    yield ray
    ray.shutdown()
    if before is None:
        os.environ.pop("RAY_AUTH_TOKEN_PATH", None)
    else:
        os.environ["RAY_AUTH_TOKEN_PATH"] = before
