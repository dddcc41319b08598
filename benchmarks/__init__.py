"""Benchmarks: each writes its figures to docs/results/. Run as ``python -m benchmarks.<name>``."""
