"""Fixtures every test package shares.

Real data sets (real photographs, TUM RGB-D sequences) are not in the repository: a test that
needs one asks ``real_data("tum_fr1_xyz_pair")`` and is skipped when the folder is absent. They
are looked up in ``$BRIDGE_INSPECTOR_DATA`` (a folder holding the data sets), else in the
repository's ``data/`` folder (gitignored).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def data_root() -> Path:
    """Where the real data sets live (``$BRIDGE_INSPECTOR_DATA`` or ``data/``)."""
    return Path(os.environ.get("BRIDGE_INSPECTOR_DATA") or REPO / "data")


@pytest.fixture
def repo_root() -> Path:
    """The repository's root folder (trees/, docs/, sim/worlds/ are under it)."""
    return REPO


@pytest.fixture
def real_data() -> Callable[[str], Path]:
    """``real_data(name)``: the folder of a real data set, or skip the test when it is absent."""

    def find(name: str) -> Path:
        path = data_root() / name
        if not path.is_dir():
            pytest.skip(f"real data set {name!r} not present under {data_root()}")
        return path

    return find
