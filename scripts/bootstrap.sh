#!/usr/bin/env bash
# Create .venv with exactly the versions in requirements.lock (the ones the test suite passed
# with), system libraries included. Idempotent: re-running after a change of requirements.lock or
# pyproject.toml reinstalls; otherwise it returns at once. `make lock` refreshes the lock.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
VENV=.venv
STAMP=$VENV/.bootstrap-stamp
LOCK=requirements.lock
# Optional extras to install on top, each from its own lock (EXTRAS=cluster, or make
# venv-cluster: requirements-cluster.lock, written by `scripts/lock.sh cluster`). Unset: none.
EXTRAS=${EXTRAS:-}

install_extras() {
  local extra lock stamp
  for extra in ${EXTRAS//,/ }; do
    lock=requirements-$extra.lock
    stamp=$VENV/.bootstrap-stamp-$extra
    if [ ! -f "$lock" ]; then
      echo "bootstrap: $lock missing; run 'scripts/lock.sh $extra' to create it" >&2
      exit 1
    fi
    if [ -f "$stamp" ] && [ "$stamp" -nt "$lock" ] && [ "$stamp" -nt "$STAMP" ]; then
      continue
    fi
    "$VENV/bin/python" -m pip install -q --no-deps -r "$lock"
    "$VENV/bin/python" -m pip check >/dev/null || {
      echo "bootstrap: $lock does not fit requirements.lock (pip check); re-run 'scripts/lock.sh $extra':" >&2
      "$VENV/bin/python" -m pip check >&2
      exit 1
    }
    touch "$stamp"
    echo "bootstrap: extra '$extra' ready (from $lock)"
  done
}

# System libraries: open3d's wheel links libusb-1.0 and libgomp.
need=()
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || need+=(libusb-1.0-0)
ldconfig -p 2>/dev/null | grep -q 'libgomp.so.1' || need+=(libgomp1)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "bootstrap: installing system packages: ${need[*]}"
    (apt-get install -y -qq "${need[@]}" >/dev/null 2>&1) || { apt-get update -qq >/dev/null && apt-get install -y -qq "${need[@]}" >/dev/null; }
  else
    echo "bootstrap: missing system package(s): ${need[*]} — install them (e.g. sudo apt-get install ${need[*]}) and re-run" >&2
    exit 1
  fi
fi

# Headless Chromium for the report's screenshot test (skipped without it); optional.
if ! command -v chromium >/dev/null && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "bootstrap: installing chromium (headless report screenshots)"
  (DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1) || (apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1) \
    || echo "bootstrap: chromium not installed; the report screenshot test will be skipped" >&2
fi

if ! command -v "$PY" >/dev/null; then
  echo "bootstrap: $PY not found; bridge-inspector needs Python >= 3.11 (set PYTHON=...)" >&2
  exit 1
fi
if [ ! -f "$LOCK" ]; then
  echo "bootstrap: $LOCK missing; run 'make lock' to create it" >&2
  exit 1
fi

if [ -f "$STAMP" ] && [ "$STAMP" -nt pyproject.toml ] && [ "$STAMP" -nt "$LOCK" ]; then
  [ -z "$EXTRAS" ] || install_extras
  exit 0
fi
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
# pip, setuptools and wheel come from the lock too, so the editable build below is reproducible.
grep -iE '^(pip|setuptools|wheel)==' "$LOCK" > "$VENV/.bootstrap-tools.txt"
"$VENV/bin/python" -m pip install -q -r "$VENV/.bootstrap-tools.txt"
# Exactly the lock (no resolution), then the project itself without touching its dependencies.
"$VENV/bin/python" -m pip install -q --no-deps -r "$LOCK"
"$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation -e .
"$VENV/bin/python" -m pip check >/dev/null || {
  echo "bootstrap: the installed packages are inconsistent (pip check):" >&2
  "$VENV/bin/python" -m pip check >&2
  exit 1
}
touch "$STAMP"
echo "bootstrap: .venv ready (from $LOCK)"
[ -z "$EXTRAS" ] || install_extras
