# shellcheck shell=bash
# Shared by scripts/*.sh: --dry-run, TINY=1, resumable runs (one folder per run), evaluation, report.
#
# Environment:
#   SDAX=sdax        the command line to call (e.g. ".venv/bin/sdax")
#   OUT=runs         folder of the run folders (OUT/<course>/<run name>) and reports (OUT/reports/<script>/)
#   TINY=1           every run: a few CPU iterations on 4 worlds, a tiny evaluation (for tests)
#   ITERATIONS=N     PPO iterations of every run (default: the config's 10000; TINY: 2)
#   SEEDS="1 2 3"    the seeds to train (default: the script's own, given in its header)
#   DEVICE=auto      auto, cpu or cuda (TINY: cpu)
#   REPORT=FILE      the report's markdown file (default OUT/reports/<script>/results.md)

SDAX=${SDAX:-sdax}
OUT=${OUT:-runs}
TINY=${TINY:-0}
DRY_RUN=0
RUNS=()

if [[ $TINY == 1 ]]; then
  DEVICE=${DEVICE:-cpu}
  ITERATIONS=${ITERATIONS:-2}
  TRAIN_SIZE=(--num-envs 4 --set ppo.horizon=8)
  EVAL_ARGS=(--skills 2 --repeats 2 --episode-length 0.2)
else
  DEVICE=${DEVICE:-auto}
  ITERATIONS=${ITERATIONS:-}
  TRAIN_SIZE=()
  EVAL_ARGS=()  # the paper's protocol: 100 skills x 10 repeats, full episodes
fi

parse_args() {
  local arg
  for arg in "$@"; do
    case $arg in
      --dry-run) DRY_RUN=1 ;;
      -h | --help)
        echo "usage: $0 [--dry-run]   (environment: SDAX OUT TINY ITERATIONS SEEDS DEVICE REPORT; see scripts/_lib.sh)"
        exit 0 ;;
      *) echo "error: unknown argument '$arg' (allowed: --dry-run, --help)" >&2; exit 2 ;;
    esac
  done
}

# seed_list DEFAULT: the array SEED_LIST from SEEDS, or from DEFAULT when SEEDS is unset or empty.
seed_list() {
  local seed
  read -r -a SEED_LIST <<< "${SEEDS:-$1}"
  for seed in "${SEED_LIST[@]}"; do
    [[ $seed =~ ^[0-9]+$ ]] || {
      echo "error: SEEDS holds '$seed' (allowed: non-negative integers separated by spaces, e.g. SEEDS=\"1 2 3\")" >&2
      exit 2; }
  done
}

# Print a command (shell-quoted), then run it unless --dry-run.
run() {
  local line
  printf -v line '%q ' "$@"
  echo "${line% }"
  if [[ $DRY_RUN == 0 ]]; then command "$@"; fi
}

# Run the sdax CLI; SDAX may hold a command with arguments ("python -m sdax").
sdax_cli() {
  local -a cmd
  read -r -a cmd <<< "$SDAX"
  run "${cmd[@]}" "$@"
}

# train_run COURSE NAME [train options...]: train OUT/COURSE/NAME, or resume it where it stopped.
train_run() {
  local course=$1 name=$2
  shift 2
  local dir=$OUT/$course/$name
  local -a common=(--device "$DEVICE")
  if [[ -n $ITERATIONS ]]; then common+=(--iterations "$ITERATIONS"); fi
  RUNS+=("$dir")
  if [[ -d $dir ]] && compgen -G "$dir/checkpoints/ckpt_*.pt" > /dev/null; then
    sdax_cli train --resume "$dir" "${common[@]}"
    return
  fi
  if [[ -d $dir ]]; then  # stopped before its first checkpoint: keep it aside, start again
    run mv "$dir" "$dir.stale-$(date +%Y%m%d-%H%M%S)"
  fi
  sdax_cli train "$course" "${common[@]}" "${TRAIN_SIZE[@]}" --out "$OUT/$course" --name "$name" "$@"
}

# latest_checkpoint RUN: the path of the run folder's newest checkpoint (empty if it has none).
latest_checkpoint() {
  compgen -G "$1/checkpoints/ckpt_*.pt" | sort | tail -n 1 || true
}

# copy_resumable RUN DEST: what `sdax train --resume` needs of RUN (config, run info, metrics, evaluations and
# the latest checkpoint) into DEST; false if RUN has no checkpoint (the rest is copied all the same).
copy_resumable() {
  local run=$1 dest=$2 f latest
  mkdir -p "$dest"
  for f in config.json run_info.json metrics.jsonl "$run"/eval_*.json; do
    f=${f#"$run"/}
    if [[ -f $run/$f ]]; then cp "$run/$f" "$dest/"; fi
  done
  latest=$(latest_checkpoint "$run")
  [[ -n $latest ]] || return 1
  mkdir -p "$dest/checkpoints" && cp "$latest" "$dest/checkpoints/"
}

# evaluate_runs: evaluate-skills on every run of this script, unless its latest checkpoint is evaluated.
evaluate_runs() {
  local dir latest iteration
  for dir in "${RUNS[@]}"; do
    if [[ $DRY_RUN == 0 ]]; then
      latest=$(latest_checkpoint "$dir")
      iteration=${latest##*/ckpt_}
      iteration=${iteration%.pt}
      if [[ -n $latest && -f $dir/eval_$iteration.json ]]; then
        echo "# $dir: eval_$iteration.json exists, not evaluated again"
        continue
      fi
    fi
    sdax_cli evaluate-skills "$dir" --device "$DEVICE" "${EVAL_ARGS[@]}"
  done
}

# report NAME: `sdax report` on every run of this script.
report() {
  local name=$1
  sdax_cli report "${RUNS[@]}" --out "${REPORT:-$OUT/reports/$name/results.md}"
}
