#!/usr/bin/env bash
# A short slot's TD3 comparison (session 8, after a machine was taken back mid-run): one
# dataset, then the paper's plain TD3 (a) and variants (b, c: VARIANT_B, VARIANT_C, TD3
# overrides as JSON; an empty one is skipped) trained side by side on the same card and
# wall clock, each best.pt evaluated on 100 episodes. No teacher stage or report: the
# dataset's manifest holds the teacher's numbers. PRECISION (default bf16-graph, what
# pick_precision chose on H100 and H200) skips the learner bench.
source "$(dirname "$0")/common.sh"
SAMPLES=${SAMPLES:-150000}
VARIANT_B=${VARIANT_B-'{"expert_return_floor": true}'}
VARIANT_C=${VARIANT_C-'{"expert_return_floor": true, "n_step": 3, "clipped_double_q": false}'}
PRECISION=${PRECISION:-bf16-graph}
variant_preset "$P" "$(precision_overrides $PRECISION)" "${PRECISION//-/_}" > $W/preset_a.json
P=$W/preset_a.json
RUNS=a
[ -n "$VARIANT_B" ] && variant_preset "$P" "$VARIANT_B" b > $W/preset_b.json && RUNS="$RUNS b"
[ -n "$VARIANT_C" ] && variant_preset "$P" "$VARIANT_C" c > $W/preset_c.json && RUNS="$RUNS c"
# A previous slot's run a goes on from its checkpoint; the dataset is collected again
# (same preset and seed).
unpack_resume $W a
# TABLES: SMPC success tables first (a new cost's table is short and worth more than the
# last minutes of training), in at most TABLES_S seconds (default 300)
[ -n "${TABLES:-}" ] && TABLES_DEADLINE=$(($(date +%s) + ${TABLES_S:-300})) plan_tables $TABLES
T0=$(date +%s)
python -m workbench.cli collect --preset $P --samples $SAMPLES --tiles 64 --backend warp --out $W/dataset > $W/collect.log 2>&1
RC=$?; T1=$(date +%s)
echo "{\"rc\": $RC, \"wall_s\": $((T1 - T0)), \"samples\": $SAMPLES}" > $W/collect_time.json
mark "collect rc=$RC"
WALL=$((DEADLINE - $(date +%s) - ${RESERVE_S:-100})); echo $WALL > $W/train_wall_s
for run in $RUNS; do
  (
    python -m workbench.cli train --preset $W/preset_$run.json --dataset $W/dataset --steps 100000 \
      --backend warp --max-wall-s $WALL --out $W/$run > $W/$run.log 2>&1
    mark "train $run rc=$?"
    # TILED_BENCH=1: the planner at collection scale, beside run a's evaluation
    [ "${TILED_BENCH:-0}" = 1 ] && [ $run = a ] && measure_tiled_planning &
    python -m workbench.cli eval --checkpoint $W/$run/best.pt --episodes 100 --backend warp --episodes-out $W/${run}_episodes.jsonl > $W/${run}_eval.json 2>> $W/$run.log
    mark "eval $run rc=$?"
    wait
  ) &
done
wait
# BENCH=1: then the CUDA test of the captured plant and the planning bench, fine and
# coarse sample worlds (about two minutes)
if [ "${BENCH:-0}" = 1 ]; then
  check_captured_plant
  measure_coarse_planning
fi
mark "all done"
touch $W/ALL_DONE
