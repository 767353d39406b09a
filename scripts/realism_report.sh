#!/usr/bin/env bash
# Issue #15 item 1: the realism report of the calibrated synthetic cities against the real corpora.
# Writes results/realism/report/ (report.md, report.json, cdf_*.png) and results/realism/synth_stats_*.json.
# Usage: bash scripts/realism_report.sh [WORK_DIR] [REALDATA_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-/tmp/goalnet-realism-report}
REALDATA=${2:-../shared/realdata}
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
data() { python -m goalnet_data.cli "$@"; }
mkdir -p "$WORK" results/realism
for city in grid organic; do
  data synth --format nuscenes --city "$city" --seed 0 --scenes 24 --out "$WORK/raw-$city" --overwrite \
    --stats-json "results/realism/synth_stats_$city.json"
  data build --source nuscenes --dataroot "$WORK/raw-$city" --version v1.0-trainval --out "$WORK/$city" \
    --workers 1 --no-progress --overwrite
done
data build --source nuscenes --dataroot "$REALDATA/nuscenes-mini" --version v1.0-mini --out "$WORK/nuscenes-mini" \
  --workers 1 --no-progress --overwrite
data build --source mcap --input "$REALDATA/mcap" --map-root "$REALDATA/nuscenes-mini/maps" --out "$WORK/mcap" \
  --workers 1 --no-progress --overwrite
data compare "nuscenes-mini=$WORK/nuscenes-mini" "mcap=$WORK/mcap" "synthetic-grid=$WORK/grid" \
  "synthetic-organic=$WORK/organic" --reference nuscenes-mini --out results/realism/report
for ds in grid organic nuscenes-mini mcap; do
  data inspect "$WORK/$ds" --json --rows 0 > "$WORK/inspect-$ds.json"
done
python - "$WORK" <<'PY'
import json, sys
work = sys.argv[1]
print("| dataset | samples | goals per actor (all rows) | zero goals | following a goal | eval rows |")
print("|---|---:|---|---:|---:|---:|")
for ds in ("grid", "organic", "nuscenes-mini", "mcap"):
    s = json.load(open(f"{work}/inspect-{ds}.json"))["statistics"]
    print(f"| {ds} | {s['samples']:,} | {s['goals_per_actor_mean']:.2f} +- {s['goals_per_actor_std']:.2f} | "
          f"{100 * s['zero_goal_share']:.1f} % | {100 * s['followed_goal_share']:.1f} % | {s['eval_eligible_samples']:,} |")
PY
