"""Skill-discovery modules behind one protocol: METRA, DIAYN (continuous z), RND, none.

Every module reads only the selected state dimensions obs[..., dims] (course.diversity_dims, plus
SkillConfig.extra_dims) and samples z ~ N(0, I) of width skill_dim. Rewards are raw here; the trainer
multiplies them by the course's diversity_reward_scale.
"""

from __future__ import annotations

import math
from typing import Protocol

import torch

from sdax.config import ConfigError, NetworkConfig, SkillConfig
from sdax.graphs import CapturedStep, load_optimizer
from sdax.networks import EmpiricalNormalizer, mlp, phi_network
from sdax.storage import Batch, minibatch_indices


class SkillMethod(Protocol):
    """What the trainer needs from a skill module."""

    skill_dim: int

    def sample(self, n: int) -> torch.Tensor:
        """n skills (n, skill_dim) from the prior."""

    def intrinsic_reward(self, obs: torch.Tensor, next_obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Raw diversity reward (N,) of transitions s -> s' under skills z (N, skill_dim)."""

    def update(self, batch: Batch) -> dict[str, float]:
        """Train on a flat rollout batch; returns metrics keyed without the 'skills/' prefix."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


# ----------------------------------------------------------------------------------------------------------
# METRA math (pure functions, hand-checked in tests)


def metra_reward(phi_obs: torch.Tensor, phi_next_obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """r = (phi(s') - phi(s))^T z, (N,)."""
    return ((phi_next_obs - phi_obs) * z).sum(-1)


def metra_losses(phi_obs: torch.Tensor, phi_next_obs: torch.Tensor, z: torch.Tensor,
                 metra_dual: torch.Tensor, epsilon: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(phi_loss, dual_loss, constraint) of Algorithm 1, both losses to minimize.

    phi maximizes E[(phi(s') - phi(s))^T z + metra_dual * min(eps, 1 - ||phi(s) - phi(s')||^2)];
    metra_dual minimizes E[metra_dual * min(eps, 1 - ||phi(s) - phi(s')||^2)].
    Each loss sees the other's variable as a constant. `constraint` is the mean of the min(...) term.
    """
    slack = torch.clamp(1.0 - (phi_obs - phi_next_obs).square().sum(-1), max=epsilon)
    phi_loss = -(metra_reward(phi_obs, phi_next_obs, z) + metra_dual.detach() * slack).mean()
    dual_loss = (metra_dual * slack.detach()).mean()
    return phi_loss, dual_loss, slack.mean().detach()


def _minibatches(cfg: SkillConfig, batch_size: int, device):
    for _ in range(cfg.epochs):
        yield from minibatch_indices(batch_size, cfg.minibatches, device)


def _mean_metrics(sums: dict[str, torch.Tensor], steps: int) -> dict[str, float]:
    keys = list(sums)
    return dict(zip(keys, (torch.stack([sums[k] for k in keys]) / steps).tolist(), strict=True))


class _Base:
    def __init__(self, cfg: SkillConfig, network: NetworkConfig, dims: tuple[int, ...],
                 device: torch.device | str):
        self.cfg, self.skill_dim, self.device = cfg, cfg.skill_dim, torch.device(device)
        self.dims = torch.tensor(dims, dtype=torch.long, device=self.device)

    def sample(self, n: int) -> torch.Tensor:
        return torch.randn(n, self.skill_dim, device=self.device)

    def select(self, obs: torch.Tensor) -> torch.Tensor:
        """obs[..., dims]."""
        return obs.index_select(-1, self.dims)


class Metra(_Base):
    """METRA: phi trained under ||phi(s) - phi(s')|| <= 1 by dual gradient descent on metra_dual (kappa)."""

    STATS = ("phi_loss", "metra_dual_loss", "metra_constraint", "phi_step_distance")

    def __init__(self, cfg: SkillConfig, network: NetworkConfig, dims: tuple[int, ...], device,
                 cuda_graphs: bool = False):
        super().__init__(cfg, network, dims, device)
        self.phi = phi_network(len(dims), network.phi_hidden, cfg.skill_dim, network.phi_activation)
        self.phi.to(self.device)
        # log-parameterized so that metra_dual = exp(log_metra_dual) stays >= 0
        self.log_metra_dual = torch.tensor(math.log(cfg.metra_dual_init), device=self.device,
                                           requires_grad=True)
        self.graphs = cuda_graphs and self.device.type == "cuda"
        self.optimizer = torch.optim.Adam([
            {"params": self.phi.parameters(), "lr": cfg.phi_learning_rate},
            {"params": [self.log_metra_dual], "lr": cfg.dual_learning_rate},
        ], capturable=self.graphs)
        self._step = CapturedStep(self._minibatch_step, self.graphs)

    @property
    def metra_dual(self) -> torch.Tensor:
        return self.log_metra_dual.exp()

    @torch.no_grad()
    def intrinsic_reward(self, obs, next_obs, z):
        return metra_reward(self.phi(self.select(obs)), self.phi(self.select(next_obs)), z)

    def update(self, batch: Batch) -> dict[str, float]:
        self._step.load(batch.obs, batch.next_obs, batch.skills)
        sums = torch.zeros(len(self.STATS), device=self.device)
        steps = 0
        for index in _minibatches(self.cfg, batch.obs.shape[0], self.device):
            sums += self._step(index)
            steps += 1
        metrics = dict(zip(self.STATS, (sums / steps).tolist(), strict=True))
        metrics["metra_dual"] = float(self.metra_dual.detach())
        return metrics

    def _minibatch_step(self, obs: torch.Tensor, next_obs: torch.Tensor, skills: torch.Tensor,
                        index: torch.Tensor) -> torch.Tensor:
        """One Adam step of phi and metra_dual on rows `index`; returns the STATS as one detached tensor."""
        phi_obs = self.phi(self.select(obs[index]))
        phi_next = self.phi(self.select(next_obs[index]))
        phi_loss, dual_loss, constraint = metra_losses(phi_obs, phi_next, skills[index], self.metra_dual,
                                                       self.cfg.metra_epsilon)
        self.optimizer.zero_grad(set_to_none=True)
        (phi_loss + dual_loss).backward()
        self.optimizer.step()
        with torch.no_grad():
            distance = (phi_next - phi_obs).square().sum(-1).sqrt().mean()
        return torch.stack([phi_loss, dual_loss, constraint, distance]).detach()

    def state_dict(self) -> dict:
        return {"phi": self.phi.state_dict(), "log_metra_dual": self.log_metra_dual.detach().clone(),
                "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.phi.load_state_dict(state["phi"])
        with torch.no_grad():
            self.log_metra_dual.copy_(state["log_metra_dual"])
        load_optimizer(self.optimizer, state["optimizer"], self.graphs)


class Diayn(_Base):
    """DIAYN, continuous z: Gaussian discriminator q(z | s') = N(mu(s'), diag sigma^2), r = log q - log p."""

    def __init__(self, cfg: SkillConfig, network: NetworkConfig, dims: tuple[int, ...], device):
        super().__init__(cfg, network, dims, device)
        self.discriminator = mlp(len(dims), network.phi_hidden, cfg.skill_dim, network.phi_activation)
        self.discriminator.to(self.device)
        self.log_std = torch.zeros(cfg.skill_dim, device=self.device, requires_grad=True)
        self.optimizer = torch.optim.Adam([*self.discriminator.parameters(), self.log_std],
                                          lr=cfg.phi_learning_rate)

    def log_q(self, next_obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """log q(z | s'), (N,)."""
        std = self.log_std.clamp(-5.0, 2.0).exp()
        dist = torch.distributions.Normal(self.discriminator(self.select(next_obs)), std, validate_args=False)
        return dist.log_prob(z).sum(-1)

    @staticmethod
    def log_prior(z: torch.Tensor) -> torch.Tensor:
        """log N(z; 0, I), (N,)."""
        return (-0.5 * z.square() - 0.5 * math.log(2 * math.pi)).sum(-1)

    @torch.no_grad()
    def intrinsic_reward(self, obs, next_obs, z):
        return self.log_q(next_obs, z) - self.log_prior(z)

    def update(self, batch: Batch) -> dict[str, float]:
        sums: dict[str, torch.Tensor] = {}
        steps = 0
        for index in _minibatches(self.cfg, batch.obs.shape[0], self.device):
            loss = -self.log_q(batch.next_obs[index], batch.skills[index]).mean()
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            sums["diayn_loss"] = sums.get("diayn_loss", 0.0) + loss.detach()
            steps += 1
        metrics = _mean_metrics(sums, steps)
        metrics["diayn_std"] = float(self.log_std.detach().clamp(-5.0, 2.0).exp().mean())
        return metrics

    def state_dict(self) -> dict:
        return {"discriminator": self.discriminator.state_dict(), "log_std": self.log_std.detach().clone(),
                "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.discriminator.load_state_dict(state["discriminator"])
        with torch.no_grad():
            self.log_std.copy_(state["log_std"])
        self.optimizer.load_state_dict(state["optimizer"])


class Rnd(_Base):
    """RND on s'[dims]: r = ||f(s') - f_target(s')||^2 / running std of that error; inputs standardized."""

    def __init__(self, cfg: SkillConfig, network: NetworkConfig, dims: tuple[int, ...], device):
        super().__init__(cfg, network, dims, device)
        width = cfg.rnd_embedding_dim
        self.target = mlp(len(dims), network.phi_hidden, width, network.phi_activation).to(self.device)
        self.predictor = mlp(len(dims), network.phi_hidden, width, network.phi_activation).to(self.device)
        self.target.requires_grad_(False)
        self.input_normalizer = EmpiricalNormalizer(len(dims)).to(self.device)
        self.error_normalizer = EmpiricalNormalizer(()).to(self.device)
        self.optimizer = torch.optim.Adam(self.predictor.parameters(), lr=cfg.phi_learning_rate)

    def prediction_error(self, next_obs: torch.Tensor) -> torch.Tensor:
        """||f(x) - f_target(x)||^2 on standardized x = s'[dims], (N,)."""
        x = self.input_normalizer(self.select(next_obs)).clamp(-5.0, 5.0)
        return (self.predictor(x) - self.target(x)).square().sum(-1)

    @torch.no_grad()
    def intrinsic_reward(self, obs, next_obs, z):
        # Divide by the running std only (no centering): the bonus stays >= 0.
        return self.prediction_error(next_obs) / (self.error_normalizer.var + 1e-8).sqrt()

    def update(self, batch: Batch) -> dict[str, float]:
        self.input_normalizer.update(self.select(batch.next_obs))
        with torch.no_grad():
            self.error_normalizer.update(self.prediction_error(batch.next_obs))
        sums: dict[str, torch.Tensor] = {}
        steps = 0
        for index in _minibatches(self.cfg, batch.obs.shape[0], self.device):
            loss = self.prediction_error(batch.next_obs[index]).mean()
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            sums["rnd_loss"] = sums.get("rnd_loss", 0.0) + loss.detach()
            steps += 1
        return _mean_metrics(sums, steps)

    def state_dict(self) -> dict:
        return {"target": self.target.state_dict(), "predictor": self.predictor.state_dict(),
                "input_normalizer": self.input_normalizer.state_dict(),
                "error_normalizer": self.error_normalizer.state_dict(),
                "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        for name in ("target", "predictor", "input_normalizer", "error_normalizer", "optimizer"):
            getattr(self, name).load_state_dict(state[name])


class NoSkill(_Base):
    """No diversity reward (task-only); z is still sampled so the observation layout does not change."""

    def intrinsic_reward(self, obs, next_obs, z):
        return torch.zeros(obs.shape[:-1], device=obs.device)

    def update(self, batch: Batch) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


SKILL_METHODS: dict[str, type] = {"metra": Metra, "diayn": Diayn, "rnd": Rnd, "none": NoSkill}
"""SkillConfig.method -> class taking (SkillConfig, NetworkConfig, dims, device); keys match
config.SKILL_METHOD_NAMES."""


def make_skill_method(cfg: SkillConfig, network: NetworkConfig, dims: tuple[int, ...],
                      device: torch.device | str, cuda_graphs: bool = False) -> SkillMethod:
    """Build the skill module named by cfg.method; an unknown name lists the available ones.

    `cuda_graphs` captures METRA's phi step (sdax.graphs); DIAYN's and RND's updates stay eager.
    """
    if cfg.method not in SKILL_METHODS:
        raise ConfigError(f"unknown skill method {cfg.method!r}; available: {', '.join(SKILL_METHODS)}")
    if not dims:
        raise ConfigError("the skill module needs at least one observation index (course.diversity_dims)")
    extra = {"cuda_graphs": cuda_graphs} if cfg.method == "metra" else {}
    return SKILL_METHODS[cfg.method](cfg, network, tuple(dims), device, **extra)
