#!/usr/bin/env bash
# Training and validation data for every network: `patriot synth` random scenes rendered at the
# demo's scale (0.5: the rig's 1920×1080 cameras at 960×540) into runs/data/{train,val}. Deterministic
# for the seed; the evaluation scenario (two-aircraft-occlusion) is never part of it.
# Usage: references/make_data.sh [SCENES=200] [OUT=runs/data]   (200 scenes ≈ 1200 images, a few
# minutes here)
set -euo pipefail
cd "$(dirname "$0")/.."
SCENES=${1:-200}
OUT=${2:-runs/data}
.venv/bin/patriot synth --out "$OUT" --scenes "$SCENES" --seed 1 --scale 0.5 --val-fraction 0.1
