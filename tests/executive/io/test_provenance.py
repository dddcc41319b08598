"""Tests for executive.io.provenance: results land in the repository's docs/results/."""

from __future__ import annotations

from executive.evaluation import report
from executive.io import provenance


def test_results_folders_are_the_repositorys(repo_root):
    assert provenance.ROOT == repo_root
    assert provenance.RESULTS == repo_root / "docs" / "results"
    assert report.RESULTS_DIR == repo_root / "docs" / "results"


def test_a_benchmark_file_is_named_as_its_module(repo_root):
    argv = [str(repo_root / "benchmarks" / "ray_campaign.py"), "--attempts", "4"]
    assert provenance.command_line(argv) == "python -m benchmarks.ray_campaign --attempts 4"
