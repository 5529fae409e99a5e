# Sourced by pipeline.sh and small.sh: the work folder, the environment, the deadline
# (BUDGET_S seconds from now) and `mark`, which logs a line with the elapsed seconds.
W=/tmp/w; mkdir -p $W
REPO=$(pwd)
export PYTHONPATH=/tmp/site:$REPO SMPC2RL_ASSET_CACHE=$REPO/.assets PYTHONUNBUFFERED=1
P=${PRESET:-presets/spot_box_push_default.json}
START=$(date +%s); DEADLINE=$((START + ${BUDGET_S:?set BUDGET_S, the seconds this run may take}))
echo "start $(date -u +%FT%TZ)" > $W/timeline.txt
mark() { echo "$(($(date +%s) - START)) s: $*" >> $W/timeline.txt; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > $W/gpu.txt 2>&1
echo "kernel cache at start: $(ls ~/.cache/warp/*/ 2>/dev/null | grep -c '^wp_') modules" >> $W/timeline.txt
# The learner's updates/s on this card, per precision, eager and as CUDA graphs (first in
# every slot, under a minute), after the CUDA tests that the captured update learns from the
# live buffers and the captured environment step steps like the eager one; if either
# fails, the captured variants are dropped, so cuda_graph is never picked.
measure_learner() {
  timeout 180 python -m pytest tests/rl/test_td3.py tests/tasks/test_captured_step.py -k "buffer_holds or captured_env_step" -q -p no:cacheprovider > $W/graph_test.log 2>&1
  local graph_rc=$?; mark "captured-update test rc=$graph_rc"
  python -m workbench.cli bench learner --preset $P --precisions fp32,tf32,bf16 --cuda-graph --updates 100 --out $W/bench_learner.jsonl > $W/bench_learner.log 2>&1
  mark "bench learner rc=$?"
  [ $graph_rc -ne 0 ] && sed -i '/"cuda_graph": true/d' $W/bench_learner.jsonl
}
# Interactive planning speed on this card (box and tire, paper settings).
measure_planning() {
  for task in spot_box_push spot_tire_roll; do
    python -m workbench.cli bench plan --tasks $task --backend warp --replans 20 --out $W/bench_plan.jsonl >> $W/bench_plan.log 2>&1
  done
  mark "bench plan rc=$?"
}
# The CUDA test that SMPC solves the toy task with the plant's step replayed as a graph
# (PlanningLoop.plant_step), before the planning bench relies on it.
check_captured_plant() {
  timeout 150 python -m pytest tests/workbench/test_smpc.py -k captured -q -p no:cacheprovider > $W/captured_plant_test.log 2>&1
  mark "captured-plant test rc=$?"
}
# The planner with coarser sample worlds (1 x 0.02 s physics per control step instead of
# 2 x 0.01 s) against the default, same card, same call, and the coarse one eager (no
# CUDA graphs), the baseline: the speed rows (about a minute and a half).
measure_coarse_planning() {
  for variant in "" "--rollout-substeps 1" "--rollout-substeps 1 --eager"; do
    python -m workbench.cli bench plan --tasks spot_box_push --backend warp --replans 20 \
      $variant --out $W/bench_plan_coarse.jsonl >> $W/bench_plan_coarse.log 2>&1
    mark "bench plan '$variant' rc=$?"
  done
}
# The planner at collection scale (64 tiles x 256 worlds), with and without recording the
# first N_e steps, against bare physics: how much of the collection rate's gap to the
# physics bound is the planner's and how much the collector's (about a minute).
measure_tiled_planning() {
  for variant in "--record" ""; do
    python -m workbench.cli bench plan --tasks spot_box_push --backend warp --replans 10 --tiles 64 \
      $variant --out $W/bench_plan_tiled.jsonl >> $W/bench_plan_tiled.log 2>&1
    mark "bench plan tiled '$variant' rc=$?"
  done
}
# A previous slot's training state (collect.sh's resume.tar.* pieces, carried in
# .gpu/resume), unpacked into folder $1 with its train/ folder renamed to $2 (default
# train); does nothing when none was carried.
unpack_resume() {
  ls .gpu/resume/resume.tar.* >/dev/null 2>&1 || return 0
  local run=${2:-train}
  mkdir -p $1 && cat .gpu/resume/resume.tar.* | tar xf - -C $1 --transform "s,^train/,$run/,"
  mark "resuming $1/$run at step $(python -c "import json; print(json.loads(open('$1/$run/metrics.jsonl').readlines()[-1])['env_steps'])")"
}
# SMPC success over 50 episodes for each preset named (presets/<name>.json), the time left
# (until TABLES_DEADLINE, default DEADLINE) shared out evenly. A table cut off by its share
# still writes its summary (`--max-wall-s`: finished episodes, and how many were running);
# the minute's margin is for building the worlds and capturing the graphs.
plan_tables() {
  local n=$# name left
  for name in "$@"; do
    left=$(( (${TABLES_DEADLINE:-$DEADLINE} - $(date +%s)) / n )); n=$((n - 1)); [ $left -lt 90 ] && break
    timeout $left python -m workbench.cli plan --preset presets/$name.json --backend warp --episodes 50 --parallel 50 \
      --max-wall-s $((left - 60)) --out $W/plan_$name.json > $W/plan_$name.log 2>&1
    mark "plan $name rc=$?"
  done
}
# After `bench learner`: if a variant (precision, CUDA graph or not) updates >= 1.3x faster
# than eager fp32 on this card, train in it, through a copy of the preset (P then points at
# the copy; collection and run-preset both use P, so their preset hashes agree).
pick_precision() {
  local fast
  fast=$(python - "$W/bench_learner.jsonl" <<'PY' 2>/dev/null || echo fp32
import json, sys
rows = [json.loads(line) for line in open(sys.argv[1])]
rows = [r for r in rows if "updates_per_s" in r]  # a variant that failed has an error instead
base = next(r for r in rows if r["precision"] == "fp32" and not r.get("cuda_graph"))["updates_per_s"]
best = max(rows, key=lambda r: r["updates_per_s"])
fast = best["updates_per_s"] >= 1.3 * base
print((best["precision"] + ("-graph" if best.get("cuda_graph") else "")) if fast else "fp32")
PY
)
  mark "learner variant: ${fast:-fp32}"
  [ "${fast:-fp32}" = fp32 ] && return
  variant_preset "$P" "$(precision_overrides $fast)" "${fast//-/_}" > $W/preset_$fast.json
  P=$W/preset_$fast.json
}
# A learner variant (fp32, tf32, bf16, each with -graph or not) as TD3 overrides (JSON).
precision_overrides() {
  echo "{\"precision\": \"${1%-graph}\", \"cuda_graph\": $([[ $1 == *-graph ]] && echo true || echo false)}"
}
# A copy of preset $1 with TD3 overrides $2 (JSON) merged into its training section and
# "_$3" added to its name, on stdout.
variant_preset() {
  python - "$1" "$2" "$3" <<'PY'
import json, sys
preset = json.load(open(sys.argv[1]))
preset["name"] += "_" + sys.argv[3]
preset["training"] = {**preset.get("training", {}), **json.loads(sys.argv[2])}
print(json.dumps(preset, indent=2))
PY
}
