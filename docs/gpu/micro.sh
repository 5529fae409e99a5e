#!/usr/bin/env bash
# A slot of a few minutes: the learner's precisions, then `bench plan` with and without
# the rollout solver cap (answered on an H100 in session 5: it barely helps; re-run it
# on whichever card comes). Detached (setsid); BUDGET_S as in common.sh.
source "$(dirname "$0")/common.sh"
measure_learner
for n in "" 10 4; do
  LEFT=$((DEADLINE - $(date +%s))); [ $LEFT -lt 20 ] && break
  timeout $LEFT python -m workbench.cli bench plan --tasks spot_box_push --backend warp --replans 20 \
    ${n:+--rollout-iterations $n} --out $W/bench_plan.jsonl >> $W/bench_plan.log 2>&1
  mark "bench plan ${n:-uncapped} rc=$?"
done
echo "kernel cache at the end: $(ls ~/.cache/warp/*/ | grep -c '^wp_') modules" >> $W/timeline.txt
mark "all done"
touch $W/ALL_DONE
