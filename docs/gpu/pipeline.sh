#!/usr/bin/env bash
# The whole GPU session's work, started detached (setsid) so it outlives the calls that
# poll it. Everything lands in /tmp/w; collect.sh copies the small files to $OUT.
# Training gets most of the slot: the learner first (are the captured update and env step
# right, and which variant is fastest on this card?), planning speed when the slot is
# long, the dataset (SAMPLES, default 250k: the size is a lever session 7's run left,
# see docs/BENCHMARKS.md), run-preset's training (resumed from a previous session's
# checkpoint when one is carried; PRESET picks the preset) with an optional TD3 variant
# beside it (VARIANT), a shorter no-expert contrast beside them when NOEXP=1 (one exists
# since session 7), and the SMPC success tables once training has ended.
source "$(dirname "$0")/common.sh"
SAMPLES=${SAMPLES:-250000}
# 1. the learner and the planner (LEARNER=0 skips the learner bench and keeps the preset's
# own precision: a preset that names it, or a slot too short for the bench)
[ "${LEARNER:-1}" = 1 ] && { measure_learner; pick_precision; }
[ $BUDGET_S -ge 1600 ] && measure_planning  # only in a long slot: training comes first
# the coarse planning bench (a minute) runs at the start, or with BENCH_LAST=1 after the
# training, beside run-preset's export and CPU sim-to-sim, so training gets the minute
[ "${COARSE:-1}" = 1 ] && [ "${BENCH_LAST:-0}" = 0 ] && measure_coarse_planning
# 2. expert collection alone on the GPU (throughput row); run-preset resumes this dataset
T0=$(date +%s)
python -m workbench.cli collect --preset $P --samples $SAMPLES --tiles 64 --backend warp --out $W/box/dataset > $W/collect.log 2>&1
RC=$?; T1=$(date +%s)
echo "{\"rc\": $RC, \"wall_s\": $((T1 - T0)), \"samples\": $SAMPLES}" > $W/collect_time.json
mark "collect rc=$RC"
# 3a. the no-expert contrast beside the first third of training (compared at equal env steps)
[ "${NOEXP:-0}" = 1 ] && (
  while [ ! -f $W/box/train/run.json ] && [ ! -f $W/rp.done ]; do sleep 3; done
  WALL=$(( $(cat $W/train_wall_s) / 3 ))
  python -m workbench.cli train --preset $P --no-expert --steps 20000 --backend warp --max-wall-s $WALL --out $W/noexp > $W/noexp.log 2>&1
  mark "noexp rc=$?"
) &
# 3b. a training variant beside run-preset's, on the same dataset and wall clock (VARIANT,
# TD3 overrides as JSON, e.g. '{"n_step": 3}'; unset or empty: none, the card to itself).
VARIANT=${VARIANT:-}
[ -n "$VARIANT" ] && (
  variant_preset "$P" "$VARIANT" variant > $W/preset_variant.json
  while [ ! -f $W/box/train/run.json ] && [ ! -f $W/rp.done ]; do sleep 3; done
  python -m workbench.cli train --preset $W/preset_variant.json --dataset $W/box/dataset --steps 100000 \
    --backend warp --max-wall-s $(cat $W/train_wall_s) --out $W/variant > $W/variant.log 2>&1
  mark "variant rc=$?"
  python -m workbench.cli eval --checkpoint $W/variant/best.pt --episodes 100 --backend warp > $W/variant_eval.json 2>> $W/variant.log
  mark "variant eval rc=$?"
) &
# 3c. SMPC success tables (issue 4) once the policy is trained: its sim-to-sim runs on the CPU
(
  while [ ! -f $W/box/eval.json ] && [ ! -f $W/rp.done ]; do sleep 3; done
  [ "${COARSE:-1}" = 1 ] && [ "${BENCH_LAST:-0}" = 1 ] && measure_coarse_planning
  [ "${TILED_BENCH:-1}" = 1 ] && measure_tiled_planning
  # the box's success with coarse sample worlds first (does the cheaper model still solve
  # it?), in a third of the time left (COARSE_TABLE=0 skips it: measured in session 9),
  # then the presets' tables in the rest
  left=$(( (DEADLINE - $(date +%s)) / 3 ))
  if [ "${COARSE_TABLE:-${COARSE:-1}}" = 1 ] && [ $left -gt 30 ]; then
    timeout $left python -m workbench.cli plan --preset presets/spot_box_push_default.json --backend warp \
      --episodes 50 --parallel 50 --rollout-substeps 1 --out $W/plan_box_coarse.json > $W/plan_box_coarse.log 2>&1
    mark "plan box coarse rc=$?"
  fi
  plan_tables ${TABLES:-spot_tire_upright_default g1_box_push_hands}
) &
# 4. the preset run: teacher, (dataset: done), TD3 until ~5 min before the deadline, eval,
# export, sim2sim, report. A previous session's training state carried in .gpu/resume
# (collect.sh's resume.tar.* pieces) is unpacked first: its teacher stage is skipped and
# its training goes on from the checkpoint (the budget's 100k steps leave room for that).
unpack_resume $W/box
# RESERVE_S (default 300) is left after the training for the eval, export and sim-to-sim
NOW=$(date +%s); WALL=$((DEADLINE - NOW - ${RESERVE_S:-300})); [ $WALL -lt 120 ] && WALL=120
echo $WALL > $W/train_wall_s
python -m workbench.cli run-preset $P --budget paper --samples $SAMPLES --backend warp --out $W/box --train-wall-s $WALL > $W/run_preset.log 2>&1
mark "run-preset rc=$?"; touch $W/rp.done
wait
mark "all done"
touch $W/ALL_DONE
