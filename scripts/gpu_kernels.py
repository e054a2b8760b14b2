"""Compile sdax's and MuJoCo Warp's kernels for sm_90 (H100/H200) here, so a fresh GPU machine skips the compile.

    WARP_CACHE_PATH=/tmp/sdax-sm90 python scripts/gpu_kernels.py OUT.tar.xz

Runs a few CPU control steps of the leap course, which defines (and loads on CPU) every module a
training run uses, then compiles each loaded module ahead of time to an sm_90 CUBIN in the kernel
cache, and packs the CUBINs with their .meta files. On the GPU machine: unpack into a folder, point
WARP_CACHE_PATH at it (Warp reads WARP_CACHE_PATH/VERSION/). Warp loads a CUBIN whose module hash
matches and compiles any other module itself, so a miss costs only time. sdax asks Warp for CUBIN
output (sdax/env.py), the format packed here.

A launch with an explicit block_dim (MuJoCo Warp's tiled solver and broadphase kernels) runs with
block_dim 1 on CPU, but with the requested one on a GPU, and the module's hash (its cache folder) depends
on it; so those modules are compiled once more with the block_dim their launches asked for.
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


def recording(launch, block_dims: dict):
    """`launch` (wp.launch or wp.launch_tiled), noting into block_dims each module launched with a block_dim."""

    def launch_and_record(kernel, *args, **kwargs):
        if kwargs.get("block_dim"):
            block_dims.setdefault(kernel.module, set()).add(kwargs["block_dim"])
        return launch(kernel, *args, **kwargs)

    return launch_and_record


def main(out: str) -> None:
    block_dims: dict = {}
    wp.launch, wp.launch_tiled = recording(wp.launch, block_dims), recording(wp.launch_tiled, block_dims)
    env = make_env("leap", num_envs=4, device="cpu")
    for _ in range(3):
        env.step(torch.zeros(env.num_envs, env.num_actions))
    cache = Path(wp.config.kernel_cache_dir)
    start, files = time.perf_counter(), []
    modules = [m for m in context.user_modules.values() if m.execs]
    variants = [(m, None) for m in modules] + [(m, dim) for m, dims in block_dims.items() for dim in dims]
    for module, block_dim in variants:
        default = module.options["block_dim"]
        module.options["block_dim"] = block_dim or default  # the hash a GPU launch with block_dim computes
        for path in wp.compile_aot_module(module, arch=ARCH):
            files += [Path(path), Path(path).with_name(module._get_meta_name())]
        module.options["block_dim"] = default
    with tarfile.open(out + ".tmp", "w:xz") as tar:
        for f in sorted(set(files)):  # a block_dim that does not change the hash gives the same files
            tar.add(f, arcname=str(f.relative_to(cache.parent)))  # VERSION/module/...
    Path(out + ".tmp").rename(out)
    print(f"{len(set(files)) // 2} modules compiled for sm_{ARCH} in {time.perf_counter() - start:.0f} s -> {out} "
          f"({Path(out).stat().st_size / 2**20:.1f} MiB)")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: WARP_CACHE_PATH=DIR python scripts/gpu_kernels.py OUT.tar.xz")
    main(sys.argv[1])
