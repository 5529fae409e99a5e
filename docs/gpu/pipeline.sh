#!/usr/bin/env bash
# The whole GPU session's work, started detached (setsid) so it outlives the calls that
# poll it. Everything lands in /tmp/w; collect.sh copies the small files to $OUT.
# Training gets most of the slot: the learner first (is the captured update right and fast
# on this card?), a physics probe, the dataset, then run-preset's training with a shorter
# no-expert contrast beside it, and the SMPC success tables once training has ended.
source "$(dirname "$0")/common.sh"
# 0. the captured update learns from the live buffers (CUDA test); only then may it be picked
timeout 120 python -m pytest tests/rl/test_td3.py -k buffer_holds -q -p no:cacheprovider > $W/graph_test.log 2>&1
GRAPH_RC=$?; mark "captured-update test rc=$GRAPH_RC"
measure_learner
[ $GRAPH_RC -ne 0 ] && sed -i '/"cuda_graph": true/d' $W/bench_learner.jsonl  # not picked when wrong
pick_precision
# 1. interactive planning: one graph per control step against one per span of the horizon;
#    physics per launch: one graph of 2 substeps (the planner's) against one of 10 (bench sim's)
for args in "spot_box_push" "spot_box_push --horizon-graph" "spot_tire_roll --horizon-graph"; do
  python -m workbench.cli bench plan --tasks $args --backend warp --replans 20 --out $W/bench_plan.jsonl >> $W/bench_plan.log 2>&1
done
mark "bench plan rc=$?"
for n in 2 10; do
  python -m workbench.cli bench sim --backends warp --scenes spot_box --worlds 256 --calls $((200 / n)) --substeps $n --out $W/bench_sim.jsonl >> $W/bench_sim.log 2>&1
done
mark "bench sim rc=$?"
# 2. expert collection alone on the GPU (throughput row); run-preset resumes this dataset
T0=$(date +%s)
python -m workbench.cli collect --preset $P --samples 150000 --tiles 64 --backend warp --out $W/box/dataset > $W/collect.log 2>&1
RC=$?; T1=$(date +%s)
echo "{\"rc\": $RC, \"wall_s\": $((T1 - T0))}" > $W/collect_time.json
mark "collect rc=$RC"
# 3a. the no-expert contrast beside the first third of training (compared at equal env steps)
(
  while [ ! -f $W/box/train/run.json ] && [ ! -f $W/rp.done ]; do sleep 3; done
  WALL=$(( $(cat $W/train_wall_s) / 3 ))
  python -m workbench.cli train --preset $P --no-expert --steps 20000 --backend warp --max-wall-s $WALL --out $W/noexp > $W/noexp.log 2>&1
  mark "noexp rc=$?"
) &
# 3b. SMPC success tables (issue 4) once the policy is trained: its sim-to-sim runs on the CPU
(
  while [ ! -f $W/box/eval.json ] && [ ! -f $W/rp.done ]; do sleep 3; done
  SHARE=2  # the first task gets half of what is left, the second the rest
  for task in spot_tire_upright g1_box_push; do
    LEFT=$(( (DEADLINE - $(date +%s)) / SHARE )); SHARE=1; [ $LEFT -lt 30 ] && break
    timeout $LEFT python -m workbench.cli plan --preset presets/${task}_default.json --backend warp --episodes 50 --parallel 50 --out $W/plan_$task.json > $W/plan_$task.log 2>&1
    mark "plan $task rc=$?"
  done
) &
# 4. the preset run: teacher, (dataset: done), TD3 until ~6 min before the deadline, eval, export, sim2sim, report
NOW=$(date +%s); WALL=$((DEADLINE - NOW - 360)); [ $WALL -lt 120 ] && WALL=120
echo $WALL > $W/train_wall_s
python -m workbench.cli run-preset $P --budget gpu --backend warp --out $W/box --train-wall-s $WALL > $W/run_preset.log 2>&1
mark "run-preset rc=$?"; touch $W/rp.done
wait
mark "all done"
touch $W/ALL_DONE
