"""Rollout storage: one preallocated (horizon, num_envs, ...) tensor per quantity, filled step by step."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class Batch:
    """Flattened (horizon * num_envs, ...) views of a rollout, or a minibatch of them."""

    obs: torch.Tensor  # (B, num_obs), raw, skill slice included
    next_obs: torch.Tensor  # (B, num_obs), s' before any auto-reset
    actions: torch.Tensor  # (B, num_actions)
    log_probs: torch.Tensor  # (B,)
    means: torch.Tensor  # (B, num_actions)
    stds: torch.Tensor  # (B, num_actions)
    task_values: torch.Tensor  # (B,)
    div_values: torch.Tensor  # (B,)
    task_returns: torch.Tensor  # (B,)
    div_returns: torch.Tensor  # (B,)
    task_advantages: torch.Tensor  # (B,)
    div_advantages: torch.Tensor  # (B,)
    skills: torch.Tensor  # (B, skill_dim)
    policy_obs: torch.Tensor | None = None  # (B, num_obs), normalized input of actor and critics

    def __getitem__(self, index: torch.Tensor) -> Batch:
        """Rows `index` of every field."""
        return Batch(**{k: (None if v is None else v[index]) for k, v in vars(self).items()})


class RolloutStorage:
    """Everything one PPO iteration collects; allocated once, overwritten every iteration."""

    def __init__(self, horizon: int, num_envs: int, num_obs: int, num_actions: int, skill_dim: int,
                 device: torch.device | str):
        self.horizon, self.num_envs = horizon, num_envs
        H, N = horizon, num_envs

        def zeros(*shape, dtype=torch.float32):
            return torch.zeros(*shape, dtype=dtype, device=device)

        self.obs = zeros(H, N, num_obs)  # s_t, skill slice = z
        self.next_obs = zeros(H, N, num_obs)  # s'_t = StepOut.final_obs
        self.actions = zeros(H, N, num_actions)
        self.log_probs = zeros(H, N)
        self.means = zeros(H, N, num_actions)
        self.stds = zeros(H, N, num_actions)
        self.task_rewards = zeros(H, N)  # scaled by TrainConfig.task_reward_scale
        self.div_rewards = zeros(H, N)  # intrinsic reward * course scale (not times diversity_weight)
        self.task_values = zeros(H, N)  # V_task(s_t)
        self.div_values = zeros(H, N)  # V_div(s_t)
        self.next_task_values = zeros(H, N)  # V_task(s'_t)
        self.next_div_values = zeros(H, N)  # V_div(s'_t)
        self.dones = zeros(H, N, dtype=torch.bool)  # terminated or timed out
        self.timeouts = zeros(H, N, dtype=torch.bool)  # timed out (subset of dones)
        self.skills = zeros(H, N, skill_dim)
        self.task_returns = zeros(H, N)
        self.div_returns = zeros(H, N)
        self.task_advantages = zeros(H, N)
        self.div_advantages = zeros(H, N)

    @property
    def batch_size(self) -> int:
        return self.horizon * self.num_envs

    def flat(self) -> Batch:
        """All transitions as (H * N, ...) views (no copy)."""
        return Batch(
            obs=self.obs.flatten(0, 1), next_obs=self.next_obs.flatten(0, 1),
            actions=self.actions.flatten(0, 1), log_probs=self.log_probs.flatten(),
            means=self.means.flatten(0, 1), stds=self.stds.flatten(0, 1),
            task_values=self.task_values.flatten(), div_values=self.div_values.flatten(),
            task_returns=self.task_returns.flatten(), div_returns=self.div_returns.flatten(),
            task_advantages=self.task_advantages.flatten(), div_advantages=self.div_advantages.flatten(),
            skills=self.skills.flatten(0, 1),
        )


def minibatch_indices(batch_size: int, num_minibatches: int, device: torch.device | str):
    """One random permutation of range(batch_size) split into `num_minibatches` equal index tensors."""
    perm = torch.randperm(batch_size, device=device)
    return perm.view(num_minibatches, batch_size // num_minibatches).unbind(0)
