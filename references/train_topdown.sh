#!/usr/bin/env bash
# The recipes of the shipped top-down weights (see references/README.md for the sizing).
# Each command checkpoints every 200 steps / 5 minutes and resumes exactly: rerun this script after
# an interruption and it continues where it stopped. Finished models are exported (float16, no
# training state) to src/patriot/weights/, where `patriot track --pipeline hrnet|encdec` finds them.
#
# Usage: references/train_topdown.sh [detector] [hrnet] [encdec]   (default: all three)
# Environment: THREADS (torch CPU threads, default 2), DEVICE (default auto: cuda when present).
set -euo pipefail
cd "$(dirname "$0")/.."
THREADS=${THREADS:-2}
DEVICE=${DEVICE:-auto}
MODELS=${*:-detector hrnet encdec}
COMMON=(--data runs/data/train --val runs/data/val --seed 0 --device "$DEVICE" --threads "$THREADS" --resume)
mkdir -p runs/train src/patriot/weights
for model in $MODELS; do
  case $model in
    detector) args=(--epochs 6 --batch-size 2 --lr 3e-4 --min-size 360 --max-size 640 --val-limit 100) ;;
    hrnet) args=(--epochs 30 --batch-size 16 --lr 1e-3 --input-size 192 --val-limit 300) ;;
    encdec) args=(--epochs 40 --batch-size 32 --lr 1e-3 --input-size 128 --val-limit 400) ;;
    *) echo "unknown model $model" >&2; exit 2 ;;
  esac
  .venv/bin/patriot train "$model" "${COMMON[@]}" "${args[@]}" --out "runs/train/$model.pt" \
    --export "src/patriot/weights/$model.pt"
  cp "runs/train/$model.pt.log.jsonl" "src/patriot/weights/$model.log.jsonl"
done
