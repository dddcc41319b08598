#!/usr/bin/env bash
# Refresh requirements.lock on purpose: resolve pyproject.toml's dependencies (with the dev extra)
# afresh in a throw-away virtualenv and freeze the exact versions that resolved.
# Run `make lock`, then `make test`; commit the lock only if the suite passes with it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
"$PY" -m venv "$TMP/venv"
"$TMP/venv/bin/python" -m pip install -q --upgrade pip setuptools wheel
"$TMP/venv/bin/python" -m pip install -q ".[dev]"
{
  echo "# requirements.lock: the exact versions the test suite passed with (Linux x86_64, Python 3.11)."
  echo "# Written by 'make lock' (scripts/lock.sh) from pyproject.toml; scripts/bootstrap.sh installs it."
  "$TMP/venv/bin/python" -m pip freeze --all --exclude-editable | grep -v -i '^bridge-inspector' | LC_ALL=C sort -f
} > requirements.lock.tmp
mv requirements.lock.tmp requirements.lock
echo "lock: wrote requirements.lock ($(grep -vc '^#' requirements.lock) packages); run 'make test' before committing it"
