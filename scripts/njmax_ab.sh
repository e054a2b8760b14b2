#!/usr/bin/env bash
# A same-machine A/B of the leap course's constraint rows per world: njmax 204 (courses/leap.toml since the
# sixty-first session) against the 160 it had before, `sdax bench` ROUNDS times each, in the order A B A B ...
# so that a drift of the card's clock hits both alike.
#   scripts/njmax_ab.sh OUT_DIR [NUM_ENVS [STEPS [ROUNDS]]]   (defaults: 4096 worlds, 200 steps, 3 rounds)
# Writes OUT_DIR/njmax-NJMAX-ROUND.json (sdax bench --json) and prints each bench's env control steps/s, then
# the mean of each variant and their ratio. PYTHON (default python3) runs sdax, DEVICE (default auto) is bench's.
set -euo pipefail
out=${1:?usage: njmax_ab.sh OUT_DIR [NUM_ENVS [STEPS [ROUNDS]]]}
envs=${2:-4096} steps=${3:-200} rounds=${4:-3}
py=${PYTHON:-python3}
course=courses/leap.toml
grep -q '^njmax = 204' "$course" || { echo "njmax_ab.sh: $course does not set njmax = 204 any more" >&2; exit 2; }
mkdir -p "$out"
sed 's/^njmax = 204/njmax = 160/' "$course" > "$out/leap-njmax160.toml"
for round in $(seq "$rounds"); do
  for njmax in 204 160; do
    src=leap
    [ "$njmax" = 160 ] && src=$out/leap-njmax160.toml
    $py -m sdax bench "$src" --num-envs "$envs" --steps "$steps" --device "${DEVICE:-auto}" --json 2> /dev/null \
      > "$out/njmax-$njmax-$round.json"
  done
done
$py - "$out" <<'PY'
import json, statistics, sys
from pathlib import Path

rates = {}
for path in sorted(Path(sys.argv[1]).glob("njmax-*.json")):
    row = json.loads(path.read_text())[0]
    rates.setdefault(row["njmax"], []).append(row["env_control_steps_per_s"])
    print(f"{path.name}: njmax {row['njmax']}, {row['num_envs']} worlds on {row['device']}: "
          f"{row['env_control_steps_per_s']:.0f} env control steps/s, peak {row['peak_constraints_per_world']} rows")
mean = {njmax: statistics.mean(r) for njmax, r in rates.items()}
print(f"mean: njmax 204 {mean[204]:.0f}, njmax 160 {mean[160]:.0f} env control steps/s; "
      f"204 / 160 = {mean[204] / mean[160]:.3f}")
PY
