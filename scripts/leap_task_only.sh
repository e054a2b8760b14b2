#!/usr/bin/env bash
# The task-only baseline (PPO on the task reward, no skills) on leap, seeds 1 2 3 (or SEEDS); then evaluate
# and report.
# Usage: scripts/leap_task_only.sh [--dry-run]   (TINY=1 for a few CPU iterations; see scripts/_lib.sh)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_lib.sh"
parse_args "$@"

seed_list "1 2 3"
for seed in "${SEED_LIST[@]}"; do
  train_run leap "task-only_s$seed" --method task-only --seed "$seed"
done
evaluate_runs
report leap_task_only
