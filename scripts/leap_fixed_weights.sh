#!/usr/bin/env bash
# SDAX-METRA on leap with a fixed diversity weight 0.01, 0.1, 1, 10 against the learned one, seed 1 (SEEDS="1 2 3"
# for more: the learned weight against a fixed one needs more than one seed of each to decide).
# The learned runs are leap_seeds.sh's metra_sN (same folders, so each is trained once).
# Usage: scripts/leap_fixed_weights.sh [--dry-run]   (TINY=1 for a few CPU iterations; see scripts/_lib.sh)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_lib.sh"
parse_args "$@"

seed_list 1
for seed in "${SEED_LIST[@]}"; do
  train_run leap "metra_s$seed" --method metra --seed "$seed"
  for weight in 0.01 0.1 1 10; do
    train_run leap "metra_w${weight}_s$seed" --method metra --diversity-weight "$weight" --seed "$seed"
  done
done
evaluate_runs
report leap_fixed_weights
