#!/usr/bin/env bash
# Set up .venv/ (if needed), then lint and run the whole test suite. CI runs exactly this.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
# The board's real-browser test drives Debian's Chromium (never a downloaded browser build).
if [ ! -x /usr/bin/chromium ] && command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
  echo "test: installing Debian's chromium for the browser test"
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } \
    || echo "test: could not install chromium; the browser test will be skipped"
fi
.venv/bin/ruff check src tests benchmarks references scripts
.venv/bin/ruff format --check src tests benchmarks references scripts
.venv/bin/python -m pytest "$@"
