#!/usr/bin/env bash
# A ~3-minute slot (foreground): 55 s of spot_box_push TD3 at bf16 + CUDA graph, no expert
# data, evaluating every 250 steps, and where each environment step's time went
# (explore_ms: the 1024-world Warp step, observation and resets; updates_ms: 8 updates).
export PYTHONPATH=/tmp/site:$PWD SMPC2RL_ASSET_CACHE=$PWD/.assets PYTHONUNBUFFERED=1
python - > /tmp/box_bf16_graph.json <<'PY'
import json
preset = json.load(open("presets/spot_box_push_default.json"))
preset["name"] += "_bf16_graph"
preset["training"] = {**preset["training"], "precision": "bf16", "cuda_graph": True, "eval_interval": 250}
print(json.dumps(preset, indent=2))
PY
timeout 100 python -m workbench.cli train --preset /tmp/box_bf16_graph.json --no-expert --steps 20000 --backend warp --max-wall-s 55 --out /tmp/ph > $OUT/phases.log 2>&1
cp /tmp/ph/metrics.jsonl $OUT/ 2>/dev/null
python - <<'PY'
import json
keys = ("env_steps", "explore_ms", "updates_ms", "evaluation_s", "env_steps_per_s", "gradient_steps_per_s")
for line in open("/tmp/ph/metrics.jsonl"):
    row = json.loads(line)
    print({key: round(row[key], 2) for key in keys if key in row})
PY
