#!/usr/bin/env bash
# Create .venv and install langpolicy with its dependencies (offline-capable wheels only).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v ldconfig >/dev/null || ! ldconfig -p 2>/dev/null | grep -q libEGL.so.1; then
  # Offscreen rendering needs Mesa's EGL (software rendering on the CPU).
  if command -v apt-get >/dev/null; then
    (apt-get update -qq && apt-get install -y -qq libegl1 libgl1 libosmesa6 >/dev/null) || true
  fi
fi
if ! command -v chromium >/dev/null && command -v apt-get >/dev/null; then
  # The web page's browser test (tests/serve) drives Debian's Chromium, headless.
  (apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium >/dev/null) || true
fi
[ -d .venv ] || python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
# the tested versions (constraints.txt); pyproject.toml states the ranges a user may have
python -m pip install -q -c constraints.txt -e ".[dev,serve,ray]"
