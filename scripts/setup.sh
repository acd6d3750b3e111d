#!/usr/bin/env bash
# Create or reuse the project's virtual environment in .venv and install everything it needs:
# Debian packages for headless MuJoCo rendering (EGL, OSMesa fallback), then the pinned Python
# packages and safecl itself (editable). With --test also what the test suite needs beyond that:
# Chromium and ChromeDriver (the browser test of the book) and Ray (the cluster backend's test).
# Safe to rerun: each step is skipped when already done. Usage: scripts/setup.sh [--test]
set -euo pipefail
cd "$(dirname "$0")/.."

for_tests=0
[ "${1:-}" = "--test" ] && for_tests=1

debs=(libegl1 libgl1 libosmesa6 libglfw3)
[ "$for_tests" = 1 ] && debs+=(chromium chromium-driver)
missing=()
for pkg in "${debs[@]}"; do
  dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq </dev/null
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" </dev/null >/dev/null
fi

PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
fi
if [ -L .venv ]; then
  # a linked environment (e.g. the pipeline test's copy of the tree): use it as it is
  exit 0
fi
stamp=.venv/.safecl-installed
want=$(cat requirements-lock.txt pyproject.toml | sha256sum | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing pinned Python packages (requirements-lock.txt)"
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements-lock.txt </dev/null
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps -e . </dev/null
  echo "$want" > "$stamp"
fi
if [ "$for_tests" = 1 ] && ! .venv/bin/python -c "import ray" 2>/dev/null; then
  echo "setup: installing the Ray extra for the tests (requirements-ray.txt)"
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements-ray.txt </dev/null
fi
