#!/usr/bin/env bash
# Fill .gpu/ for the GPU machine: ../shared/tools/gpu-wheels downloads the wheels (with tensorboard's) into
# .gpu/p1 to p3, plus pytest here (for `pytest -m gpu`); sdax's kernels are precompiled for sm_90
# (scripts/gpu_kernels.py). All of it is installed here into one tree, xz-packed and split into .gpu/s1 and
# .gpu/s2, the kernels going with s2 to /tmp/warp-cache. Then two calls: `bash .gpu/s1/stage.sh`, then
# `bash .gpu/s2/stage.sh && export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warp-cache && bash
# scripts/gpu_check.sh $OUT`. (The tool's own three-call parts p1 to p3 are only the downloads here: with the
# working tree each was over a call's 64 MiB on 2026-12-17, 65.4 MiB for p1.)
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
../shared/tools/gpu-wheels tensorboard==2.22.0 tensorboard-data-server==0.7.2 grpcio==1.86.0 markdown==3.11.4 \
  werkzeug==3.1.9
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux2014_x86_64 -d .gpu/p2 pytest==9.2.0 pluggy==1.7.0 iniconfig==2.3.1 packaging==26.4
# s1 and s2: the same wheels installed here into one tree for Python 3.12, without mujoco's studio app (sdax
# never imports it), xz-packed (118 MiB where the wheels take 184 MiB) and split in two, the kernels going with s2.
build=$(mktemp -d)
.venv/bin/python scripts/gpu_kernels.py "$build/kernels-sm90.tar.xz"
cat .gpu/p*/warp.part.* > "$build/$(cat .gpu/p3/WARP_WHEEL)"
python3 -m pip install -q --no-index --no-deps --no-compile --target "$build/site" --python-version 3.12 \
  --implementation cp --only-binary=:all: --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
  --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 "$build"/*.whl .gpu/p*/*.whl
rm -rf "$build/site/mujoco/studio" "$build/site/bin"
tar cf - -C "$build/site" . | xz -9e -T2 > "$build/site.tar.xz"
rm -rf .gpu/s1 .gpu/s2 && mkdir -p .gpu/s1 .gpu/s2
# the first part takes half the kernels' size more, so that both parts are the same size with the kernels in s2
site=$(stat -c %s "$build/site.tar.xz") kernels=$(stat -c %s "$build/kernels-sm90.tar.xz")
split -b $(( (site + kernels + 1) / 2 )) -d "$build/site.tar.xz" "$build/site.part."
mv "$build/site.part.00" .gpu/s1/ && mv "$build/site.part.01" .gpu/s2/ && mv "$build/kernels-sm90.tar.xz" .gpu/s2/
rm -rf "$build"
cat > .gpu/s1/stage.sh <<'STAGE'
set -e
mkdir -p /root/gpu-stage && cp "$(dirname "$0")"/site.part.00 /root/gpu-stage/
echo "staged s1"
STAGE
cat > .gpu/s2/stage.sh <<'STAGE'
set -e
here=$(cd "$(dirname "$0")" && pwd)
test -f /root/gpu-stage/site.part.00 || {
  echo "part 1 is missing: the machine was fresh; run the s1 call again first" >&2; exit 3; }
extract='import sys, tarfile; tarfile.open(fileobj=sys.stdin.buffer, mode="r|xz").extractall(sys.argv[1], filter="tar")'
cat /root/gpu-stage/site.part.00 "$here/site.part.01" | python3 -c "$extract" /tmp/site
python3 -c "$extract" /tmp/warp-cache < "$here/kernels-sm90.tar.xz"
touch /tmp/site/.staged
echo "staged: $(ls /tmp/site | grep -c dist-info) packages in /tmp/site"
STAGE
# each part with the working tree must stay under the 64 MiB a call carries
# (files deleted from the working tree, as keep_runs.sh light does, do not travel)
tree=$( (git ls-files -z -co --exclude-standard | xargs -0 du -cb 2> /dev/null || true) | tail -1 | cut -f1)
for part in s1 s2; do
  size=$(( $(du -sb ".gpu/$part" | cut -f1) + tree ))
  echo "$part with the working tree: $((size / 1024)) KiB"
  [ "$size" -lt $((64 * 1048576)) ] || { echo ".gpu/$part with the working tree is over 64 MiB (run scripts/keep_runs.sh light first)" >&2; exit 1; }
done
