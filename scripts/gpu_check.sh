#!/usr/bin/env bash
# One GPU-machine call that measures what only a GPU can: throughput (sdax bench), the GPU tests, training
# speed with eager updates, captured update steps and TF32, and leap training runs (with the fastest, side by
# side, scripts/gpu_share.sh) that stop themselves before the call's limit, evaluated.
#   scripts/gpu_check.sh OUT_DIR [BUDGET_S [NAME[=TRAIN_OPTIONS] ...]]   (default run: gpu-leap)
# Each run comes back as OUT_DIR/NAME.tar.gz (see gpu_share.sh). BENCH=0 skips the bench, TESTS=0 the GPU tests;
# SPEEDS picks the speed runs.
set -uo pipefail
out=${1:?usage: gpu_check.sh OUT_DIR [BUDGET_S [NAME[=TRAIN_OPTIONS] ...]]}
budget=${2:-560}
[[ $budget =~ ^[0-9]+$ ]] || { echo "gpu_check.sh: BUDGET_S must be whole seconds, got '$budget'" >&2; exit 2; }
shift $(( $# < 2 ? $# : 2 ))
[ $# -eq 0 ] && set -- gpu-leap
py=${PYTHON:-python3}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
modules() {  # Warp keeps one folder per module under WARP_CACHE_PATH/VERSION/
  [ -n "${WARP_CACHE_PATH:-}" ] && find "$WARP_CACHE_PATH" -mindepth 2 -maxdepth 2 -type d -printf '%f\n' | sort
}
cached() { [ -n "${WARP_CACHE_PATH:-}" ] && echo "kernel cache $WARP_CACHE_PATH: $(modules | wc -l) modules"; }
cached  # the modules scripts/gpu_kernels.py precompiled; more after the bench = compiled here
precompiled=$(modules)
if [ "${BENCH:-1}" != 0 ]; then
  $py -m sdax bench leap --num-envs 1024,4096,16384 --steps 100 --json > "$out/bench.json"
  cat "$out/bench.json"
  echo "bench done at ${SECONDS} s"; cached
fi
if [ "${TESTS:-1}" != 0 ]; then  # TESTS=0 skips the GPU tests (then every speed setting counts as tested)
  $py -m pytest -q -s -m gpu tests/test_gpu.py -p no:cacheprovider -rf > "$out/gpu_tests.log" 2>&1
  grep -E "passed|failed|Error|^E |captured vs|eager vs" "$out/gpu_tests.log" | head -30
fi
# Training speed (40 iterations each) with eager updates, captured update steps, captured steps with TF32
# matrix products, and the rollout captured too (with and without TF32); the runs train with the fastest.
speed() {  # speed NAME OPTIONS...: prints the mean env steps/s (0 if it failed)
  local name=$1; shift
  rm -rf "runs/speed-$name"
  timeout 120 $py -m sdax train leap --iterations 40 --name "speed-$name" --set log_every=20 \
    --set checkpoint_every=0 "$@" > "$out/speed-$name.log" 2>&1 &&
    $py "$(dirname "$0")/train_speed.py" "runs/speed-$name" --skip 10 --number || echo 0
}
declare -A variants=([eager]="--set cuda_graphs=false --set tf32=false" [graphs]="--set cuda_graphs=true --set tf32=false"
                      [graphs-tf32]="--set cuda_graphs=true --set tf32=true"
                      [rollout]="--set cuda_graphs=true --set rollout_graph=true --set tf32=false"
                      [rollout-tf32]="--set cuda_graphs=true --set rollout_graph=true --set tf32=true")
best=0 best_opts=""
# every variant is timed, but the runs train only with one whose GPU test passed
untested() {  # untested NAME: true if a GPU test of what NAME turns on failed
  { [ "$1" != eager ] && grep -qs "FAILED.*test_captured_updates_equal_eager" "$out/gpu_tests.log"; } ||
    { [[ $1 == rollout* ]] && grep -qs "FAILED.*test_captured_rollout_trains_like_eager" "$out/gpu_tests.log"; }
}
speeds=${SPEEDS:-eager graphs graphs-tf32}  # SPEEDS="graphs graphs-tf32" times only those
[ "$speeds" = none ] && speeds=""             # SPEEDS=none: no speed runs; the runs train with the defaults
for name in $speeds; do
  opts=${variants[$name]:?unknown SPEEDS entry $name (allowed: ${!variants[*]})}
  # shellcheck disable=SC2086
  rate=$(speed "$name" $opts)
  echo "training speed, $name ($opts): $rate env steps/s"
  if untested "$name"; then
    echo "  (its GPU test failed: not trained with)"
  elif [ "$rate" -gt "$best" ]; then
    best=$rate best_opts=$opts
  fi
  $py "$(dirname "$0")/train_speed.py" "runs/speed-$name" --skip 10  # rollout/update and each phase's device time
done
echo "fastest tested: ${best_opts:-none (the defaults)} ($best env steps/s)"
left=$((budget - SECONDS - 60))  # 60 s kept back for packing the runs
if [ "$left" -lt 90 ]; then  # a run needs about 90 s to start, train and save a checkpoint
  echo "gpu_check.sh: no time left to train: ${SECONDS} s of the ${budget} s budget used, and training needs" \
       "90 s more after a 60 s reserve (a budget of at least $((SECONDS + 150)) s)" >&2
  exit 3
fi
if grep -qs "FAILED.*test_evaluation_during_captured_training" "$out/gpu_tests.log"; then
  best_opts="$best_opts --set eval_every=0"  # its GPU test failed: train without the evaluations
  echo "evaluations during training off (their GPU test failed)"
fi
echo "training $# run(s) for ${left} s (elapsed ${SECONDS} s)"
# the runs (new or resumed) train with the fastest tested speed settings
EXTRA="$best_opts" bash "$(dirname "$0")/gpu_share.sh" "$out" "$left" "$@"
rc=$?
compiled=$(comm -13 <(echo "$precompiled") <(modules))  # each costs a compile on every fresh machine
[ -n "$compiled" ] && echo "compiled in this call, not by scripts/gpu_kernels.py:" $compiled
exit $rc
