#!/usr/bin/env bash
# Set up .venv/ (if needed), then run PATRIOT's main job: `patriot demo`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
exec .venv/bin/patriot demo "$@"
