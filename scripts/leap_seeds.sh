#!/usr/bin/env bash
# SDAX-METRA (learned diversity weight) on leap, 3 seeds; then evaluate-skills and the report.
# Usage: scripts/leap_seeds.sh [--dry-run]   (TINY=1 for a few CPU iterations; see scripts/_lib.sh)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_lib.sh"
parse_args "$@"

for seed in 1 2 3; do
  train_run leap "metra_s$seed" --method metra --seed "$seed"
done
evaluate_runs
report leap_seeds
