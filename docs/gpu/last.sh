#!/usr/bin/env bash
# A last short GPU slot (foreground, ~7 min): the CUDA walking tests of issue 3, the tire
# collection rate (issue 5) and TD3's GPU throughput alone on the card (issue 6).
# Needs the holosoma packs unpacked into .assets (see GPU_RUNBOOK, G1).
BUDGET_S=${BUDGET_S:-480}
source "$(dirname "$0")/common.sh"
measure_learner
timeout $((BUDGET_S * 2 / 5)) python -m pytest tests/tasks/robots -m slow -k warp -q -p no:cacheprovider > $W/walk_tests.log 2>&1
mark "walking tests rc=$?"
T0=$(date +%s)
timeout $((BUDGET_S * 3 / 10)) python -m workbench.cli collect --preset presets/spot_tire_roll_default.json --samples 100000 --tiles 64 --backend warp --shard-samples 5000 --out $W/tire/dataset > $W/collect_tire.log 2>&1
RC=$?; T1=$(date +%s); echo "{\"rc\": $RC, \"wall_s\": $((T1 - T0))}" > $W/collect_tire_time.json
mark "collect tire rc=$RC"
LEFT=$((DEADLINE - $(date +%s) - 20)); [ $LEFT -lt 60 ] && LEFT=60
python -m workbench.cli train --preset $P --no-expert --steps 20000 --backend warp --max-wall-s $LEFT --out $W/alone > $W/train_alone.log 2>&1
mark "train alone rc=$?"
touch $W/ALL_DONE
