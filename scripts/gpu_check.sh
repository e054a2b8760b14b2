#!/usr/bin/env bash
# One GPU-machine call that measures what only a GPU can: throughput (sdax bench), the GPU tests, training
# speed with eager and with captured update steps, and leap training runs (with the faster of the two, side by
# side, scripts/gpu_share.sh) that stop themselves before the call's limit, evaluated.
#   scripts/gpu_check.sh OUT_DIR [BUDGET_S [NAME[=TRAIN_OPTIONS] ...]]   (default run: gpu-leap)
# Each run's files come back in OUT_DIR/NAME/. BENCH=0 skips the bench.
set -uo pipefail
out=${1:?usage: gpu_check.sh OUT_DIR [BUDGET_S [NAME[=TRAIN_OPTIONS] ...]]}
budget=${2:-560}
shift $(( $# < 2 ? $# : 2 ))
[ $# -eq 0 ] && set -- gpu-leap
py=${PYTHON:-python3}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
cached() { [ -n "${WARP_CACHE_PATH:-}" ] && echo "kernel cache $WARP_CACHE_PATH: $(ls "$WARP_CACHE_PATH" | wc -l) modules"; }
cached  # the modules scripts/gpu_kernels.py precompiled; more after the bench = compiled here
if [ "${BENCH:-1}" != 0 ]; then
  $py -m sdax bench leap --num-envs 1024,4096,16384 --steps 100 --json > "$out/bench.json"
  cat "$out/bench.json"
  echo "bench done at ${SECONDS} s"; cached
fi
$py -m pytest -q -m gpu tests/test_gpu.py -p no:cacheprovider 2>&1 | tail -3
# Training speed with and without captured update steps (40 iterations each); the main run takes the faster.
speed() {
  timeout 120 $py -m sdax train leap --iterations 40 --name "speed-graphs-$1" --set log_every=20 \
    --set checkpoint_every=0 --set cuda_graphs="$1" > "$out/speed-graphs-$1.log" 2>&1 &&
    $py "$(dirname "$0")/train_speed.py" "runs/speed-graphs-$1" --skip 10 --number || echo 0
}
rm -rf runs/speed-graphs-false runs/speed-graphs-true
eager=$(speed false); graphs=$(speed true)
echo "training speed, env steps/s: eager updates ${eager}, captured updates ${graphs}"
use_graphs=$([ "$graphs" -gt "$eager" ] && echo true || echo false)
left=$((budget - SECONDS - 60))
if [ "$left" -lt 90 ]; then
  echo "no time left to train (elapsed ${SECONDS} s of ${budget} s)"
  exit 0
fi
echo "training $# run(s) for ${left} s (elapsed ${SECONDS} s)"
# new runs get the faster update; resumed runs keep their own config
EXTRA="--set cuda_graphs=$use_graphs" bash "$(dirname "$0")/gpu_share.sh" "$out" "$left" "$@"
