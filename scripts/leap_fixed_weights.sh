#!/usr/bin/env bash
# SDAX-METRA on leap with a fixed diversity weight 0.01, 0.1, 1, 10 against the learned one, 1 seed each.
# The learned run is leap_seeds.sh's metra_s1 (same folder, so it is trained once).
# Usage: scripts/leap_fixed_weights.sh [--dry-run]   (TINY=1 for a few CPU iterations; see scripts/_lib.sh)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_lib.sh"
parse_args "$@"

seed=1
train_run leap "metra_s$seed" --method metra --seed "$seed"
for weight in 0.01 0.1 1 10; do
  train_run leap "metra_w${weight}_s$seed" --method metra --diversity-weight "$weight" --seed "$seed"
done
evaluate_runs
report leap_fixed_weights
