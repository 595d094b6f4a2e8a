#!/usr/bin/env bash
# The recipes of the top-down weights (references/README.md).
# Each command checkpoints every 200 steps / 5 minutes and resumes exactly: rerun this script after
# an interruption and it continues where it stopped. Finished models are exported (float16, no
# training state) to $WEIGHTS (default src/patriot/weights/, where `patriot track --pipeline
# hrnet|encdec` finds them). The shipped hrnet and encdec are one run each of this recipe from
# scratch on data D, the detector two runs (the second from the first's export, FROM); below, and
# src/patriot/weights/README.md gives their validation. A detector's export then gets the input
# size of the highest aircraft box AP on $VAL (benchmarks/detector_input_size.py, its JSON in
# runs/train/).
#
# Usage: references/train_topdown.sh [detector] [hrnet] [encdec]   (default: all three)
# Environment: THREADS (torch CPU threads, default 2), DEVICE (default auto: cuda when present),
#              WEIGHTS (export directory), DATA (dataset directory with train/ and val/, default
#              runs/data; the shipped weights trained on runs/dataD), VAL (validation directory, default $DATA/val),
#              RUN (suffix of the runs/train/MODEL-RUN.pt checkpoint, default none),
#              DETECTOR_EPOCHS (default 5), HRNET_EPOCHS (default 18), ENCDEC_EPOCHS (default 15),
#              SEED (every model's seed, default 0), FROM (weights to start the one MODEL from with
#              `--init`, e.g. an earlier export; default: from scratch), LR (peak learning rate,
#              default: each model's below), WARMUP (warm-up steps, default 100), CAMERA_EFFECTS
#              (detector: the probability of each real-camera degradation, `--camera-effects`;
#              default none).
# The body is one function called on the last line, followed by `exit` on that same line, so
# editing this file while a run uses it cannot break the running copy (bash reads a script as it
# goes).
# The shipped weights (data D: `patriot synth --out runs/dataD --scenes 600 --seed 2 --scale 0.5
# --val-fraction 0.05`; validated on the validation set of `references/make_data.sh 200 runs/dataC`),
# run on the 2-core CPU on one thread each beside other work:
#   SEED=2 DATA=runs/dataD VAL=runs/dataC/val DETECTOR_EPOCHS=5 THREADS=1 references/train_topdown.sh detector
#   SEED=3 DATA=runs/dataD VAL=runs/dataC/val DETECTOR_EPOCHS=2 LR=1.5e-4 WARMUP=50 RUN=det2 \
#     FROM=src/patriot/weights/detector.pt THREADS=1 references/train_topdown.sh detector
#   SEED=2 DATA=runs/dataD VAL=runs/dataC/val HRNET_EPOCHS=10 THREADS=1 references/train_topdown.sh hrnet
#   SEED=2 DATA=runs/dataD VAL=runs/dataC/val ENCDEC_EPOCHS=11 THREADS=1 references/train_topdown.sh encdec
set -euo pipefail
main() {
cd "$(dirname "$0")/.."
SEED=${SEED:-0}
THREADS=${THREADS:-2}
DEVICE=${DEVICE:-auto}
WEIGHTS=${WEIGHTS:-src/patriot/weights}
MODELS=${*:-detector hrnet encdec}
DATA=${DATA:-runs/data}
RUN=${RUN:+-$RUN}
VAL=${VAL:-$DATA/val}
COMMON=(--data "$DATA/train" --val "$VAL" --device "$DEVICE" --threads "$THREADS" --resume
  --warmup-steps "${WARMUP:-100}")
mkdir -p runs/train "$WEIGHTS"
for model in $MODELS; do
  name=$model
  case $model in
    detector) args=(train detector --seed "$SEED" --epochs "${DETECTOR_EPOCHS:-5}" --batch-size 2 --lr "${LR:-3e-4}" --min-size 288 --max-size 512 --val-limit 80 ${CAMERA_EFFECTS:+--camera-effects "$CAMERA_EFFECTS"}) ;;
    hrnet) args=(train hrnet --seed "$SEED" --epochs "${HRNET_EPOCHS:-18}" --batch-size 16 --lr "${LR:-1e-3}" --input-size 192 --val-limit 300) ;;
    encdec) args=(train encdec --seed "$SEED" --epochs "${ENCDEC_EPOCHS:-15}" --batch-size 32 --lr "${LR:-1e-3}" --input-size 128 --val-limit 400) ;;
    *) echo "unknown model $model" >&2; exit 2 ;;
  esac
  out="runs/train/$model$RUN.pt"
  init=()
  if [ -n "${FROM:-}" ]; then
    start="runs/train/$model$RUN-from.pt"
    [ -f "$start" ] || cp "$FROM" "$start"  # FROM may be overwritten by this run's export
    init=(--init "$start")
  fi
  .venv/bin/patriot "${args[@]}" "${COMMON[@]}" "${init[@]}" --out "$out" --export "$WEIGHTS/$name.pt"
  cp "$out.log.jsonl" "$WEIGHTS/$name.log.jsonl"
  if [ "$model" = detector ]; then
    .venv/bin/python benchmarks/detector_input_size.py --checkpoint "$WEIGHTS/detector.pt" --val "$VAL" \
      --write "runs/train/detector$RUN-sized.pt" --out "runs/train/detector$RUN-input-size.json"
    mv "runs/train/detector$RUN-sized.pt" "$WEIGHTS/detector.pt"
  fi
done
}
main "$@"; exit
