"""GPU-only checks (run on the GPU machine: `pytest -m gpu`)."""

import pytest
import torch

from sdax.env import make_env

pytestmark = [pytest.mark.gpu,
              pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")]


def test_captured_graph_equals_eager_launches():
    """The captured control step writes the same tensors as launching every kernel eagerly."""
    eager = make_env("leap", num_envs=256, device="cuda", seed=7, capture=False)
    graph = make_env("leap", num_envs=256, device="cuda", seed=7, capture=True)
    gen = torch.Generator(device="cuda").manual_seed(0)
    for _ in range(60):
        actions = 0.5 * torch.randn(256, 12, device="cuda", generator=gen)
        a, b = eager.step(actions), graph.step(actions)
        # torch reads what the step wrote: its stream waits for the env stream, no stale buffers
        torch.testing.assert_close(a.obs, b.obs, rtol=1e-4, atol=1e-4)
        torch.testing.assert_close(a.task_reward, b.task_reward, rtol=1e-4, atol=1e-5)
        assert torch.equal(a.done, b.done)
    assert graph._graph is not None

