#!/usr/bin/env bash
# Set up .venv/ (if needed), then lint and run the whole test suite. CI runs exactly this.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
.venv/bin/ruff check src tests benchmarks references scripts
.venv/bin/ruff format --check src tests benchmarks references scripts
.venv/bin/python -m pytest "$@"
