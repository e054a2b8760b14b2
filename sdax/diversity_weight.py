"""The diversity weight (the paper's balancing parameter lambda) and its bi-level update, Eq. 3.

    grad_lambda J_task ~= alpha * <A_task grad_theta' log pi_theta'(a|s,z),
                                   A_div grad_theta log pi_theta(a|s,z)>

theta is the actor before this iteration's PPO update, theta' after it, alpha the policy learning rate.
Each gradient is the raw (unclipped) gradient of a sample mean over the rollout (over each half of it with
the split estimator below),
g = grad mean_i(A_i * log pi(a_i | s_i, z_i)), with A_task and A_div each standardized over the rollout
(the same per-stream standardization PPO uses). The step is
    diversity_weight <- clip(diversity_weight + beta * alpha * <g_task, g_div>, 0, diversity_weight_max).

Both gradients come from the same N samples, so <g_task, g_div> holds a same-sample term
(1/N^2) sum_i A_task,i A_div,i |grad log pi_i|^2 that the true gradients' product lacks: a bias of O(1/N),
negative where the two advantages disagree sample by sample. `estimator = "split"` (the default) takes
g_task and g_div from disjoint halves of the rollout instead (docs/results.md shows the size of the bias);
`estimator = "paper"` keeps the same-sample product.
"""

from __future__ import annotations

import copy

import torch

from sdax.config import DiversityWeightConfig
from sdax.networks import GaussianActor
from sdax.ppo import standardize


def policy_gradient(actor: GaussianActor, obs: torch.Tensor, actions: torch.Tensor,
                    advantages: torch.Tensor) -> torch.Tensor:
    """Flat raw gradient over the actor's parameters of mean(advantages * log pi(actions | obs)), (P,)."""
    params = [p for p in actor.parameters() if p.requires_grad]
    surrogate = (advantages.detach() * actor.log_prob(obs, actions)).mean()
    grads = torch.autograd.grad(surrogate, params, allow_unused=True)
    return torch.cat([(torch.zeros_like(p) if g is None else g).reshape(-1) for p, g in zip(params, grads,
                                                                                           strict=True)])


def eq3_step(diversity_weight: torch.Tensor, g_task: torch.Tensor, g_div: torch.Tensor, learning_rate: float,
             beta: float, maximum: float, dot: torch.Tensor | None = None
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One Eq. 3 step; returns (new diversity_weight, dot, dot / (|g_task| |g_div|)).

    dot defaults to <g_task, g_div>; the 'split' estimator passes its cross-half estimate instead.
    """
    dot = torch.dot(g_task, g_div) if dot is None else dot
    cosine = dot / (g_task.norm() * g_div.norm()).clamp_min(1e-12)
    new_weight = torch.clamp(diversity_weight + beta * learning_rate * dot, 0.0, maximum)
    return new_weight, dot, cosine


class DiversityWeight:
    """Holds the diversity weight on the device; in 'learned' mode also a snapshot actor (theta)."""

    def __init__(self, cfg: DiversityWeightConfig, initial: float, maximum: float, actor: GaussianActor):
        self.cfg = cfg
        self.learned = cfg.mode == "learned"
        self.maximum = float(maximum)
        device = next(actor.parameters()).device
        self.value = torch.tensor(float(initial), device=device)
        # Allocated once; `snapshot` copies theta into it before every PPO update.
        self.before = copy.deepcopy(actor).requires_grad_(True) if self.learned else None

    def snapshot(self, actor: GaussianActor) -> None:
        """Remember theta (the actor before the PPO update)."""
        if self.learned:
            with torch.no_grad():
                for mine, theirs in zip(self.before.parameters(), actor.parameters(), strict=True):
                    mine.copy_(theirs)

    def update(self, actor: GaussianActor, policy_obs: torch.Tensor, actions: torch.Tensor,
               task_advantages: torch.Tensor, div_advantages: torch.Tensor,
               learning_rate: float) -> dict[str, torch.Tensor]:
        """Eq. 3 with theta' = `actor` and theta = the snapshot, on flat (B, ...) rollout tensors.

        Returns device scalars: weight, grad_dot, grad_cosine, g_task_norm, g_div_norm.
        """
        if not self.learned:
            return {"weight": self.value}
        task, div = standardize(task_advantages), standardize(div_advantages)
        dot = None
        if self.cfg.estimator == "split":  # g_task of one half times g_div of the other, both ways
            halves = (slice(0, None, 2), slice(1, None, 2))
            ta, tb = (policy_gradient(actor, policy_obs[h], actions[h], task[h]) for h in halves)
            da, db = (policy_gradient(self.before, policy_obs[h], actions[h], div[h]) for h in halves)
            g_task, g_div = 0.5 * (ta + tb), 0.5 * (da + db)
            dot = 0.5 * (torch.dot(ta, db) + torch.dot(tb, da))
        else:
            g_task = policy_gradient(actor, policy_obs, actions, task)
            g_div = policy_gradient(self.before, policy_obs, actions, div)
        self.value, dot, cosine = eq3_step(self.value, g_task, g_div, learning_rate, self.cfg.beta,
                                           self.maximum, dot)
        return {"weight": self.value, "grad_dot": dot, "grad_cosine": cosine,
                "g_task_norm": g_task.norm(), "g_div_norm": g_div.norm()}

    def state_dict(self) -> dict:
        return {"value": self.value.detach().clone(), "maximum": self.maximum}

    def load_state_dict(self, state: dict) -> None:
        """A learned weight continues from the saved value; a fixed one is its config's value, whatever the
        checkpoint held (so a fine-tune with a fixed weight holds the weight it asks for, not the parent's)."""
        if self.learned:
            self.value = state["value"].to(self.value.device).clone()
