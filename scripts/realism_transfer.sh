#!/usr/bin/env bash
# Issue #15 item 3, the transfer check: GoalNet-1T and MTP trained only on a calibrated synthetic grid world,
# evaluated with constant velocity on the real nuScenes-mini evaluation rows (App. B.1); writes the table of
# scripts/transfer_table.py (seed spread, paired bootstrap intervals against constant velocity) to
# WORK/transfer-table.md.
# Usage: bash scripts/realism_transfer.sh [WORK_DIR] [REAL_NUSCENES_MINI] [SCENES] [EPOCHS] [SEEDS] [ACC_NOISE]
#   SEEDS: training seeds, space separated (default "0 1"); ACC_NOISE: --acceleration-noise in m/s^2 (default 2,
#   the along-track spread of the synthetic training accelerations; 0 trains without the augmentation).
# Training uses the experiment's settings (pipelines/experiment_cities.toml: batch 32, lr 3e-3, 15 epochs),
# one torch thread per job, GoalNet and MTP of a seed trained side by side (2 jobs).
# GENERATOR_REPO: where `goalnet-data synth` runs (default: this checkout; e.g. another worktree's generator).
# PIPELINE: pipeline name or TOML file passed as --pipeline to both builds (default: goalnet-paper), e.g. one with
#   [kinematics] acceleration_fit_s; BATCH_SIZE / LR override the training batch (32) and learning rate (3e-3):
#   the cheap setting of results/realism/transfer.md is EPOCHS=8, BATCH_SIZE=64, LR=2e-3.
# MTP_FLAGS: extra goalnet-train flags for the MTP runs only, e.g. the experiment's BEV augmentation
#   MTP_FLAGS="--bev-group-dropout 0.2 --bev-lane-dilation 0.5 --bev-neighbor-drop 0.2".
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-/tmp/goalnet-realism-transfer}
REAL=${2:-../shared/realdata/nuscenes-mini}
SCENES=${3:-24}
EPOCHS=${4:-15}
SEEDS=${5:-"0 1"}
ACC_NOISE=${6:-2}
GENERATOR_REPO=${GENERATOR_REPO:-$PWD}
PIPELINE=${PIPELINE:-goalnet-paper}
BATCH_SIZE=${BATCH_SIZE:-32}
LR=${LR:-3e-3}
MTP_FLAGS=${MTP_FLAGS:-}
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)  # absolute: the generator may run in another checkout
data() { python -m goalnet_data.cli "$@"; }
train() { python -c 'import sys; from goalnet_model.cli import train_main; sys.exit(train_main())' "$@"; }
if [ ! -f "$WORK/raw-grid/synth_stats.json" ]; then
  (cd "$GENERATOR_REPO" && PYTHONPATH="$PWD" python -m goalnet_data.cli synth --format nuscenes --city grid --seed 0 \
    --scenes "$SCENES" --out "$WORK/raw-grid" --overwrite)
  git -C "$GENERATOR_REPO" rev-parse HEAD > "$WORK/raw-grid/generator-commit.txt"
fi
[ -f "$WORK/grid/manifest.json" ] || data build --source nuscenes --dataroot "$WORK/raw-grid" --version v1.0-trainval \
  --out "$WORK/grid" --workers 1 --no-progress --pipeline "$PIPELINE"
[ -f "$WORK/real-mini/manifest.json" ] || data build --source nuscenes --dataroot "$REAL" --version v1.0-mini \
  --out "$WORK/real-mini" --workers 1 --no-progress --pipeline "$PIPELINE"
runs=()
for seed in $SEEDS; do
  start=$SECONDS
  pids=()
  for model in goalnet mtp; do
    extra=()
    [ "$model" = mtp ] && [ -n "$MTP_FLAGS" ] && read -r -a extra <<< "$MTP_FLAGS"
    train --quiet --threads 1 --shards "$WORK/grid" --out "$WORK/run-$model-s$seed" --model "$model" \
      --epochs "$EPOCHS" --batch-size "$BATCH_SIZE" --lr "$LR" --seed "$seed" --acceleration-noise "$ACC_NOISE" --overwrite "${extra[@]}" \
      > "$WORK/train-$model-s$seed.txt" &
    pids+=($!)
  done
  for pid in "${pids[@]}"; do wait "$pid"; done  # a failed training stops the script (set -e)
  echo "seed $seed: GoalNet-1T and MTP trained in $((SECONDS - start)) s"
  runs+=(--run "GoalNet-1T=$WORK/run-goalnet-s$seed" --run "MTP=$WORK/run-mtp-s$seed")
done
python scripts/transfer_table.py --real "$WORK/real-mini" --synthetic "$WORK/grid" "${runs[@]}" \
  | tee "$WORK/transfer-table.md"
