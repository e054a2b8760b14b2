#!/usr/bin/env bash
# Keep GPU run folders from one session to the next. runs/ is git-ignored and a new session starts from a clean
# checkout, so a run that needs more than one session's GPU time lives in git as docs/runs/NAME/: its config,
# run info, metrics, evaluations and its latest checkpoint (about 12 MB), which is what `sdax train --resume` needs.
#   scripts/keep_runs.sh keep NAME...   runs/NAME -> docs/runs/NAME (replaces the kept copy; commit it)
#   scripts/keep_runs.sh restore        docs/runs/NAME -> runs/NAME for every kept run not in runs/ yet
#   scripts/keep_runs.sh pack [FILE]    every kept run, as it is in docs/runs, into one xz tarball (default
#                                       .gpu/runs.tar.xz) for a fresh GPU machine: a call carries 64 MiB at most,
#                                       and the metrics compress well; there: tar -xJf FILE -C runs
#   scripts/keep_runs.sh unpack DIR     every NAME.tar.gz that a GPU call brought back (scripts/gpu_share.sh) into
#                                       runs/NAME, then keeps it as above; refuses an archive whose run is behind
#                                       runs/NAME or docs/runs/NAME here, and a working tree after light
#   scripts/keep_runs.sh light          deletes docs/ (the kept runs, results, plots and videos) from the
#                                       working tree (git keeps it; `git checkout -- docs` brings it back),
#                                       because every device call carries the working tree and the staging
#                                       calls have no room for it (four runs' metrics alone were 24 MB on
#                                       2026-12-20; without them docs/ was 3.5 MB and the s2 staging call 0.5 MiB
#                                       under its 64 MiB on 2026-12-22); refuses while docs/ has changes that
#                                       are not in git's index, which the checkout could not bring back
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_lib.sh"  # latest_checkpoint, copy_resumable
cd "$(git rev-parse --show-toplevel)"
usage="usage: keep_runs.sh keep NAME... | restore | pack [FILE] | unpack DIR | light"

after_light="(after 'light': git checkout -- docs)"
require_checkpoint() {  # a kept run folder must hold its checkpoint
  [[ -n $(latest_checkpoint "${1%/}") ]] || { echo "error: $1 has no checkpoint here $after_light" >&2; exit 1; }
}
list_kept() {  # names=(the kept runs' names); an error if there are none
  local kept
  names=()
  for kept in docs/runs/*/; do
    [[ -d $kept ]] || continue
    require_checkpoint "$kept"
    names+=("$(basename "$kept")")
  done
  [[ ${#names[@]} -gt 0 ]] || { echo "error: no kept runs in docs/runs $after_light" >&2; exit 1; }
}
keep_run() {  # keep_run NAME: runs/NAME -> docs/runs/NAME, never leaving a half-written kept copy
  local name=$1 run=runs/$1 tmp=docs/runs/.$1.tmp
  rm -rf "$tmp"
  [[ -f $run/config.json ]] && copy_resumable "$run" "$tmp" || {
    rm -rf "$tmp"
    echo "error: $run is not a run folder with a checkpoint (config.json and checkpoints/ckpt_*.pt)" >&2; exit 1; }
  rm -rf "docs/runs/$name" && mv "$tmp" "docs/runs/$name"
  echo "kept $run as docs/runs/$name ($(basename "$(latest_checkpoint "$run")"))"
}
action=${1:?$usage}
shift
case $action in
  keep)
    [[ $# -gt 0 ]] || { echo "error: keep needs run names (folders in runs/)" >&2; exit 2; }
    for name in "$@"; do keep_run "$name"; done ;;
  restore)
    list_kept
    for name in "${names[@]}"; do
      if [[ -e runs/$name ]]; then echo "runs/$name exists: not restored"; continue; fi
      mkdir -p runs && cp -r "docs/runs/$name" "runs/$name"
      echo "restored runs/$name"
    done ;;
  pack)
    out=${1:-.gpu/runs.tar.xz}
    list_kept
    mkdir -p "$(dirname "$out")"
    tar -cJf "$out.tmp" -C docs/runs "${names[@]}" && mv "$out.tmp" "$out"  # never a half-written tarball
    echo "packed ${names[*]} into $out ($(( $(stat -c %s "$out") / 1048576 )) MiB); on the machine: mkdir -p runs && tar -xJf $out -C runs" ;;
  unpack)
    dir=${1:?usage: keep_runs.sh unpack DIR (a folder of NAME.tar.gz files from a GPU call)}
    [[ -z $(git ls-files --deleted -- 'docs/runs/*/config.json') ]] || {  # light deletes whole kept runs
      echo "error: kept runs are deleted from the working tree $after_light" >&2; exit 1; }
    archives=("$dir"/*.tar.gz)
    [[ -f ${archives[0]} ]] || { echo "error: no NAME.tar.gz in $dir" >&2; exit 1; }
    for archive in "${archives[@]}"; do
      name=$(basename "$archive" .tar.gz)
      tmp=runs/.$name.unpack
      rm -rf "$tmp" && mkdir -p "$tmp" && tar -xzf "$archive" -C "$tmp"
      new=$(latest_checkpoint "$tmp/$name")
      [[ -f $tmp/$name/config.json && -n $new ]] || {
        rm -rf "$tmp"; echo "error: $archive holds no run folder $name/ with a checkpoint" >&2; exit 1; }
      for here in "runs/$name" "docs/runs/$name"; do  # never replace a run further along (one that started over)
        old=$(latest_checkpoint "$here")
        if [[ -n $old && $(basename "$old") > $(basename "$new") ]]; then
          rm -rf "$tmp"
          echo "error: $archive ends at $(basename "$new"), behind $here ($(basename "$old")): not unpacked" >&2
          exit 1
        fi
      done
      rm -rf "runs/$name" && mv "$tmp/$name" "runs/$name" && rm -rf "$tmp"
      echo "unpacked $archive into runs/$name"
      keep_run "$name"
    done ;;
  light)
    if ! git diff --quiet -- docs || [[ -n $(git ls-files --others --exclude-standard -- docs) ]]; then
      echo "error: docs/ has changes that git does not hold yet; commit or 'git add' them first" >&2; exit 1
    fi
    rm -rf docs
    echo "docs/ deleted from the working tree (git checkout -- docs brings it back)" ;;
  *) echo "error: unknown action '$action' ($usage)" >&2; exit 2 ;;
esac
