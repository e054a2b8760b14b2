#!/usr/bin/env bash
# One GPU-machine call that measures what only a GPU can: throughput (sdax bench), the graph-capture test,
# and a leap training run that stops itself before the call's limit (SIGTERM saves a checkpoint), evaluated.
#   scripts/gpu_check.sh OUT_DIR [BUDGET_S]      (continue the same run later with --resume runs/gpu-leap)
set -uo pipefail
out=${1:?usage: gpu_check.sh OUT_DIR [BUDGET_S]}
budget=${2:-560}
py=${PYTHON:-python3}
run=runs/gpu-leap
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
$py -m sdax bench leap --num-envs 1024,4096,16384 --steps 100 --json > "$out/bench.json"
cat "$out/bench.json"
$py -m pytest -q -m gpu tests/test_gpu.py -p no:cacheprovider 2>&1 | tail -3
left=$((budget - SECONDS - 60))
if [ "$left" -lt 90 ]; then
  echo "no time left to train (elapsed ${SECONDS} s of ${budget} s)"
  exit 0
fi
echo "training for ${left} s (elapsed ${SECONDS} s)"
if [ -d "$run" ]; then
  timeout -s TERM "$left" $py -m sdax train --resume "$run" 2>&1 | tail -30
else
  timeout -s TERM "$left" $py -m sdax train leap --iterations 5000 --out runs --name gpu-leap \
    --set log_every=10 --set checkpoint_every=100 2>&1 | tail -30
fi
$py -m sdax eval "$run" --skills 100 --repeats 2 2>&1 | tail -12
cp "$run"/metrics.jsonl "$run"/config.json "$run"/run_info.json "$out"/ 2>/dev/null
cp "$run"/eval_*.json "$out"/ 2>/dev/null
latest=$(ls "$run"/checkpoints/ckpt_*.pt 2>/dev/null | tail -1)
[ -n "$latest" ] && cp "$latest" "$out"/
echo "done in ${SECONDS} s"
