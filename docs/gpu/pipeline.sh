#!/usr/bin/env bash
# The whole GPU session's work, started detached (setsid) so it outlives the calls that
# poll it. Everything lands in /tmp/w; collect.sh copies the small files to $OUT.
source "$(dirname "$0")/common.sh"
measure_learner
pick_precision
# 1. warm-up and interactive speed (compiles the Spot+box kernels on first use)
python -m workbench.cli bench plan --tasks spot_box_push --backend warp --replans 20 --out $W/bench_plan.jsonl > $W/bench_plan.log 2>&1
mark "bench plan rc=$?"
CAPS="10 4"; [ $BUDGET_S -lt 1000 ] && CAPS=""
for n in $CAPS; do
  python -m workbench.cli bench plan --tasks spot_box_push --backend warp --replans 20 --rollout-iterations $n --out $W/bench_plan.jsonl >> $W/bench_plan.log 2>&1
done
mark "bench plan capped rc=$?"
# 2. expert collection alone on the GPU (throughput row); run-preset resumes this dataset
T0=$(date +%s)
python -m workbench.cli collect --preset $P --samples 150000 --tiles 64 --backend warp --out $W/box/dataset > $W/collect.log 2>&1
RC=$?; T1=$(date +%s)
echo "{\"rc\": $RC, \"wall_s\": $((T1 - T0))}" > $W/collect_time.json
mark "collect rc=$RC"
# 3. side runs that start with the training: no-expert contrast, then SMPC success tables
(
  while [ ! -f $W/box/train/run.json ] && [ ! -f $W/rp.done ]; do sleep 3; done
  WALL=$(cat $W/train_wall_s)
  python -m workbench.cli train --preset $P --no-expert --steps 20000 --backend warp --max-wall-s $WALL --out $W/noexp > $W/noexp.log 2>&1
  mark "noexp rc=$?"
) &
(
  while [ ! -f $W/box/train/run.json ] && [ ! -f $W/rp.done ]; do sleep 3; done
  for job in "spot_reach" "spot_box_push --rollout-iterations 10" "spot_tire_upright"; do
    LEFT=$((DEADLINE - $(date +%s))); [ $LEFT -lt 30 ] && break
    set -- $job; name=$1${2:+_capped}
    timeout $LEFT python -m workbench.cli plan --preset presets/$1_default.json ${@:2} --backend warp --episodes 50 --parallel 50 --out $W/plan_$name.json > $W/plan_$name.log 2>&1
    mark "plan $name rc=$?"
  done
) &
# 4. the preset run: teacher, (dataset: done), TD3 until the deadline leaves ~3 min, eval, export, sim2sim, report
NOW=$(date +%s); WALL=$((DEADLINE - NOW - 300)); [ $WALL -lt 120 ] && WALL=120
echo $WALL > $W/train_wall_s
python -m workbench.cli run-preset $P --budget gpu --backend warp --out $W/box --train-wall-s $WALL > $W/run_preset.log 2>&1
mark "run-preset rc=$?"; touch $W/rp.done
wait
du -sh ~/.cache/warp >> $W/timeline.txt 2>&1
echo "kernel cache at the end: $(ls ~/.cache/warp/*/ | grep -c '^wp_') modules" >> $W/timeline.txt
tar czf /tmp/warpcache.tgz -C ~/.cache warp 2>/dev/null; ls -la /tmp/warpcache.tgz >> $W/timeline.txt
mark "all done"
touch $W/ALL_DONE
