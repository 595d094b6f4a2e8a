#!/usr/bin/env bash
# Continue top-down weights on a dataset with `patriot train --init`: a new run (new optimizer and
# schedule) from earlier weights of the same model, e.g. to train the shipped networks further on
# new data. Each run checkpoints and resumes exactly (rerun after an interruption), then exports to
# $WEIGHTS. The multi-stage trainings kept for comparison in references/checkpoints/ were made this
# way (each stage's log's first line holds its exact command; src/patriot/weights/README.md).
#
# Usage: references/continue_topdown.sh [detector] [hrnet] [encdec]   (default: detector hrnet, one
#        after the other)
# Environment: DATA (dataset directory with train/ and val/, default runs/data), FROM (weights to
#              start from, default src/patriot/weights), WEIGHTS (export
#              directory, default runs/weights), THREADS (default 2), DEVICE (default auto),
#              HRNET_EPOCHS / HRNET_LR / HRNET_SIZE (default 5 / 5e-4 / 192 px crops), DETECTOR_EPOCHS / DETECTOR_LR (default
#              4 / 3e-4), ENCDEC_EPOCHS / ENCDEC_LR (default 10 / 5e-4), SEED (default 2), RUN (the runs/train/MODEL-RUN.pt name of this
#              continuation, default more).
# For example, two more epochs of the shipped hrnet and detector on data C, one thread each:
#   DATA=runs/dataC FROM=src/patriot/weights WEIGHTS=runs/weights_more RUN=more SEED=3 HRNET_EPOCHS=2 \
#     HRNET_LR=2e-4 THREADS=1 references/continue_topdown.sh hrnet
#   DATA=runs/dataC FROM=src/patriot/weights WEIGHTS=runs/weights_more RUN=more SEED=3 DETECTOR_EPOCHS=2 \
#     DETECTOR_LR=1.5e-4 THREADS=1 references/continue_topdown.sh detector
set -euo pipefail
# One function called on the last line: editing this file while a run uses it cannot break the
# running copy (bash reads a script as it goes).
main() {
cd "$(dirname "$0")/.."
FROM=${FROM:-src/patriot/weights}
WEIGHTS=${WEIGHTS:-runs/weights}
THREADS=${THREADS:-2}
DEVICE=${DEVICE:-auto}
MODELS=${*:-detector hrnet}
RUN=${RUN:-more}
DATA=${DATA:-runs/data}
COMMON=(--data "$DATA/train" --val "$DATA/val" --device "$DEVICE" --threads "$THREADS" --resume --seed "${SEED:-2}")
mkdir -p runs/train "$WEIGHTS"
for model in $MODELS; do
  case $model in
    detector) args=(train detector --epochs "${DETECTOR_EPOCHS:-4}" --batch-size 2 --lr "${DETECTOR_LR:-3e-4}" --warmup-steps 20
      --min-size 288 --max-size 512 --val-limit 80) ;;
    hrnet) args=(train hrnet --epochs "${HRNET_EPOCHS:-5}" --batch-size 16 --lr "${HRNET_LR:-5e-4}" --warmup-steps 50
      --input-size "${HRNET_SIZE:-192}" --val-limit 300) ;;
    encdec) args=(train encdec --epochs "${ENCDEC_EPOCHS:-10}" --batch-size 32 --lr "${ENCDEC_LR:-5e-4}" --warmup-steps 50
      --input-size 128 --val-limit 400) ;;
    *) echo "unknown model $model (detector, hrnet or encdec)" >&2; exit 2 ;;
  esac
  start="runs/train/$model-$RUN-from.pt"
  [ -f "$start" ] || cp "$FROM/$model.pt" "$start"  # FROM may be the export directory itself
  out="runs/train/$model-$RUN.pt"
  .venv/bin/patriot "${args[@]}" "${COMMON[@]}" --init "$start" --out "$out" \
    --export "$WEIGHTS/$model.pt"
  cp "$out.log.jsonl" "$WEIGHTS/$model.log.jsonl"
done
}
main "$@"; exit
