"""GPU-only checks (run on the GPU machine: `pytest -m gpu`)."""

import pytest
import torch

from sdax.config import NetworkConfig, PPOConfig, SkillConfig
from sdax.env import make_env
from sdax.networks import Critic, GaussianActor
from sdax.ppo import PPO
from sdax.skills import make_skill_method
from sdax.storage import Batch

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



def _random_batch(n: int, num_obs: int, num_actions: int) -> Batch:
    g = torch.Generator(device="cuda").manual_seed(3)

    def r(*shape):
        return torch.randn(*shape, device="cuda", generator=g)

    return Batch(obs=r(n, num_obs), next_obs=r(n, num_obs), actions=r(n, num_actions), log_probs=r(n) - 10.0,
                 means=r(n, num_actions), stds=r(n, num_actions).abs() + 0.5, task_values=r(n), div_values=r(n),
                 task_returns=r(n), div_returns=r(n), task_advantages=r(n), div_advantages=r(n), skills=r(n, 1),
                 policy_obs=r(n, num_obs))


def test_captured_updates_equal_eager_updates():
    """PPO's and METRA's captured minibatch steps train the same parameters as eager steps (3 updates)."""
    def build(graphs: bool):
        torch.manual_seed(0)
        hidden = (512, 256, 128)
        actor, task, div = (GaussianActor(65, 12, hidden).cuda(), Critic(65, hidden).cuda(),
                            Critic(65, hidden).cuda())
        ppo = PPO(actor, task, div, PPOConfig(), cuda_graphs=graphs)
        metra = make_skill_method(SkillConfig(), NetworkConfig(), (6,), "cuda", cuda_graphs=graphs)
        return ppo, metra

    batch = _random_batch(4096, 65, 12)
    results = []
    for graphs in (False, True):
        ppo, metra = build(graphs)
        assert ppo.graphs == graphs and metra.graphs == graphs
        torch.manual_seed(1)  # the same minibatch permutations
        for weight in (10.0, 5.0, 0.5):  # the weight is an input of the captured step, not a constant
            stats = ppo.update(batch, torch.tensor(weight, device="cuda"))
            metra.update(batch)
        params = torch.cat([p.detach().flatten() for p in ppo.parameters] +
                           [p.detach().flatten() for p in metra.phi.parameters()])
        results.append((params, stats))
    (eager, eager_stats), (captured, captured_stats) = results
    torch.testing.assert_close(captured, eager, rtol=1e-3, atol=1e-4)
    assert captured_stats == pytest.approx(eager_stats, rel=1e-3, abs=1e-5)
