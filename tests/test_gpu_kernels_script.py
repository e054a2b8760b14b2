"""scripts/gpu_kernels.py: a launch with a block_dim is noted, and that block_dim changes the module's hash."""

import importlib.util
from pathlib import Path

import warp as wp

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("gpu_kernels", ROOT / "scripts" / "gpu_kernels.py")
gpu_kernels = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gpu_kernels)


@wp.kernel(module="unique")
def _add_one(a: wp.array(dtype=float)):
    i, _lane = wp.tid()
    a[i] += 1.0


def test_a_launch_with_a_block_dim_is_noted_and_its_block_dim_changes_the_module_hash():
    block_dims: dict = {}
    launch_tiled = gpu_kernels.recording(wp.launch_tiled, block_dims)
    a = wp.zeros(4, dtype=float, device="cpu")
    launch_tiled(_add_one, dim=4, inputs=[a], block_dim=64, device="cpu")
    wp.launch(_add_one, dim=(4, 1), inputs=[a], device="cpu")  # not through the recording: not noted
    assert a.numpy().tolist() == [2.0] * 4  # on CPU the 64 lanes ran as one
    assert block_dims == {_add_one.module: {64}}
    module = _add_one.module
    assert module.get_module_hash(64) != module.get_module_hash(1)  # so a CPU build alone misses the GPU's
