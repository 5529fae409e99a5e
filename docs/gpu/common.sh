# Sourced by pipeline.sh and small.sh: the work folder, the environment, the deadline
# (BUDGET_S seconds from now) and `mark`, which logs a line with the elapsed seconds.
W=/tmp/w; mkdir -p $W
REPO=$(pwd)
export PYTHONPATH=/tmp/site:$REPO SMPC2RL_ASSET_CACHE=$REPO/.assets PYTHONUNBUFFERED=1
P=presets/spot_box_push_default.json
START=$(date +%s); DEADLINE=$((START + ${BUDGET_S:?set BUDGET_S, the seconds this run may take}))
echo "start $(date -u +%FT%TZ)" > $W/timeline.txt
mark() { echo "$(($(date +%s) - START)) s: $*" >> $W/timeline.txt; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > $W/gpu.txt 2>&1
echo "kernel cache at start: $(ls ~/.cache/warp/*/ 2>/dev/null | grep -c '^wp_') modules" >> $W/timeline.txt
