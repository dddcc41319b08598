# bridge-inspector — the two commands a new user needs are `make demo` and `make test`.
PY := .venv/bin/python
export PYTHONHASHSEED := 0

.PHONY: venv venv-cluster lock lock-cluster demo test test-fast lint format bench clean

venv:
	@bash scripts/bootstrap.sh

# .venv plus the optional extra 'cluster' (Ray, for `eval --ray`) from requirements-cluster.lock.
venv-cluster:
	@EXTRAS=cluster bash scripts/bootstrap.sh

# Re-resolve the dependencies on purpose and rewrite requirements.lock (then run make test).
lock:
	@bash scripts/lock.sh

# Rewrite requirements-cluster.lock (the 'cluster' extra on top of requirements.lock).
lock-cluster:
	@bash scripts/lock.sh cluster

demo: venv
	$(PY) -m executive.cli run --out out/demo

test: venv
	$(PY) -m pytest -p no:cacheprovider tests

test-fast: venv
	$(PY) -m pytest -p no:cacheprovider -m "not slow and not ros" tests

lint: venv
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	.venv/bin/lint-imports --no-cache
	$(PY) -m mypy core behaviors trees perception mapping navigation robots sim executive

format: venv
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

bench: venv
	$(PY) -m benchmarks.run_all

clean:
	rm -rf out .pytest_cache .mypy_cache .ruff_cache
