"""The bi-level diversity-weight update (Eq. 3) on a linear-Gaussian policy."""

import pytest
import torch

from sdax.config import DiversityWeightConfig
from sdax.diversity_weight import DiversityWeight, eq3_step, policy_gradient
from sdax.networks import GaussianActor
from sdax.ppo import standardize

B, OBS, ACT = 512, 3, 2


def _setup(seed=0):
    torch.manual_seed(seed)
    actor = GaussianActor(OBS, ACT, hidden=(), mean_activation="none", init_noise_std=0.7)  # mean = W s + b
    obs = torch.randn(B, OBS)
    with torch.no_grad():
        actions = actor(obs) + actor.std * torch.randn(B, ACT)
    task_adv = torch.randn(B)
    return actor, obs, actions, task_adv


def _naive_gradient(actor, obs, actions, advantages):
    """d/d theta of mean(A log pi) for mean = W s + b, std = exp(log_std), in actor.parameters() order."""
    W, b = actor.mean_net[0].weight, actor.mean_net[0].bias
    std = actor.log_std.exp()
    u = (actions - (obs @ W.T + b)) / std**2  # (B, ACT)
    grads = {
        "log_std": (advantages[:, None] * ((actions - (obs @ W.T + b)) ** 2 / std**2 - 1)).mean(0),
        "mean_net.0.weight": (advantages[:, None, None] * u[:, :, None] * obs[:, None, :]).mean(0),
        "mean_net.0.bias": (advantages[:, None] * u).mean(0),
    }
    return torch.cat([grads[name].reshape(-1).detach() for name, _ in actor.named_parameters()])


def test_policy_gradient_matches_the_analytic_gradient():
    actor, obs, actions, adv = _setup()
    expected = _naive_gradient(actor, obs, actions, adv)
    assert torch.allclose(policy_gradient(actor, obs, actions, adv), expected, atol=1e-5)


def test_eq3_step_by_hand():
    g_task, g_div = torch.tensor([1.0, 2.0]), torch.tensor([3.0, -1.0])
    new, dot, cosine = eq3_step(torch.tensor(1.0), g_task, g_div, learning_rate=0.1, beta=2.0, maximum=10.0)
    assert dot.item() == pytest.approx(1.0)
    assert new.item() == pytest.approx(1.0 + 2.0 * 0.1 * 1.0)
    assert cosine.item() == pytest.approx(1.0 / (5**0.5 * 10**0.5))


def _run(task_adv, div_adv, initial, beta=1.0, maximum=10.0, seed=0, estimator="split"):
    actor, obs, actions, _ = _setup(seed)
    weight = DiversityWeight(DiversityWeightConfig(mode="learned", beta=beta, estimator=estimator), initial,
                             maximum, actor)
    weight.snapshot(actor)
    # a small "PPO update" between theta and theta': one SGD step on the combined surrogate
    advantages = standardize(task_adv) + initial * standardize(div_adv)
    surrogate = (advantages * actor.log_prob(obs, actions)).mean()
    grads = torch.autograd.grad(surrogate, list(actor.parameters()))
    with torch.no_grad():
        for p, g in zip(actor.parameters(), grads, strict=True):
            p.add_(1e-3 * g)
    metrics = weight.update(actor, obs, actions, task_adv, div_adv, learning_rate=5e-4)
    return weight.value.item(), metrics


def _action_advantage(seed=0):
    """Advantages that favour a larger first action: a true gradient direction on the policy's mean (random
    advantages would align only through the same-sample term, which the split estimator drops)."""
    actor, obs, actions, _ = _setup(seed)
    with torch.no_grad():
        return (actions - actor(obs))[:, 0]


@pytest.mark.parametrize("estimator", ["split", "paper"])
def test_weight_rises_when_task_and_diversity_gradients_align(estimator):
    adv = _action_advantage()
    value, metrics = _run(adv, 2.0 * adv + 0.1 * torch.randn(B), initial=5.0, beta=100.0, estimator=estimator)
    assert metrics["grad_dot"].item() > 0 and metrics["grad_cosine"].item() > 0.9
    assert value > 5.0


@pytest.mark.parametrize("estimator", ["split", "paper"])
def test_weight_falls_when_they_oppose(estimator):
    adv = _action_advantage()
    value, metrics = _run(adv, -adv + 0.1 * torch.randn(B), initial=5.0, beta=100.0, estimator=estimator)
    assert metrics["grad_dot"].item() < 0 and metrics["grad_cosine"].item() < -0.9
    assert value < 5.0


def test_weight_is_clipped_to_zero_and_max():
    adv = _action_advantage()
    high, _ = _run(adv, adv, initial=9.99, beta=1e6, maximum=10.0)
    low, _ = _run(adv, -adv, initial=0.01, beta=1e6, maximum=10.0)
    assert high == pytest.approx(10.0) and low == 0.0


def test_theta_snapshot_is_used_for_the_diversity_gradient():
    actor, obs, actions, adv = _setup()
    weight = DiversityWeight(DiversityWeightConfig(mode="learned", beta=1.0, estimator="paper"), 1.0, 10.0, actor)
    weight.snapshot(actor)
    g_div_before = policy_gradient(actor, obs, actions, standardize(adv))
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(0.3)  # theta -> theta'
    metrics = weight.update(actor, obs, actions, adv, adv, learning_rate=1.0)
    g_task_after = policy_gradient(actor, obs, actions, standardize(adv))
    assert not torch.allclose(g_div_before, g_task_after)
    assert metrics["grad_dot"].item() == pytest.approx(torch.dot(g_task_after, g_div_before).item(), rel=1e-5)


def test_fixed_mode_never_moves():
    actor, obs, actions, adv = _setup()
    weight = DiversityWeight(DiversityWeightConfig(mode="fixed"), 0.1, 10.0, actor)
    weight.snapshot(actor)
    weight.update(actor, obs, actions, adv, adv, learning_rate=1.0)
    assert weight.value.item() == pytest.approx(0.1)


def _weight_dot(estimator, task_adv, div_adv, seed=0):
    actor, obs, actions, _ = _setup(seed)
    weight = DiversityWeight(DiversityWeightConfig(mode="learned", estimator=estimator), 5.0, 10.0, actor)
    weight.snapshot(actor)
    return weight.update(actor, obs, actions, task_adv, div_adv, learning_rate=5e-4)["grad_dot"].item()


def test_split_estimator_drops_the_same_sample_term():
    """Advantages that are per-sample opposite noise, independent of the actions: the true gradients are 0
    in expectation, so <g_task, g_div> is only the same-sample term; the split estimate is 0 in expectation.
    Averaged over 40 draws (a 10-parameter policy has sizeable cross-sample noise too)."""
    paper, split = [], []
    for seed in range(40):
        _, _, _, noise = _setup(seed)
        paper.append(_weight_dot("paper", noise, -noise, seed))
        split.append(_weight_dot("split", noise, -noise, seed))
    paper, split = sum(paper) / 40, sum(split) / 40
    assert paper < 0 and abs(split) < 0.25 * abs(paper), (paper, split)


def test_split_estimator_keeps_a_real_alignment():
    """Advantages that depend on the actions (a real gradient direction): both estimates are positive."""
    adv = _action_advantage()
    assert _weight_dot("split", adv, adv) > 0 and _weight_dot("paper", adv, adv) > 0
