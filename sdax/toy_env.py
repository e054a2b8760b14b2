"""A tiny pure-torch stand-in for sdax.env.ParkourEnv (same interface), for learner tests.

A point mass on a 2-D track must run forward at a commanded speed. Observation (num_obs = 5 + skill_dim):
    [0] x  base x position      [1] y  lateral position     [2] vx  forward velocity
    [3] vy lateral velocity     [4] commanded vx            [5:] skill z
Index 0 is base x and index 2 the forward velocity, like the diversity inputs of the real courses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import torch


class StepOut(NamedTuple):
    """Same fields as sdax.env.StepOut."""

    obs: torch.Tensor  # (N, num_obs) after auto-reset (skill slice still the old z)
    final_obs: torch.Tensor  # (N, num_obs) before the reset
    task_reward: torch.Tensor  # (N,)
    reward_terms: dict[str, torch.Tensor]  # each (N,), scaled
    done: torch.Tensor  # (N,) bool
    timeout: torch.Tensor  # (N,) bool, subset of done
    obstacles_passed: torch.Tensor  # (N,) float


@dataclass(frozen=True)
class ToyCourse:
    name: str = "toy"
    diversity_dims: tuple[int, ...] = (2,)
    diversity_weight_init: float = 1.0
    diversity_weight_max: float = 10.0
    diversity_reward_scale: dict[str, float] = field(
        default_factory=lambda: {"metra": 0.1, "diayn": 0.005, "rnd": 0.1})
    block_length: float = 1.0
    num_obstacles: int = 3
    observe_base_x: bool = True


class ToyEnv:
    """Point-mass speed tracking with terminations (|y| > 1), timeouts and auto-reset; all on one device."""

    dt = 0.1
    accel = 2.0
    damping = 1.0
    reward_names = ("lin_vel", "alive", "action")
    reward_scales = {"lin_vel": -1.0, "alive": 0.5, "action": -0.01}

    def __init__(self, num_envs: int = 64, skill_dim: int = 1, num_actions: int = 4,
                 max_episode_steps: int = 50, device: str | torch.device = "cpu", seed: int = 0,
                 course: ToyCourse | None = None):
        self.num_envs, self.skill_dim, self.num_actions = num_envs, skill_dim, num_actions
        self.num_obs = 5 + skill_dim
        self.max_episode_steps = max_episode_steps
        self.device = torch.device(device)
        self.course = course or ToyCourse()
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        N = num_envs
        self.pos = torch.zeros(N, 2, device=self.device)
        self.vel = torch.zeros(N, 2, device=self.device)
        self.command = torch.zeros(N, device=self.device)
        self.steps = torch.zeros(N, dtype=torch.long, device=self.device)
        self.skill = torch.zeros(N, skill_dim, device=self.device)
        self.obs = torch.zeros(N, self.num_obs, device=self.device)
        self.final_obs = torch.zeros(N, self.num_obs, device=self.device)

    def _uniform(self, low: float, high: float, *shape: int) -> torch.Tensor:
        return low + (high - low) * torch.rand(*shape, generator=self.generator, device=self.device)

    def _reset_where(self, mask: torch.Tensor) -> None:
        N = self.num_envs
        start = torch.stack([self._uniform(0.0, 0.2, N), self._uniform(-0.25, 0.25, N)], -1)
        self.pos = torch.where(mask[:, None], start, self.pos)
        self.vel = torch.where(mask[:, None], torch.zeros_like(self.vel), self.vel)
        self.command = torch.where(mask, self._uniform(0.5, 1.0, N), self.command)
        self.steps = torch.where(mask, torch.zeros_like(self.steps), self.steps)

    def _write_obs(self, out: torch.Tensor) -> None:
        out[:, 0:2] = self.pos
        out[:, 2:4] = self.vel
        out[:, 4] = self.command
        out[:, 5:] = self.skill

    def reset(self) -> torch.Tensor:
        self._reset_where(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        self._write_obs(self.obs)
        return self.obs

    def set_skill(self, z: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        if mask is None:
            self.skill.copy_(z)
        else:
            self.skill.copy_(torch.where(mask[:, None], z, self.skill))
        self.obs[:, 5:] = self.skill

    def step(self, actions: torch.Tensor) -> StepOut:
        a = actions.clamp(-1.0, 1.0)
        self.vel = self.vel + self.dt * (self.accel * a[:, :2] - self.damping * self.vel)
        self.pos = self.pos + self.dt * self.vel
        self.steps = self.steps + 1

        raw = {"lin_vel": (self.vel[:, 0] - self.command).abs(), "alive": torch.ones_like(self.command),
               "action": a.square().sum(-1)}
        terms = {name: self.reward_scales[name] * raw[name] for name in self.reward_names}
        task_reward = sum(terms.values())
        terminated = self.pos[:, 1].abs() > 1.0
        timeout = self.steps >= self.max_episode_steps
        done = terminated | timeout
        obstacles = (self.pos[:, 0] / self.course.block_length).floor().clamp(0, self.course.num_obstacles)

        self._write_obs(self.final_obs)
        self._reset_where(done)
        self._write_obs(self.obs)
        return StepOut(self.obs, self.final_obs, task_reward, terms, done, timeout & done, obstacles)

    def state_dict(self) -> dict:
        return {"pos": self.pos.clone(), "vel": self.vel.clone(), "command": self.command.clone(),
                "steps": self.steps.clone(), "skill": self.skill.clone(), "obs": self.obs.clone(),
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        for name in ("pos", "vel", "command", "steps", "skill", "obs"):
            getattr(self, name).copy_(state[name])
        self.generator.set_state(state["generator"])
