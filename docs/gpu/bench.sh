#!/usr/bin/env bash
# The GPU rows of docs/BENCHMARKS.md, reproduced on one CUDA card. Run from a folder where
# `smpc2rl` is installed (docs/GPU.md); results go to $OUT (default gpu-bench-<date>/) as
# JSON lines and logs, one file per benchmark, and timeline.txt lists what ran and its exit code.
#
#   bash docs/gpu/bench.sh                           # everything (each SMPC table stops after TABLE_WALL_S)
#   STEPS="sim plan learner" bash docs/gpu/bench.sh   # a subset
#
# STEPS (default "sim plan learner tables collect"):
#   sim      physics steps/s, warp at 256-16384 worlds against classic MuJoCo on the host's cores
#   plan     the planner at K=256: fine and coarse sample worlds, CUDA graphs against --eager
#   learner  TD3 updates/s at the paper's batch, fp32/tf32/bf16, eager and as CUDA graphs
#   tables   SMPC success over 50 episodes for each preset in TABLES
#   collect  expert collection rate, spot_box_push, 64 tiles (SAMPLES samples)
# The first use of each scene compiles mujoco_warp's kernels (minutes); they are cached in
# ~/.cache/warp, so a second run of this script starts in seconds.
set -u
OUT=${OUT:-gpu-bench-$(date -u +%F)}
STEPS=${STEPS:-sim plan learner tables collect}
TABLES=${TABLES:-spot_reach_default spot_box_push_default spot_tire_upright_default spot_tire_roll_default g1_box_push_default}
SAMPLES=${SAMPLES:-100000}
TABLE_WALL_S=${TABLE_WALL_S:-600}
mkdir -p "$OUT"
log() { echo "$(date -u +%FT%TZ) $*" | tee -a "$OUT/timeline.txt"; }
run() {  # run NAME COMMAND...: the command's output in $OUT/NAME.log, its exit code in the timeline
  local name=$1; shift
  log "start $name: $*"
  "$@" >> "$OUT/$name.log" 2>&1
  log "end $name: rc=$?"
}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
log "card: $(tail -n +2 "$OUT/gpu.txt" | head -1)"

for step in $STEPS; do
  case $step in
    sim)
      run bench_sim smpc2rl bench sim --backends warp --scenes spot_box,spot_tire --worlds 256,1024,4096,16384 \
        --calls 20 --substeps 10 --out "$OUT/bench_sim.jsonl"
      run bench_sim smpc2rl bench sim --backends mujoco --scenes spot_box --worlds 1024 --calls 3 --substeps 10 \
        --out "$OUT/bench_sim.jsonl"  # the baseline: classic MuJoCo on this host's cores
      ;;
    plan)
      for variant in "" "--rollout-substeps 1" "--rollout-substeps 1 --eager"; do
        # shellcheck disable=SC2086  # the variant is several flags
        run bench_plan smpc2rl bench plan --tasks spot_box_push --backend warp --replans 20 $variant \
          --out "$OUT/bench_plan.jsonl"
      done
      ;;
    learner)
      run bench_learner smpc2rl bench learner --preset spot_box_push_default --precisions fp32,tf32,bf16 \
        --cuda-graph --updates 100 --out "$OUT/bench_learner.jsonl"
      ;;
    tables)
      for preset in $TABLES; do
        run "plan_$preset" smpc2rl plan --preset "$preset" --backend warp --episodes 50 --tiles 50 \
          --max-wall-s "$TABLE_WALL_S" --out "$OUT/plan_$preset.json"
      done
      ;;
    collect)
      rm -rf "$OUT/dataset"
      run collect smpc2rl collect --preset spot_box_push_default --dataset-samples "$SAMPLES" --tiles 64 --backend warp \
        --out "$OUT/dataset"
      run collect smpc2rl dataset-info "$OUT/dataset"
      ;;
    *) log "unknown step $step (sim, plan, learner, tables, collect)" ;;
  esac
done
log "done"
