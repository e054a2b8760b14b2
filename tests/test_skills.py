"""Skill modules: METRA math by hand, the shared protocol, the registry, the selected dims."""

import math

import pytest
import torch

from sdax.config import SKILL_METHOD_NAMES, ConfigError, NetworkConfig, SkillConfig
from sdax.skills import SKILL_METHODS, Diayn, make_skill_method, metra_losses, metra_reward
from sdax.storage import Batch

NET = NetworkConfig(phi_hidden=(16, 16))


def test_metra_reward_by_hand():
    phi_s, phi_next = torch.tensor([[0.0, 1.0], [1.0, 1.0]]), torch.tensor([[0.5, 2.0], [3.0, 0.0]])
    z = torch.tensor([[2.0, 1.0], [-1.0, 0.5]])
    # (0.5*2 + 1*1, -2*1 + -1*0.5)
    assert torch.allclose(metra_reward(phi_s, phi_next, z), torch.tensor([2.0, -2.5]))


def test_metra_losses_by_hand():
    phi_s, phi_next = torch.tensor([[0.0], [1.0]]), torch.tensor([[0.5], [3.0]], requires_grad=True)
    z = torch.tensor([[2.0], [-1.0]])
    dual = torch.tensor(30.0, requires_grad=True)
    phi_loss, dual_loss, constraint = metra_losses(phi_s, phi_next, z, dual, epsilon=1e-3)
    # rewards (1, -2); ||dphi||^2 (0.25, 4); min(eps, 1 - .) = (0.001, -3)
    assert phi_loss.item() == pytest.approx(-((1.0 + 30 * 0.001) + (-2.0 + 30 * -3.0)) / 2)
    assert dual_loss.item() == pytest.approx(30 * (0.001 - 3.0) / 2)
    assert constraint.item() == pytest.approx((0.001 - 3.0) / 2)
    # the dual only sees the constraint: d dual_loss / d dual = mean(min(...)) < 0, so descent raises it
    (grad_dual,) = torch.autograd.grad(dual_loss, dual, retain_graph=True)
    assert grad_dual.item() == pytest.approx((0.001 - 3.0) / 2)
    # phi_loss gradient w.r.t. phi(s') (dual is a constant there): sample 0 sits in the eps branch (no
    # constraint gradient): -z/2 = -1 ; sample 1: -(z - 30 * 2 * dphi)/2 = -(-1 - 120)/2 = 60.5
    (grad_phi,) = torch.autograd.grad(phi_loss, phi_next)
    assert torch.allclose(grad_phi, torch.tensor([[-1.0], [60.5]]))


@pytest.mark.parametrize("step", [50.0, 1e-3])
def test_metra_dual_moves_against_the_constraint_and_stays_positive(step):
    torch.manual_seed(0)
    method = make_skill_method(SkillConfig(method="metra", epochs=1, minibatches=1, dual_learning_rate=0.5),
                               NET, (0,), "cpu")
    obs = torch.zeros(64, 3)
    batch = _batch(obs, obs + torch.tensor([step, 0, 0]), torch.randn(64, 1))
    before = method.metra_dual.item()
    metrics = method.update(batch)
    # one Adam step on log(metra_dual): it rises when the constraint term is negative (violated), falls
    # when it is positive (satisfied), and exp keeps it > 0 however far it moves
    if metrics["metra_constraint"] < 0:
        assert metrics["metra_dual"] > before
    else:
        assert metrics["metra_dual"] < before
    assert metrics["metra_dual"] > 0
    if step < 1.0:  # a tiny step is inside the unit ball for this init: the eps branch, dual falls
        assert metrics["metra_constraint"] == pytest.approx(1e-3)


def _batch(obs, next_obs, skills):
    n = obs.shape[0]
    z = torch.zeros(n)
    return Batch(obs=obs, next_obs=next_obs, actions=torch.zeros(n, 2), log_probs=z, means=torch.zeros(n, 2),
                 stds=torch.ones(n, 2), task_values=z, div_values=z, task_returns=z, div_returns=z,
                 task_advantages=z, div_advantages=z, skills=skills)


def test_registry_matches_config_names_and_lists_them_on_error():
    assert tuple(SKILL_METHODS) == SKILL_METHOD_NAMES
    with pytest.raises(ConfigError, match="unknown skill method 'vic'; available: metra, diayn, rnd, none"):
        make_skill_method(SkillConfig(method="vic"), NET, (0,), "cpu")


@pytest.mark.parametrize("name", SKILL_METHOD_NAMES)
def test_protocol_and_selected_dims_only(name):
    torch.manual_seed(0)
    method = make_skill_method(SkillConfig(method=name, skill_dim=2, epochs=1, minibatches=2), NET, (1, 3),
                               "cpu")
    z = method.sample(32)
    assert z.shape == (32, 2)
    obs, next_obs = torch.randn(32, 6), torch.randn(32, 6)
    reward = method.intrinsic_reward(obs, next_obs, z)
    assert reward.shape == (32,) and torch.isfinite(reward).all()
    other = obs.clone(), next_obs.clone()
    for x in other:
        x[:, [0, 2, 4, 5]] = torch.randn(32, 4) * 10  # dims the module must not read
    assert torch.equal(method.intrinsic_reward(*other, z), reward)
    metrics = method.update(_batch(obs, next_obs, z))
    assert all(math.isfinite(v) for v in metrics.values())
    clone = make_skill_method(SkillConfig(method=name, skill_dim=2), NET, (1, 3), "cpu")
    clone.load_state_dict(method.state_dict())
    assert torch.equal(clone.intrinsic_reward(obs, next_obs, z), method.intrinsic_reward(obs, next_obs, z))
    if name == "none":
        assert torch.equal(reward, torch.zeros(32))


def test_diayn_reward_is_log_q_minus_log_prior():
    method: Diayn = make_skill_method(SkillConfig(method="diayn"), NET, (0,), "cpu")
    with torch.no_grad():
        for p in method.discriminator.parameters():
            p.zero_()
        method.discriminator[-1].bias.fill_(0.5)  # q(z|s') = N(0.5, 1)
    z = torch.tensor([[0.0], [1.0], [2.0]])
    obs = torch.zeros(3, 2)
    # log N(z; .5, 1) - log N(z; 0, 1) = -(z - .5)^2/2 + z^2/2 = z/2 - 1/8
    assert torch.allclose(method.intrinsic_reward(obs, obs, z), z[:, 0] / 2 - 0.125, atol=1e-6)


def test_diayn_and_rnd_learn_on_a_fixed_batch():
    torch.manual_seed(0)
    cfg = dict(skill_dim=1, epochs=20, minibatches=1, phi_learning_rate=1e-2)
    z = torch.randn(256, 1)
    next_obs = torch.cat([z * 0.5, torch.zeros(256, 1)], -1)  # s'[0] reveals z
    batch = _batch(torch.zeros(256, 2), next_obs, z)
    diayn = make_skill_method(SkillConfig(method="diayn", **cfg), NET, (0,), "cpu")
    before = diayn.intrinsic_reward(batch.obs, batch.next_obs, z).mean()
    diayn.update(batch)
    assert diayn.intrinsic_reward(batch.obs, batch.next_obs, z).mean() > before + 0.1
    rnd = make_skill_method(SkillConfig(method="rnd", **cfg), NET, (0,), "cpu")
    rnd.update(_batch(batch.obs, batch.next_obs, z))
    first = rnd.prediction_error(next_obs).mean()
    rnd.update(batch)
    assert rnd.prediction_error(next_obs).mean() < first
    assert (rnd.intrinsic_reward(batch.obs, next_obs, z) >= 0).all()
