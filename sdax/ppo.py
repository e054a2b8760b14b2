"""PPO on pi(a|s,z) with a task critic and a diversity critic; A = A_task + diversity_weight * A_div.

Conventions (documented once, used everywhere):

* Timeouts: `next_values[t]` is V(s'_t) of the observation *before* any auto-reset (StepOut.final_obs).
  delta_t = r_t + gamma * (1 - terminated_t) * V(s'_t) - V(s_t), terminated = done and not timeout, so a
  timeout bootstraps on the value of its true final observation (the same as r_t += gamma * V(final_obs)),
  a termination does not; the advantage recursion stops at every done.
* Advantages: A_task and A_div are each standardized per minibatch, then combined as
  A = A_task + diversity_weight * A_div. Standardizing separately keeps the diversity weight (the paper's
  lambda) a ratio between two unit-scale signals whatever the raw reward scales are, which is what the
  authors' code does too (they standardize each over the whole rollout).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import torch
from torch import nn

from sdax.config import PPOConfig
from sdax.graphs import CapturedStep, load_optimizer
from sdax.networks import Critic, GaussianActor
from sdax.storage import Batch, minibatch_indices


def gae(rewards: torch.Tensor, values: torch.Tensor, next_values: torch.Tensor, dones: torch.Tensor,
        timeouts: torch.Tensor, gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalized advantage estimation with timeout bootstrapping; all inputs (H, N); returns (A, returns).

    next_values[t] = V(s'_t), the value of the final observation of step t (before auto-reset).
    """
    dones = dones.float()
    not_terminated = 1.0 - dones * (1.0 - timeouts.float())
    deltas = rewards + gamma * not_terminated * next_values - values
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in reversed(range(rewards.shape[0])):
        running = deltas[t] + gamma * lam * (1.0 - dones[t]) * running
        advantages[t] = running
    return advantages, advantages + values


def standardize(x: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """(x - mean) / (std + eps) over all elements."""
    return (x - x.mean()) / (x.std() + eps)


def combined_advantages(task_advantages: torch.Tensor, div_advantages: torch.Tensor,
                        diversity_weight: torch.Tensor | float) -> torch.Tensor:
    """A = std(A_task) + diversity_weight * std(A_div), each standardized on its own (module docstring)."""
    return standardize(task_advantages) + diversity_weight * standardize(div_advantages)


def clipped_surrogate_loss(log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor,
                           clip: float) -> torch.Tensor:
    """PPO's clipped surrogate, to minimize: mean(max(-A * r, -A * clip(r, 1 - clip, 1 + clip)))."""
    ratio = torch.exp(log_probs - old_log_probs)
    unclipped = -advantages * ratio
    clipped = -advantages * torch.clamp(ratio, 1.0 - clip, 1.0 + clip)
    return torch.max(unclipped, clipped).mean()


def value_loss(values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor,
               clip: float | None) -> torch.Tensor:
    """Mean squared error to the returns; with `clip`, rsl_rl's pessimistic clipped-value variant."""
    loss = (values - returns).square()
    if clip is not None:
        clipped = old_values + (values - old_values).clamp(-clip, clip)
        loss = torch.max(loss, (clipped - returns).square())
    return loss.mean()


def gaussian_kl(old_mean: torch.Tensor, old_std: torch.Tensor, mean: torch.Tensor,
                std: torch.Tensor) -> torch.Tensor:
    """KL(old || new) of diagonal Gaussians, summed over action dims, (N,)."""
    return (torch.log(std / old_std) + (old_std.square() + (old_mean - mean).square()) / (2 * std.square())
            - 0.5).sum(-1)


class PPO:
    """One optimizer (Adam) over actor + task critic + diversity critic, clipped by global gradient norm."""

    STATS = ("surrogate", "task_value", "diversity_value", "entropy", "approx_kl", "clip_fraction", "grad_norm")
    INPUTS = ("policy_obs", "actions", "log_probs", "means", "stds", "task_values", "div_values", "task_returns",
              "div_returns", "task_advantages", "div_advantages")  # the Batch fields a step reads

    def __init__(self, actor: GaussianActor, task_critic: Critic, div_critic: Critic, cfg: PPOConfig,
                 cuda_graphs: bool = False):
        self.actor, self.task_critic, self.div_critic, self.cfg = actor, task_critic, div_critic, cfg
        self.parameters = [*actor.parameters(), *task_critic.parameters(), *div_critic.parameters()]
        # a captured step bakes in the learning rate, so the adaptive schedule runs eagerly
        self.graphs = cuda_graphs and cfg.desired_kl is None and self.parameters[0].is_cuda
        self.optimizer = torch.optim.Adam(self.parameters, lr=cfg.learning_rate, capturable=self.graphs)
        self.learning_rate = cfg.learning_rate
        self._step = CapturedStep(self._minibatch_step, self.graphs)

    def update(self, batch: Batch, diversity_weight: torch.Tensor | float) -> dict[str, float]:
        """`epochs` passes of `minibatches` Adam steps over a flat rollout batch (policy_obs set)."""
        cfg = self.cfg
        device = batch.log_probs.device
        weight = torch.as_tensor(diversity_weight, dtype=torch.float32, device=device)
        self._step.load(*(getattr(batch, k) for k in self.INPUTS), weight)
        sums = torch.zeros(len(self.STATS), device=device)
        steps = 0
        for _ in range(cfg.epochs):
            for index in minibatch_indices(batch.log_probs.shape[0], cfg.minibatches, device):
                sums += self._step(index)
                steps += 1
        if cfg.min_std > 0:
            with torch.no_grad():
                self.actor.log_std.clamp_(min=math.log(cfg.min_std))
        return dict(zip(self.STATS, (sums / steps).tolist(), strict=True))  # one host sync per update

    def _minibatch_step(self, *inputs: torch.Tensor) -> torch.Tensor:
        """One Adam step on rows `index` of the INPUTS; returns the STATS as one detached tensor."""
        *fields, diversity_weight, index = inputs
        mb = SimpleNamespace(**{k: v[index] for k, v in zip(self.INPUTS, fields, strict=True)})
        cfg = self.cfg
        value_clip = cfg.clip if cfg.clipped_value_loss else None
        dist = self.actor.distribution(mb.policy_obs)
        log_probs = dist.log_prob(mb.actions).sum(-1)
        entropy = dist.entropy().sum(-1).mean()
        advantages = combined_advantages(mb.task_advantages, mb.div_advantages, diversity_weight)
        surrogate = clipped_surrogate_loss(log_probs, mb.log_probs, advantages, cfg.clip)
        task_value_loss = value_loss(self.task_critic(mb.policy_obs), mb.task_values, mb.task_returns, value_clip)
        div_value_loss = value_loss(self.div_critic(mb.policy_obs), mb.div_values, mb.div_returns, value_clip)
        loss = surrogate + cfg.value_coef * (task_value_loss + div_value_loss) - cfg.entropy_coef * entropy

        with torch.no_grad():
            kl = gaussian_kl(mb.means, mb.stds, dist.mean, dist.stddev).mean()
            clip_fraction = ((log_probs - mb.log_probs).exp().sub(1).abs() > cfg.clip).float().mean()
        if cfg.desired_kl is not None:
            self._adapt_learning_rate(kl)

        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = nn.utils.clip_grad_norm_(self.parameters, cfg.max_grad_norm)
        self.optimizer.step()
        return torch.stack([surrogate, task_value_loss, div_value_loss, entropy, kl, clip_fraction,
                            grad_norm]).detach()

    def _adapt_learning_rate(self, kl: torch.Tensor) -> None:
        """rsl_rl's adaptive schedule: shrink the step if KL > 2 * desired, grow it if KL < desired / 2."""
        kl_value = kl.item()
        if kl_value > 2.0 * self.cfg.desired_kl:
            self.learning_rate = max(1e-5, self.learning_rate / 1.5)
        elif 0.0 < kl_value < 0.5 * self.cfg.desired_kl:
            self.learning_rate = min(1e-2, self.learning_rate * 1.5)
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict(), "learning_rate": self.learning_rate}

    def load_state_dict(self, state: dict) -> None:
        load_optimizer(self.optimizer, state["optimizer"], self.graphs)
        self.learning_rate = state["learning_rate"]
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate
