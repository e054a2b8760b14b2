#!/usr/bin/env bash
# The task-only baseline (PPO on the task reward, no skills) on leap, 3 seeds; then evaluate and report.
# Usage: scripts/leap_task_only.sh [--dry-run]   (TINY=1 for a few CPU iterations; see scripts/_lib.sh)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_lib.sh"
parse_args "$@"

for seed in 1 2 3; do
  train_run leap "task-only_s$seed" --method task-only --seed "$seed"
done
evaluate_runs
report leap_task_only
