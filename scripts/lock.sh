#!/usr/bin/env bash
# Refresh requirements.lock on purpose: resolve pyproject.toml's dependencies (with the dev extra)
# afresh in a throw-away virtualenv and freeze the exact versions that resolved.
# Run `make lock`, then `make test`; commit the lock only if the suite passes with it.
# `scripts/lock.sh EXTRA` (make lock-cluster) writes requirements-EXTRA.lock instead; see below.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
EXTRA=${1:-}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
"$PY" -m venv "$TMP/venv"
"$TMP/venv/bin/python" -m pip install -q --upgrade pip setuptools wheel
if [ -n "$EXTRA" ]; then
  # `scripts/lock.sh cluster` (make lock-cluster): requirements-cluster.lock holds what the extra
  # adds on top of requirements.lock, resolved in a fresh environment with every package the base
  # lock names held at its version (re-run it after `make lock`). bootstrap.sh installs it only
  # when asked (EXTRAS=cluster, make venv-cluster).
  [ -f requirements.lock ] || { echo "lock: requirements.lock missing; run 'make lock' first" >&2; exit 1; }
  grep -q "^$EXTRA = " pyproject.toml || { echo "lock: pyproject.toml has no optional extra '$EXTRA'" >&2; exit 1; }
  "$TMP/venv/bin/python" -m pip install -q --dry-run --ignore-installed --report "$TMP/report.json" \
    -c requirements.lock ".[$EXTRA]"
  {
    echo "# requirements-$EXTRA.lock: the extra '$EXTRA' on top of requirements.lock (Linux x86_64, Python 3.11)."
    echo "# Written by 'make lock-$EXTRA' (scripts/lock.sh $EXTRA); 'EXTRAS=$EXTRA scripts/bootstrap.sh' installs it."
    "$TMP/venv/bin/python" - "$TMP/report.json" <<'PYEOF' | LC_ALL=C sort -f -u
import json, re, sys
norm = lambda n: re.sub(r"[-_.]+", "-", n).lower()
base = {norm(line.split("==")[0]) for line in open("requirements.lock") if "==" in line}
for item in json.load(open(sys.argv[1]))["install"]:
    name, version = item["metadata"]["name"], item["metadata"]["version"]
    if norm(name) not in base and norm(name) != "bridge-inspector":
        print(f"{name}=={version}")
PYEOF
  } > "requirements-$EXTRA.lock.tmp"
  mv "requirements-$EXTRA.lock.tmp" "requirements-$EXTRA.lock"
  echo "lock: wrote requirements-$EXTRA.lock ($(grep -vc '^#' "requirements-$EXTRA.lock") packages)"
  exit 0
fi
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
