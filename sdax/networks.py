"""Networks of the learner: Gaussian actor, task and diversity critics, observation normalizer, METRA phi."""

from __future__ import annotations

import math

import torch
from torch import nn

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh, "selu": nn.SELU, "leaky_relu": nn.LeakyReLU}


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, activation: str) -> nn.Sequential:
    """Linear layers in_dim -> *hidden -> out_dim with `activation` between them (none after the last)."""
    widths = (in_dim, *hidden)
    layers: list[nn.Module] = []
    for a, b in zip(widths[:-1], widths[1:], strict=True):
        layers += [nn.Linear(a, b), _ACTIVATIONS[activation]()]
    layers.append(nn.Linear(widths[-1], out_dim))
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    """pi(a | s, z): MLP means over the full observation (skill slice included), state-independent log-std."""

    def __init__(self, num_obs: int, num_actions: int, hidden: tuple[int, ...], activation: str = "elu",
                 mean_activation: str = "none", init_noise_std: float = 1.0):
        super().__init__()
        self.mean_net = mlp(num_obs, hidden, num_actions, activation)
        self.squash = mean_activation == "tanh"
        self.log_std = nn.Parameter(torch.full((num_actions,), math.log(init_noise_std)))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Action means (N, num_actions) of normalized observations (N, num_obs)."""
        mean = self.mean_net(obs)
        return torch.tanh(mean) if self.squash else mean

    @property
    def std(self) -> torch.Tensor:
        """Action standard deviation (num_actions,)."""
        return self.log_std.exp()

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        """Diagonal Gaussian over actions, batch shape (N, num_actions)."""
        mean = self(obs)
        return torch.distributions.Normal(mean, self.std.expand_as(mean), validate_args=False)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """log pi(a | s, z) summed over action dims, (N,)."""
        return self.distribution(obs).log_prob(actions).sum(-1)

    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample; returns actions, log_probs (N,), means and stds, the others (N, num_actions)."""
        dist = self.distribution(obs)
        # what torch.normal computes, without its host-side check that std >= 0 (a sync, which a captured
        # rollout may not have)
        actions = dist.mean + dist.stddev * torch.randn_like(dist.mean)
        return actions, dist.log_prob(actions).sum(-1), dist.mean, dist.stddev


class Critic(nn.Module):
    """State value V(s, z) -> (N,); one instance for the task return, one for the diversity return."""

    def __init__(self, num_obs: int, hidden: tuple[int, ...], activation: str = "elu"):
        super().__init__()
        self.net = mlp(num_obs, hidden, 1, activation)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)


class EmpiricalNormalizer(nn.Module):
    """Standardize by running mean and variance; `update` (training only) merges a batch, `forward` never."""

    def __init__(self, shape: int | tuple[int, ...], eps: float = 1e-2, enabled: bool = True):
        super().__init__()
        self.eps = eps
        self.enabled = enabled
        self.register_buffer("mean", torch.zeros(shape))
        self.register_buffer("var", torch.ones(shape))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        return (x - self.mean) / (self.var + self.eps).sqrt()

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the statistics of a batch x (..., *shape) (Chan et al. parallel update)."""
        if not self.enabled:
            return
        x = x.reshape(-1, *self.mean.shape)
        n = x.shape[0]
        batch_mean = x.mean(0)
        batch_var = x.var(0, unbiased=False)
        total = self.count + n
        w = (n / total).to(x.dtype)
        delta = batch_mean - self.mean
        m2 = self.var * (1 - w) + batch_var * w + delta.square() * w * (1 - w)
        self.mean += delta * w
        self.var.copy_(m2)
        self.count.copy_(total)


def phi_network(in_dim: int, hidden: tuple[int, ...], skill_dim: int,
                activation: str = "relu") -> nn.Sequential:
    """METRA's phi: selected state dims (N, in_dim) -> latent (N, skill_dim)."""
    return mlp(in_dim, hidden, skill_dim, activation)
