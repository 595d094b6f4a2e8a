#!/usr/bin/env bash
# The recipes of the bottom-up weights (references/README.md, "Bottom-up"). Same data
# as the top-down recipes (references/make_data.sh). Each command checkpoints every 200 steps /
# 5 minutes and resumes exactly: rerun this script after an interruption and it continues. Finished
# models are exported (float16, no training state) to src/patriot/weights/, where
# `patriot track --pipeline higherhrnet|pifpaf` finds them.
#
# Usage: references/train_bottomup.sh [pifpaf] [higherhrnet]   (default: both)
# Environment: THREADS (torch CPU threads, default 2), DEVICE (default auto: cuda when present),
# VAL (validation directory, default DATA/val), WIDTH (network input width, default 640 → 640×352;
# use 960 → 960×544 on a GPU, or with CROP on the CPU), EPOCHS (default
# 40; the learning-rate schedule spans them, so a shorter CPU run sets fewer rather than stopping
# early), SEED (default 0), WEIGHTS (export directory, default src/patriot/weights), RUN (suffix of the
# runs/train/MODEL-RUN.pt checkpoint, default none), FROM (a checkpoint or exported weights to start
# from with `--init`, e.g. an earlier export, with one MODEL; default: from scratch), LR
# (peak learning rate, default 1e-3), DATA (the dataset directory with train/ and val/, default
# runs/data; the shipped weights trained on runs/dataD), CONFIDENCE_LOSS (pifpaf: balanced, the
# default, or focal; see `patriot train --help`), HEATMAP_LOSS (higherhrnet: balanced, the default, or mse),
# CROP (train on CROP×CROP windows of the frame resized to WIDTH; default 0: whole frames),
# TAG_WEIGHT (higherhrnet: the pull/push loss weight, default 1e-3), INIT_BACKBONE (a top-down hrnet
# checkpoint to start from, e.g. src/patriot/weights/hrnet.pt; pifpaf then runs on that HRNet, its
# fields at stride 4, instead of a ShuffleNetV2), BACKBONE (pifpaf's `--backbone`; a run started with FROM
# from an HRNet pifpaf sets hrnet_w18_small_v2, the default only with INIT_BACKBONE).
# The shipped src/patriot/weights/pifpaf.pt: one epoch on the shipped top-down hrnet, then two more
# from that export (data D, validated on data C's validation; src/patriot/weights/README.md):
#   DATA=runs/dataD VAL=runs/dataC/val WEIGHTS=runs/weights_pt1 RUN=pt1 SEED=6 EPOCHS=1 WIDTH=960 CROP=320 \
#     LR=5e-4 THREADS=1 INIT_BACKBONE=src/patriot/weights/hrnet.pt references/train_bottomup.sh pifpaf
#   DATA=runs/dataD VAL=runs/dataC/val WEIGHTS=runs/weights_pt2 RUN=pt2 SEED=7 EPOCHS=2 WIDTH=960 CROP=320 \
#     LR=5e-4 THREADS=1 BACKBONE=hrnet_w18_small_v2 FROM=runs/weights_pt1/pifpaf.pt references/train_bottomup.sh pifpaf
# The shipped src/patriot/weights/pifpaf_shufflenet.pt: four epochs from scratch on a ShuffleNetV2 at 640 px, then
# three more from that export at lr 5e-4 and three more from that one at lr 3e-4:
#   DATA=runs/dataD VAL=runs/dataC/val WEIGHTS=runs/weights_sn RUN=sn SEED=0 EPOCHS=4 WIDTH=640 CROP=320 \
#     THREADS=1 references/train_bottomup.sh pifpaf
#   DATA=runs/dataD VAL=runs/dataC/val WEIGHTS=runs/weights_sn2 RUN=sn2 SEED=1 EPOCHS=3 WIDTH=640 CROP=320 \
#     LR=5e-4 THREADS=1 BACKBONE=shufflenet_v2_x1_0 FROM=runs/weights_sn/pifpaf.pt references/train_bottomup.sh pifpaf
#   DATA=runs/dataD VAL=runs/dataC/val WEIGHTS=runs/weights_sn3 RUN=sn3 SEED=2 EPOCHS=3 WIDTH=640 CROP=320 \
#     LR=3e-4 THREADS=2 BACKBONE=shufflenet_v2_x1_0 FROM=runs/weights_sn2/pifpaf.pt references/train_bottomup.sh pifpaf
#   cp runs/weights_sn3/pifpaf.pt src/patriot/weights/pifpaf_shufflenet.pt
#   cat runs/weights_sn{,2,3}/pifpaf.log.jsonl > src/patriot/weights/pifpaf_shufflenet.log.jsonl
# The shipped src/patriot/weights/higherhrnet.pt: one epoch on an earlier top-down hrnet
# (git show f874195:src/patriot/weights/hrnet.pt > runs/hrnet-earlier.pt), with CornerNet's hinge
# push and the tags weighed 0.1, then its validation with the instance selection, which sets its min_score:
#   DATA=runs/dataD VAL=runs/dataC/val WEIGHTS=runs/weights_td3 RUN=td3 SEED=5 EPOCHS=1 WIDTH=960 CROP=320 \
#     LR=5e-4 TAG_WEIGHT=0.1 THREADS=1 INIT_BACKBONE=runs/hrnet-earlier.pt references/train_bottomup.sh higherhrnet
#   .venv/bin/patriot train higherhrnet --data runs/dataD/train --val runs/dataC/val --seed 5 --threads 1 \
#     --epochs 1 --max-steps 0 --batch-size 4 --input-size 960 --crop 320 --tag-weight 0.1 --val-limit 60 \
#     --init runs/weights_td3/higherhrnet.pt --out runs/train/higherhrnet-td3sel.pt --export runs/weights_td3sel/higherhrnet.pt
set -euo pipefail
# One function called on the last line: editing this file while a run uses it cannot break the
# running copy (bash reads a script as it goes).
main() {
cd "$(dirname "$0")/.."
THREADS=${THREADS:-2}
DEVICE=${DEVICE:-auto}
WIDTH=${WIDTH:-640}
EPOCHS=${EPOCHS:-40}
WEIGHTS=${WEIGHTS:-src/patriot/weights}
RUN=${RUN:+-$RUN}
MODELS=${*:-pifpaf higherhrnet}
DATA=${DATA:-runs/data}
COMMON=(--data "$DATA/train" --val "${VAL:-$DATA/val}" --seed "${SEED:-0}" --device "$DEVICE" --threads "$THREADS"
  --crop "${CROP:-0}" --resume)
mkdir -p runs/train "$WEIGHTS"
for model in $MODELS; do
  case $model in
    pifpaf) args=(--epochs "$EPOCHS" --batch-size 8 --lr "${LR:-1e-3}" --input-size "$WIDTH" --val-limit 60
      --confidence-loss "${CONFIDENCE_LOSS:-balanced}" ${BACKBONE:+--backbone "$BACKBONE"}) ;;
    higherhrnet) args=(--epochs "$EPOCHS" --batch-size 4 --lr "${LR:-1e-3}" --input-size "$WIDTH" --val-limit 60
      --heatmap-loss "${HEATMAP_LOSS:-balanced}" --tag-weight "${TAG_WEIGHT:-1e-3}") ;;
    *) echo "unknown model $model" >&2; exit 2 ;;
  esac
  init=()
  if [ -n "${FROM:-}" ]; then
    start="runs/train/$model$RUN-from.pt"
    [ -f "$start" ] || cp "$FROM" "$start"  # FROM may be overwritten by this run's export
    init=(--init "$start")
  fi
  if [ -n "${INIT_BACKBONE:-}" ]; then
    init+=(--init-backbone "$INIT_BACKBONE")
  fi
  .venv/bin/patriot train "$model" "${COMMON[@]}" "${args[@]}" "${init[@]}" --out "runs/train/$model$RUN.pt" \
    --export "$WEIGHTS/$model.pt"
  cp "runs/train/$model$RUN.pt.log.jsonl" "$WEIGHTS/$model.log.jsonl"
done
}
main "$@"; exit
