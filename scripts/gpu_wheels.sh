#!/usr/bin/env bash
# Fill .gpu/ for the GPU machine: ../shared/tools/gpu-wheels with tensorboard's wheels, plus pytest (for
# `pytest -m gpu`), which travels in parts 1 and 2 with part 3's pygments (pydantic goes to part 1), because a call
# carries at most 64 MiB with the working tree and part 3 was over it on 2026-12-15, and
# sdax's kernels precompiled for sm_90 (scripts/gpu_kernels.py), which travel in part 1 to /tmp/warp-cache.
# Then two calls (.gpu/s1 and .gpu/s2, built below from the same wheels): `bash .gpu/s1/stage.sh`, then
# `bash .gpu/s2/stage.sh && export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warp-cache && bash
# scripts/gpu_check.sh $OUT`. The three parts p1 to p3 stay as they were, a fallback with three calls.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
../shared/tools/gpu-wheels tensorboard==2.22.0 tensorboard-data-server==0.7.2 grpcio==1.86.0 markdown==3.11.4 \
  werkzeug==3.1.9
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux2014_x86_64 -d .gpu/p2 pytest==9.2.0 pluggy==1.7.0 iniconfig==2.3.1 packaging==26.4
cat > .gpu/p2/stage.sh <<'STAGE'
set -e
mkdir -p /root/gpu-stage/extra
cp "$(dirname "$0")"/warp.part.* /root/gpu-stage/
cp "$(dirname "$0")"/*.whl /root/gpu-stage/extra/
echo "staged p2"
STAGE
mv .gpu/p3/pygments-*.whl .gpu/p2/
mv .gpu/p3/pydantic-2*.whl .gpu/p1/  # p2 is the fullest part (0.6 MiB under the limit on 2026-12-15)
mv .gpu/p2/pytest-*.whl .gpu/p1/     # and 0.4 MiB more room there for docs (seventh session)
sed -i 's|"\$here"/\*.whl$|"$here"/*.whl /root/gpu-stage/extra/*.whl|' .gpu/p3/stage.sh
.venv/bin/python scripts/gpu_kernels.py .gpu/p1/kernels-sm90.tar.xz
echo 'mkdir -p /tmp/warp-cache && tar xJf "$(dirname "$0")"/kernels-sm90.tar.xz -C /tmp/warp-cache' >> .gpu/p1/stage.sh
echo 'mkdir -p /root/gpu-stage/extra && cp "$(dirname "$0")"/*.whl /root/gpu-stage/extra/' >> .gpu/p1/stage.sh
# s1 and s2: the same wheels installed here into one tree for Python 3.12, without mujoco's studio app (sdax
# never imports it), xz-packed (118 MiB where the wheels take 184 MiB) and split in two, the kernels going with s2.
build=$(mktemp -d)
cat .gpu/p*/warp.part.* > "$build/$(cat .gpu/p3/WARP_WHEEL)"
python3 -m pip install -q --no-index --no-deps --no-compile --target "$build/site" --python-version 3.12 \
  --implementation cp --only-binary=:all: --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
  --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 "$build"/*.whl .gpu/p*/*.whl
rm -rf "$build/site/mujoco/studio" "$build/site/bin"
tar cf - -C "$build/site" . | xz -9e -T2 > "$build/site.tar.xz"
rm -rf .gpu/s1 .gpu/s2 && mkdir -p .gpu/s1 .gpu/s2
split -n 2 -d "$build/site.tar.xz" "$build/site.part."
mv "$build/site.part.00" .gpu/s1/ && mv "$build/site.part.01" .gpu/s2/ && cp .gpu/p1/kernels-sm90.tar.xz .gpu/s2/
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
# (s1 and s2 must; the fallback p1 to p3 grew over it on 2026-12-17, 65.4 MiB for p1, and only get a warning)
for part in p1 p2 p3 s1 s2; do
  size=$(( $(du -sb ".gpu/$part" | cut -f1) + tree ))
  echo "$part with the working tree: $((size / 1024)) KiB"
  [ "$size" -lt $((64 * 1048576)) ] && continue
  echo ".gpu/$part with the working tree is over 64 MiB" >&2
  case $part in s*) exit 1 ;; esac
done
