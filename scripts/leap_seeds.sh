#!/usr/bin/env bash
# SDAX-METRA (learned diversity weight) on leap, seeds 1 2 3 (or SEEDS); then evaluate-skills and the report.
# Usage: scripts/leap_seeds.sh [--dry-run]   (TINY=1 for a few CPU iterations; see scripts/_lib.sh)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_lib.sh"
parse_args "$@"

seed_list "1 2 3"
for seed in "${SEED_LIST[@]}"; do
  train_run leap "metra_s$seed" --method metra --seed "$seed"
done
evaluate_runs
report leap_seeds
