#!/usr/bin/env bash
# Issue #15 item 3, the transfer check: GoalNet-1T, MTP and constant velocity trained only on a calibrated
# synthetic grid world, evaluated on the real nuScenes-mini evaluation rows (App. B.1).
# Usage: bash scripts/realism_transfer.sh [WORK_DIR] [REAL_NUSCENES_MINI] [SCENES] [EPOCHS]
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-/tmp/goalnet-realism-transfer}
REAL=${2:-../shared/realdata/nuscenes-mini}
SCENES=${3:-24}
EPOCHS=${4:-8}
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
mkdir -p "$WORK"
data() { python -m goalnet_data.cli "$@"; }
train() { python -c 'import sys; from goalnet_model.cli import train_main; sys.exit(train_main())' "$@"; }
evaluate() { python -c 'import sys; from goalnet_model.cli import eval_main; sys.exit(eval_main())' "$@"; }
[ -f "$WORK/raw-grid/synth_stats.json" ] || data synth --format nuscenes --city grid --seed 0 --scenes "$SCENES" \
  --out "$WORK/raw-grid" --overwrite
data build --source nuscenes --dataroot "$WORK/raw-grid" --version v1.0-trainval --out "$WORK/grid" --workers 1 \
  --no-progress
data build --source nuscenes --dataroot "$REAL" --version v1.0-mini --out "$WORK/real-mini" --workers 1 --no-progress
for model in cv goalnet mtp; do
  epochs=$EPOCHS
  [ "$model" = cv ] && epochs=1
  start=$SECONDS
  train --quiet --threads 2 --shards "$WORK/grid" --out "$WORK/run-$model" --model "$model" --epochs "$epochs" \
    --overwrite
  echo "$model: trained in $((SECONDS - start)) s"
  for split in grid real-mini; do
    evaluate --quiet --threads 2 --checkpoint "$WORK/run-$model" --shards "$WORK/$split" \
      --out "$WORK/metrics-$model-$split.json" > "$WORK/eval-$model-$split.txt"
  done
done
python - "$WORK" <<'PY'
import json, sys
work = sys.argv[1]
print("| model | synthetic held-in min_1 ADE | real nuScenes-mini min_1 ADE | real min_1 FDE | real eval rows |")
print("|---|---:|---:|---:|---:|")
for m in ("cv", "goalnet", "mtp"):
    syn = json.load(open(f"{work}/metrics-{m}-grid.json"))["metrics"]["all"]
    real = json.load(open(f"{work}/metrics-{m}-real-mini.json"))
    r = real["metrics"]["all"]
    print(f"| {real['model']} | {syn['min1_ade']:.2f} | {r['min1_ade']:.2f} | {r['min1_fde']:.2f} | {r['count']} |")
PY
