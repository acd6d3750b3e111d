#!/usr/bin/env bash
# Create or reuse the project's virtual environment in .venv and install everything it needs:
# Debian packages for headless MuJoCo rendering (EGL, OSMesa fallback), optionally Chromium for
# the browser test of the book, then the pinned Python packages and safecl itself (editable).
# Safe to rerun: each step is skipped when already done. Usage: scripts/setup.sh [--browser]
set -euo pipefail
cd "$(dirname "$0")/.."

want_browser=0
[ "${1:-}" = "--browser" ] && want_browser=1

debs=(libegl1 libgl1 libosmesa6 libglfw3)
[ "$want_browser" = 1 ] && debs+=(chromium chromium-driver)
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
stamp=.venv/.safecl-installed
want=$(cat requirements-lock.txt pyproject.toml | sha256sum | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing pinned Python packages (requirements-lock.txt)"
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements-lock.txt </dev/null
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps -e . </dev/null
  echo "$want" > "$stamp"
fi
