#!/usr/bin/env bash
# A short GPU slot: speed rows and throughput, no full preset run. Detached (setsid).
source "$(dirname "$0")/common.sh"
measure_learner
pick_precision
T0=$(date +%s)
timeout $((DEADLINE - T0 - 150)) python -m workbench.cli collect --preset $P --samples 60000 --tiles 64 --backend warp --shard-samples 10000 --out $W/box/dataset > $W/collect.log 2>&1
RC=$?; T1=$(date +%s); echo "{\"rc\": $RC, \"wall_s\": $((T1 - T0))}" > $W/collect_time.json
mark "collect rc=$RC"
WALL=$((DEADLINE - $(date +%s) - 40)); [ $WALL -lt 60 ] && WALL=60
python -m workbench.cli train --preset $P --dataset $W/box/dataset --steps 20000 --backend warp --max-wall-s $WALL --out $W/box/train > $W/train.log 2>&1
mark "train rc=$?"
timeout 30 python -m workbench.cli export-policy $W/box/train/checkpoint.pt --to onnx >> $W/train.log 2>&1
mark "all done"
touch $W/ALL_DONE
