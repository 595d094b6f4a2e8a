#!/usr/bin/env bash
# Continue the shipped top-down weights on today's data (references/make_data.sh: `patriot synth`
# 200 scenes) with `patriot train --init`: how a CPU-only project keeps training across sessions.
# This is the stage that made the current src/patriot/weights/{detector,hrnet}.pt from the
# previous stage's weights (see src/patriot/weights/README.md for the whole chain); each run
# checkpoints and resumes exactly (rerun after an interruption), then exports to $WEIGHTS.
#
# Usage: references/continue_topdown.sh [detector] [hrnet]   (default: both, one after the other)
# Environment: FROM (weights to start from, default src/patriot/weights), WEIGHTS (export
#              directory, default runs/weights), THREADS (default 2), DEVICE (default auto),
#              HRNET_EPOCHS / HRNET_LR (default 5 / 5e-4), DETECTOR_EPOCHS / DETECTOR_LR (default
#              4 / 3e-4), SEED (default 2), RUN (the runs/train/MODEL-RUN.pt name of this
#              continuation, default more).
# As run here (2-core CPU, both side by side, one thread each; hrnet ≈ 2.3 s a step of 16 crops,
# detector ≈ 1.5 s a step of 2 images, ≈ 1 h in all with channels-last weights):
#   FROM=references/checkpoints THREADS=1 references/continue_topdown.sh detector &
#   FROM=references/checkpoints THREADS=1 references/continue_topdown.sh hrnet
set -euo pipefail
cd "$(dirname "$0")/.."
FROM=${FROM:-src/patriot/weights}
WEIGHTS=${WEIGHTS:-runs/weights}
THREADS=${THREADS:-2}
DEVICE=${DEVICE:-auto}
MODELS=${*:-detector hrnet}
RUN=${RUN:-more}
COMMON=(--data runs/data/train --val runs/data/val --device "$DEVICE" --threads "$THREADS" --resume --seed "${SEED:-2}")
mkdir -p runs/train "$WEIGHTS"
for model in $MODELS; do
  case $model in
    detector) args=(train detector --epochs "${DETECTOR_EPOCHS:-4}" --batch-size 2 --lr "${DETECTOR_LR:-3e-4}" --warmup-steps 20
      --min-size 288 --max-size 512 --val-limit 80) ;;
    hrnet) args=(train hrnet --epochs "${HRNET_EPOCHS:-5}" --batch-size 16 --lr "${HRNET_LR:-5e-4}" --warmup-steps 50
      --input-size 192 --val-limit 300) ;;
    *) echo "unknown model $model (detector or hrnet)" >&2; exit 2 ;;
  esac
  start="runs/train/$model-$RUN-from.pt"
  [ -f "$start" ] || cp "$FROM/$model.pt" "$start"  # FROM may be the export directory itself
  out="runs/train/$model-$RUN.pt"
  .venv/bin/patriot "${args[@]}" "${COMMON[@]}" --init "$start" --out "$out" \
    --export "$WEIGHTS/$model.pt"
  cp "$out.log.jsonl" "$WEIGHTS/$model.log.jsonl"
done
