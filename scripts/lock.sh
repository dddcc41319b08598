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
  # Installed wheels only (*.dist-info): some ROS wheels also carry an inner *.egg-info of the
  # same package under its bare name (action_msgs beside ros-action-msgs), which no index serves.
  "$TMP/venv/bin/python" - <<'PYEOF' | LC_ALL=C sort -f -u
import importlib.metadata as md
for dist in md.distributions():
    path = str(getattr(dist, "_path", ""))
    name = dist.metadata["Name"]
    if path.endswith(".dist-info") and name.lower() != "bridge-inspector":
        if not dist.read_text("direct_url.json") or "editable" not in dist.read_text("direct_url.json"):
            print(f"{name}=={dist.version}")
PYEOF
} > requirements.lock.tmp
mv requirements.lock.tmp requirements.lock
echo "lock: wrote requirements.lock ($(grep -vc '^#' requirements.lock) packages); run 'make test' before committing it"
