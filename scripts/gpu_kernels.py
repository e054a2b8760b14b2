"""Compile sdax's and MuJoCo Warp's kernels for sm_90 (H100/H200) here, so a fresh GPU machine skips the compile.

    WARP_CACHE_PATH=/tmp/sdax-sm90 python scripts/gpu_kernels.py OUT.tar.xz

Runs a few CPU control steps of the leap course, which defines (and loads on CPU) every module a
training run uses, then compiles each loaded module ahead of time to an sm_90 CUBIN in the kernel
cache, and packs the CUBINs with their .meta files. On the GPU machine: unpack into a folder, point
WARP_CACHE_PATH at it (Warp reads WARP_CACHE_PATH/VERSION/). Warp loads a CUBIN whose module hash
matches and compiles any other module itself, so a miss costs only time. sdax asks Warp for CUBIN
output (sdax/env.py), the format packed here.
"""

from __future__ import annotations

import sys
import tarfile
import time
from pathlib import Path

import torch
import warp as wp
from warp._src import context

from sdax.env import make_env

ARCH = 90


def main(out: str) -> None:
    env = make_env("leap", num_envs=4, device="cpu")
    for _ in range(3):
        env.step(torch.zeros(env.num_envs, env.num_actions))
    cache = Path(wp.config.kernel_cache_dir)
    start, files = time.perf_counter(), []
    modules = [m for m in context.user_modules.values() if m.execs]
    for module in modules:
        for path in wp.compile_aot_module(module, arch=ARCH):
            files += [Path(path), Path(path).with_name(module._get_meta_name())]
    with tarfile.open(out + ".tmp", "w:xz") as tar:
        for f in files:
            tar.add(f, arcname=str(f.relative_to(cache.parent)))  # VERSION/module/...
    Path(out + ".tmp").rename(out)
    print(f"{len(modules)} modules compiled for sm_{ARCH} in {time.perf_counter() - start:.0f} s -> {out} "
          f"({Path(out).stat().st_size / 2**20:.1f} MiB)")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: WARP_CACHE_PATH=DIR python scripts/gpu_kernels.py OUT.tar.xz")
    main(sys.argv[1])
