#!/usr/bin/env bash
# Continue the shipped top-down weights on today's data (references/make_data.sh: `patriot synth`
# 200 scenes) with `patriot train --init`: how a CPU-only project keeps training across sessions.
# This is the stage that made the current src/patriot/weights/{detector,hrnet}.pt from the
# previous stage's weights (see src/patriot/weights/README.md for the whole chain); each run
# checkpoints and resumes exactly (rerun after an interruption), then exports to $WEIGHTS.
#
# Usage: references/continue_topdown.sh [detector] [hrnet] [encdec]   (default: detector hrnet, one
#        after the other)
# Environment: DATA (dataset directory with train/ and val/, default runs/data), FROM (weights to
#              start from, default src/patriot/weights), WEIGHTS (export
#              directory, default runs/weights), THREADS (default 2), DEVICE (default auto),
#              HRNET_EPOCHS / HRNET_LR / HRNET_SIZE (default 5 / 5e-4 / 192 px crops), DETECTOR_EPOCHS / DETECTOR_LR (default
#              4 / 3e-4), ENCDEC_EPOCHS / ENCDEC_LR (default 10 / 5e-4), SEED (default 2), RUN (the runs/train/MODEL-RUN.pt name of this
#              continuation, default more).
# As run here (2-core CPU, the two models side by side on one thread each; hrnet ≈ 2.3 s a step of
# 16 crops, detector ≈ 1.4 s a step of 2 images, with channels-last weights), two rounds; the
# logs' first lines hold the exact commands (round 1's --init named the stage-2 files directly,
# references/checkpoints/{detector,hrnet}.pt, now only in git: `git show 531ad06:PATH`):
#   FROM=references/checkpoints THREADS=1 references/continue_topdown.sh detector &   # ≈ 55 min
#   FROM=references/checkpoints THREADS=1 references/continue_topdown.sh hrnet        # ≈ 70 min
#   FROM=runs/weights WEIGHTS=runs/weights2 RUN=more2 SEED=3 DETECTOR_EPOCHS=2 DETECTOR_LR=1.5e-4 \
#     THREADS=1 references/continue_topdown.sh detector &                            # ≈ 27 min
#   FROM=runs/weights WEIGHTS=runs/weights2 RUN=more2 SEED=3 HRNET_EPOCHS=3 HRNET_LR=3e-4 \
#     THREADS=1 references/continue_topdown.sh hrnet                                 # ≈ 36 min
# and runs/weights2/{detector,hrnet}.pt became src/patriot/weights/. Fourth session (hrnet and
# encdec side by side, then hrnet on the rebalanced data C alone):
#   FROM=src/patriot/weights WEIGHTS=runs/weights3 RUN=more3 SEED=4 HRNET_EPOCHS=6 HRNET_LR=3e-4 \
#     THREADS=1 references/continue_topdown.sh hrnet                                  # ≈ 75 min
#   FROM=src/patriot/weights WEIGHTS=runs/weights3 RUN=more3 SEED=4 ENCDEC_EPOCHS=10 ENCDEC_LR=5e-4 \
#     THREADS=1 references/continue_topdown.sh encdec                                 # ≈ 30 min
#   references/make_data.sh 200 runs/dataC
#   DATA=runs/dataC FROM=runs/weights3 WEIGHTS=runs/weights4 RUN=c4 SEED=5 HRNET_EPOCHS=2 \
#     HRNET_LR=3e-4 THREADS=1 references/continue_topdown.sh hrnet                    # ≈ 21 min
#   DATA=runs/dataC FROM=runs/weights4 WEIGHTS=runs/weights5 RUN=c5 SEED=6 HRNET_EPOCHS=2 \
#     HRNET_LR=2e-4 THREADS=1 references/continue_topdown.sh hrnet                    # ≈ 21 min
# and runs/weights5/hrnet.pt, runs/weights3/encdec.pt became src/patriot/weights/. Fifth session
# (one thread each, side by side; the encdec line is a validation only, `--max-steps 0`, that
# records the shipped encdec's reference-point sigma in its configuration):
#   DATA=runs/dataC FROM=src/patriot/weights WEIGHTS=runs/weights6 RUN=c6 SEED=7 HRNET_EPOCHS=8 \
#     HRNET_LR=2e-4 THREADS=1 references/continue_topdown.sh hrnet                    # ≈ 88 min
#   DATA=runs/dataC FROM=src/patriot/weights WEIGHTS=runs/weights6 RUN=c6 SEED=7 DETECTOR_EPOCHS=3 \
#     DETECTOR_LR=1.5e-4 THREADS=1 references/continue_topdown.sh detector            # ≈ 45 min
#   .venv/bin/patriot train encdec --epochs 1 --batch-size 32 --lr 5e-4 --warmup-steps 50 \
#     --input-size 128 --val-limit 400 --data runs/dataC/train --val runs/dataC/val --threads 1 \
#     --seed 7 --max-steps 0 --init src/patriot/weights/encdec.pt --out runs/train/encdec-cal.pt \
#     --export runs/weights6/encdec.pt                                                  # ≈ 1 min
#   DATA=runs/dataC FROM=src/patriot/weights WEIGHTS=runs/weights7 RUN=h256 SEED=8 HRNET_EPOCHS=3 \
#     HRNET_LR=2e-4 HRNET_SIZE=256 THREADS=1 references/continue_topdown.sh hrnet     # ≈ 55 min
#   (the last one ran as the same `patriot train` command by hand, before HRNET_SIZE existed)
# and in the sixth (encdec stage 3; the 256 px hrnet continuation, not shipped):
#   DATA=runs/dataC FROM=runs/weights7 WEIGHTS=runs/weights8 RUN=h256b SEED=9 HRNET_EPOCHS=4 \
#     HRNET_LR=1.5e-4 HRNET_SIZE=256 THREADS=1 references/continue_topdown.sh hrnet   # ≈ 70 min
#   DATA=runs/dataC FROM=src/patriot/weights WEIGHTS=runs/weights9 RUN=c9 SEED=10 ENCDEC_EPOCHS=10 \
#     ENCDEC_LR=5e-4 THREADS=1 references/continue_topdown.sh encdec                  # ≈ 25 min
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
