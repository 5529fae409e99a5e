#!/usr/bin/env bash
# A short GPU slot (foreground or detached, BUDGET_S seconds, ~6 minutes or more): no
# dataset, only what a few minutes measure for certain: the learner (eager and captured,
# then 90 s of training in the fastest variant), interactive planning and the SMPC success tables still missing (issue 4). G1 needs the
# holosoma packs in .assets (GPU_RUNBOOK).
BUDGET_S=${BUDGET_S:-360}
source "$(dirname "$0")/common.sh"
measure_learner
pick_precision
measure_planning
# TD3's real throughput in the variant picked (no expert data: no dataset to collect)
timeout 150 python -m workbench.cli train --preset $P --no-expert --steps 20000 --backend warp --max-wall-s 90 --out $W/alone > $W/train_alone.log 2>&1
mark "train alone rc=$?"
plan_tables spot_tire_upright_default g1_box_push_hands
mark "all done"
touch $W/ALL_DONE
