#!/usr/bin/env bash
# Training and validation data for the top-down models: random scenes rendered at the demo's scale
# (0.5: the rig's 1920×1080 cameras at 960×540), merged into runs/data/{train,val}.
# Until `patriot synth` ships this uses references/random_scenarios.py; with it:
#   patriot synth --out runs/data/train --scenes 40 --seed 1 --scale 0.5
#   patriot synth --out runs/data/val --scenes 6 --seed 2 --scale 0.5
# Usage: references/make_data.sh [TRAIN_SCENES=40] [VAL_SCENES=6]   (about 8 s per scene here)
set -euo pipefail
cd "$(dirname "$0")/.."
TRAIN=${1:-40}
VAL=${2:-6}
PY=.venv/bin/python
PATRIOT=.venv/bin/patriot
for split in train:1:$TRAIN val:2:$VAL; do
  IFS=: read -r name seed count <<<"$split"
  $PY references/random_scenarios.py scenes --out runs/scenes/$name --count "$count" --seed "$seed"
  for scenario in runs/scenes/$name/*.json; do
    out=runs/renders/$name/$(basename "$scenario" .json)
    [ -f "$out/annotations.json" ] || $PATRIOT render "$scenario" --out "$out" --scale 0.5 --quiet
  done
  $PY references/random_scenarios.py merge runs/renders/$name/scene_* --out runs/data/$name
done
