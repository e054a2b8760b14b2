"""GAE, PPO losses, advantage combination, normalizer: against numbers worked out by hand."""

import pytest
import torch

from sdax.config import PPOConfig
from sdax.networks import Critic, EmpiricalNormalizer, GaussianActor
from sdax.ppo import PPO, clipped_surrogate_loss, combined_advantages, gae, gaussian_kl, standardize, value_loss
from sdax.storage import Batch

GAMMA, LAM = 0.9, 0.5
REWARDS = torch.tensor([[1.0], [2.0], [3.0]])  # (H=3, N=1)
VALUES = torch.tensor([[0.5], [1.0], [1.5]])


def _gae(next_values, dones, timeouts):
    t = lambda x: torch.tensor(x).reshape(3, 1)  # noqa: E731
    return gae(REWARDS, VALUES, t(next_values), t(dones), t(timeouts), GAMMA, LAM)


def test_gae_without_dones():
    # deltas: 1 + .9*1 - .5 = 1.4 ; 2 + .9*1.5 - 1 = 2.35 ; 3 + .9*2 - 1.5 = 3.3 ; gamma*lam = .45
    adv, ret = _gae([1.0, 1.5, 2.0], [False] * 3, [False] * 3)
    expected = torch.tensor([[1.4 + 0.45 * (2.35 + 0.45 * 3.3)], [2.35 + 0.45 * 3.3], [3.3]])
    assert torch.allclose(adv, expected)
    assert torch.allclose(adv, torch.tensor([[3.12575], [3.835], [3.3]]))
    assert torch.allclose(ret, expected + VALUES)


def test_gae_timeout_bootstraps_on_the_final_observation():
    # step 1 times out; V(final obs) = 4.0: delta_1 = 2 + .9*4 - 1 = 4.6, and nothing flows back from step 2
    adv, _ = _gae([1.0, 4.0, 2.0], [False, True, False], [False, True, False])
    assert torch.allclose(adv, torch.tensor([[1.4 + 0.45 * 4.6], [4.6], [3.3]]))
    assert torch.allclose(adv, torch.tensor([[3.47], [4.6], [3.3]]))


def test_gae_termination_does_not_bootstrap():
    # step 1 terminates: delta_1 = 2 - 1 = 1.0 whatever V(final obs) is
    adv, _ = _gae([1.0, 4.0, 2.0], [False, True, False], [False, False, False])
    assert torch.allclose(adv, torch.tensor([[1.4 + 0.45 * 1.0], [1.0], [3.3]]))


def test_gae_batched_worlds_are_independent():
    rewards = torch.randn(5, 4)
    values, next_values = torch.randn(5, 4), torch.randn(5, 4)
    dones = torch.rand(5, 4) < 0.3
    timeouts = dones & (torch.rand(5, 4) < 0.5)
    adv, _ = gae(rewards, values, next_values, dones, timeouts, 0.99, 0.95)
    for n in range(4):
        column, _ = gae(rewards[:, n:n + 1], values[:, n:n + 1], next_values[:, n:n + 1], dones[:, n:n + 1],
                        timeouts[:, n:n + 1], 0.99, 0.95)
        assert torch.allclose(adv[:, n:n + 1], column)


def test_clipped_surrogate_by_hand():
    ratio = torch.tensor([1.5, 0.5, 1.0])
    adv = torch.tensor([1.0, 1.0, -1.0])
    old = torch.zeros(3)
    # per sample max(-A r, -A clip(r)): max(-1.5, -1.2) = -1.2 ; max(-0.5, -0.8) = -0.5 ; max(1, 1) = 1
    loss = clipped_surrogate_loss(ratio.log(), old, adv, clip=0.2)
    assert loss.item() == pytest.approx((-1.2 - 0.5 + 1.0) / 3)


def test_value_loss_by_hand():
    values, old, returns = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 0.0]), torch.tensor([2.0, -1.0])
    assert value_loss(values, old, returns, None).item() == pytest.approx((1.0 + 1.0) / 2)
    # clipped: value 1.0 -> 0.2 around old 0 -> (0.2 - 2)^2 = 3.24 > 1 ; second sample unchanged
    assert value_loss(values, old, returns, 0.2).item() == pytest.approx((3.24 + 1.0) / 2)


def test_advantages_are_standardized_separately_before_weighting():
    task = torch.tensor([1.0, 2.0, 3.0, 4.0])
    div = torch.tensor([100.0, -100.0, 300.0, 0.0])
    combined = combined_advantages(task, div, 0.5)
    assert torch.allclose(combined, standardize(task) + 0.5 * standardize(div))
    assert torch.allclose(standardize(div).std(), torch.tensor(1.0), atol=1e-6)
    assert torch.allclose(combined_advantages(task, torch.zeros(4), 3.0), standardize(task))


def test_gaussian_kl_matches_torch():
    m0, s0, m1, s1 = torch.randn(6, 3), torch.rand(6, 3) + 0.1, torch.randn(6, 3), torch.rand(6, 3) + 0.1
    reference = torch.distributions.kl_divergence(torch.distributions.Normal(m0, s0),
                                                  torch.distributions.Normal(m1, s1)).sum(-1)
    assert torch.allclose(gaussian_kl(m0, s0, m1, s1), reference, atol=1e-5)


def test_actor_log_prob_is_the_gaussian_density():
    actor = GaussianActor(4, 2, (8,), init_noise_std=0.5)
    obs, actions = torch.randn(5, 4), torch.randn(5, 2)
    mean = actor(obs)
    by_hand = (-0.5 * ((actions - mean) / 0.5) ** 2 - torch.log(torch.tensor(0.5)) - 0.9189385332).sum(-1)
    assert torch.allclose(actor.log_prob(obs, actions), by_hand, atol=1e-5)


def test_actor_act_samples_the_gaussian_it_reports():
    """act draws mean + std * noise (torch.normal's numbers, without its host sync) and reports their density."""
    torch.manual_seed(0)
    actor = GaussianActor(5, 3, (16,), mean_activation="tanh", init_noise_std=0.5)
    obs = torch.randn(1, 5).expand(20000, 5)
    actions, log_probs, means, stds = actor.act(obs)
    torch.testing.assert_close(actions.mean(0), means[0], atol=0.02, rtol=0)
    torch.testing.assert_close(actions.std(0), stds[0], atol=0.02, rtol=0)
    torch.testing.assert_close(log_probs, actor.log_prob(obs, actions))
    torch.manual_seed(1)
    again = actor.act(obs)[0]
    torch.manual_seed(1)
    torch.testing.assert_close(again, torch.normal(means, stds), atol=0, rtol=0)


def test_normalizer_running_stats_equal_the_full_batch_stats():
    data = torch.randn(1000, 3) * torch.tensor([1.0, 5.0, 0.1]) + torch.tensor([2.0, -1.0, 0.0])
    norm = EmpiricalNormalizer(3)
    for chunk in data.split(137):
        norm.update(chunk)
    assert torch.allclose(norm.mean, data.mean(0), atol=1e-5)
    assert torch.allclose(norm.var, data.var(0, unbiased=False), rtol=1e-4)
    before = norm.mean.clone()
    norm(torch.randn(10, 3) * 100)  # forward never updates
    assert torch.equal(norm.mean, before)
    restored = EmpiricalNormalizer(3)
    restored.load_state_dict(norm.state_dict())
    assert torch.equal(restored(data), norm(data))


def _tiny_batch(n: int) -> Batch:
    """A random flat batch for 4-wide observations and 2-wide actions."""
    z = torch.zeros(n)
    return Batch(obs=torch.randn(n, 4), next_obs=torch.randn(n, 4), actions=torch.randn(n, 2), log_probs=z - 3,
                 means=torch.zeros(n, 2), stds=torch.ones(n, 2), task_values=z, div_values=z,
                 task_returns=torch.randn(n), div_returns=z, task_advantages=torch.randn(n), div_advantages=z,
                 skills=torch.zeros(n, 1), policy_obs=torch.randn(n, 4))


def test_cuda_graphs_fall_back_to_eager_on_cpu_and_a_cuda_checkpoint_loads_there():
    actor, task, div = GaussianActor(4, 2, (8,)), Critic(4, (8,)), Critic(4, (8,))
    ppo = PPO(actor, task, div, PPOConfig(), cuda_graphs=True)
    assert not ppo.graphs  # CPU parameters: eager steps, plain Adam
    batch = _tiny_batch(64)
    ppo.update(batch, 1.0)
    state = ppo.state_dict()
    for group in state["optimizer"]["param_groups"]:
        group["capturable"] = True  # as saved by a run whose steps were captured on CUDA
    ppo.load_state_dict(state)
    assert all(not group["capturable"] for group in ppo.optimizer.param_groups)
    stats = ppo.update(batch, 1.0)  # capturable Adam would refuse CPU parameters
    assert set(stats) == set(PPO.STATS)


def test_update_floors_the_action_std():
    actor, task, div = GaussianActor(4, 2, (8,), init_noise_std=0.1), Critic(4, (8,)), Critic(4, (8,))
    ppo = PPO(actor, task, div, PPOConfig(min_std=0.3))
    batch = _tiny_batch(32)
    ppo.update(batch, 1.0)
    torch.testing.assert_close(actor.std, torch.full((2,), 0.3))
