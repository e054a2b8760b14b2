#!/usr/bin/env bash
# Keep GPU run folders from one session to the next. runs/ is git-ignored and a new session starts from a clean
# checkout, so a run that needs more than one session's GPU time lives in git as docs/runs/NAME/: its config,
# run info, metrics, evaluations and its latest checkpoint (about 9 MB), which is what `sdax train --resume` needs.
#   scripts/keep_runs.sh keep NAME...   runs/NAME -> docs/runs/NAME (replaces the kept copy; commit it)
#   scripts/keep_runs.sh restore        docs/runs/NAME -> runs/NAME for every kept run not in runs/ yet
#   scripts/keep_runs.sh light          deletes the kept checkpoints from the working tree (git keeps them;
#                                       `git checkout -- docs/runs` brings them back), because every device
#                                       call carries the working tree and the staging calls have no room for them
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
usage="usage: keep_runs.sh keep NAME... | restore | light"
action=${1:?$usage}
shift
case $action in
  keep)
    [[ $# -gt 0 ]] || { echo "error: keep needs run names (folders in runs/)" >&2; exit 2; }
    for name in "$@"; do
      run=runs/$name
      latest=$(compgen -G "$run/checkpoints/ckpt_*.pt" | sort | tail -n 1 || true)
      [[ -f $run/config.json && -n $latest ]] || {
        echo "error: $run is not a run folder with a checkpoint (config.json and checkpoints/ckpt_*.pt)" >&2; exit 1; }
      tmp=docs/runs/.$name.tmp
      rm -rf "$tmp" && mkdir -p "$tmp/checkpoints"
      for f in config.json run_info.json metrics.jsonl "$run"/eval_*.json; do
        f=${f#"$run"/}
        [[ -f $run/$f ]] && cp "$run/$f" "$tmp/"
      done
      cp "$latest" "$tmp/checkpoints/"
      rm -rf "docs/runs/$name" && mv "$tmp" "docs/runs/$name"  # never a half-written kept copy
      echo "kept $run as docs/runs/$name ($(basename "$latest"))"
    done ;;
  restore)
    for kept in docs/runs/*/; do
      [[ -d $kept ]] || continue
      name=$(basename "$kept")
      if [[ -e runs/$name ]]; then echo "runs/$name exists: not restored"; continue; fi
      compgen -G "$kept/checkpoints/ckpt_*.pt" > /dev/null || {
        echo "error: $kept has no checkpoint here (after 'light': git checkout -- docs/runs)" >&2; exit 1; }
      mkdir -p runs && cp -r "$kept" "runs/$name"
      echo "restored runs/$name"
    done ;;
  light)
    rm -f docs/runs/*/checkpoints/ckpt_*.pt
    echo "kept checkpoints deleted from the working tree (git checkout -- docs/runs brings them back)" ;;
  *) echo "error: unknown action '$action' ($usage)" >&2; exit 2 ;;
esac
