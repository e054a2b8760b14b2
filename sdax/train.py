"""The SDAX training loop (Algorithm 1): PPO on pi(a|s,z) + a diversity reward weighted by a learned weight.

`run_train` reads top to bottom: ROLLOUT, ADVANTAGES, POLICY UPDATE, SKILL UPDATE, DIVERSITY WEIGHT.
Observation normalization: statistics are frozen during an iteration and updated once at its end, so the
rollout, the advantages, the PPO update and the Eq. 3 gradients all see the same normalized inputs.
"""

from __future__ import annotations

import json
import math
import platform
import random
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, replace
from datetime import datetime
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sdax.bench import device_memory_used
from sdax.checkpoint import (
    FORMAT_VERSION,
    CheckpointError,
    capture_rng_state,
    checkpoint_path,
    latest_checkpoint,
    load_checkpoint,
    restore_rng_state,
    save_checkpoint,
)
from sdax.config import ConfigError, TrainConfig, from_dict, read_config_json, to_dict
from sdax.diversity_weight import DiversityWeight
from sdax.files import write_text_atomic
from sdax.graphs import CapturedRollout
from sdax.logger import RunLogger
from sdax.networks import Critic, EmpiricalNormalizer, GaussianActor
from sdax.ppo import PPO, gae
from sdax.skills import SkillMethod, make_skill_method
from sdax.storage import RolloutStorage

RESUME_FREE_KEYS = ("iterations", "checkpoint_every", "log_every", "out_dir", "run_name", "device", "cuda_graphs",
                    "rollout_graph", "tf32", "eval_every", "eval_skills", "eval_episode_s")
"""Config keys a resumed run may change; every other key must match the checkpoint."""

RENAMED_COURSES = {"leap_x": "leap", "leap": "leap_nox"}
"""Course -> its name before 2026-12-23, when leap stopped observing the base x: a checkpoint written before then
names the old one, and its run folder's config.json the new one."""


@dataclass
class Learner:
    """Every trained object of a run."""

    actor: GaussianActor
    task_critic: Critic
    div_critic: Critic
    normalizer: EmpiricalNormalizer
    ppo: PPO
    skill_method: SkillMethod
    diversity_weight: DiversityWeight


@dataclass
class Carry:
    """Rollout state that crosses iterations (saved in checkpoints for an exact resume)."""

    obs: torch.Tensor  # (N, num_obs), skill slice = skills
    skills: torch.Tensor  # (N, skill_dim)
    episode_task_return: torch.Tensor  # (N,) unscaled env task reward so far
    episode_div_return: torch.Tensor  # (N,) scaled diversity reward so far
    episode_length: torch.Tensor  # (N,)


def resolve_device(device: str) -> torch.device:
    """'auto' -> cuda when available, else cpu."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device {device!r} requested but CUDA is not available; use device=cpu")
    return torch.device(device)


def resolve_config(cfg: TrainConfig, env: Any) -> TrainConfig:
    """Fill the None fields from env.course and take the device from the env."""
    course = env.course
    method = cfg.skill.method
    scale = cfg.skill.reward_scale
    if scale is None:
        if method == "none":
            scale = 0.0
        elif method not in course.diversity_reward_scale:
            known = ", ".join(course.diversity_reward_scale)
            raise ConfigError(f"course {course.name!r} has no diversity_reward_scale for {method!r} "
                              f"(has {known})")
        else:
            scale = float(course.diversity_reward_scale[method])
    weight = cfg.diversity_weight
    value = float(course.diversity_weight_init) if weight.value is None else weight.value
    maximum = float(course.diversity_weight_max) if weight.max is None else weight.max
    if weight.mode == "learned" and value > maximum:
        raise ConfigError(f"diversity_weight.value = {value:g} exceeds diversity_weight.max = {maximum:g}")
    return replace(cfg, device=str(env.device),
                   skill=replace(cfg.skill, reward_scale=scale),
                   diversity_weight=replace(weight, value=value, max=maximum))


def diversity_dims(cfg: TrainConfig, env: Any) -> tuple[int, ...]:
    """Observation indices read by the skill module: skill.extra_dims, then course.diversity_dims."""
    dims = tuple(dict.fromkeys((*cfg.skill.extra_dims, *env.course.diversity_dims)))
    limit = env.num_obs - env.skill_dim
    bad = [d for d in dims if d >= limit]
    if bad:
        raise ConfigError(f"diversity dims {bad} are outside the {limit} non-skill observation entries")
    if 0 in dims and not env.course.observe_base_x:
        raise ConfigError(f"diversity dims {list(dims)} read the base x (entry 0), which course {env.course.name!r} "
                          "observes as 0 (observe_base_x = false); use a course that observes it (leap_x for leap)")
    return dims


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The resolved config a run folder was trained with (config.json). ConfigError where its course file now
    observes the base x otherwise than the run's policy saw it (run_info.json records that since 2026-12-23): the
    policy would be evaluated, resumed or exported on an observation it never saw."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise ConfigError(f"{run_dir} is not a run folder (no config.json)")
    cfg = from_dict(read_config_json(path))
    info = Path(run_dir) / "run_info.json"
    recorded = read_config_json(info).get("env", {}) if info.is_file() else {}
    if recorded.get("course") == cfg.course and "observe_base_x" in recorded:
        from sdax.course import load_course  # lazy: the learner itself never imports the simulator

        now = load_course(cfg.course).observe_base_x
        if now != recorded["observe_base_x"]:
            seen = "observed" if recorded["observe_base_x"] else "observed as 0"
            raise ConfigError(f"{run_dir} was trained on course {cfg.course!r} with the base x {seen}, but that "
                              f"course file now has observe_base_x = {str(now).lower()}: set \"course\" in "
                              f"{path} to a course that matches")
    return cfg


def build_learner(cfg: TrainConfig, env: Any) -> Learner:
    """Networks, optimizers, skill module and diversity weight for a resolved config."""
    device = torch.device(env.device)
    net, ppo_cfg = cfg.network, cfg.ppo
    actor = GaussianActor(env.num_obs, env.num_actions, net.actor_hidden, net.activation,
                          net.actor_mean_activation, ppo_cfg.init_noise_std).to(device)
    task_critic = Critic(env.num_obs, net.critic_hidden, net.activation).to(device)
    div_critic = Critic(env.num_obs, net.critic_hidden, net.activation).to(device)
    normalizer = EmpiricalNormalizer(env.num_obs, enabled=net.normalize_obs).to(device)
    skill_method = make_skill_method(cfg.skill, net, diversity_dims(cfg, env), device, cfg.cuda_graphs)
    dw = cfg.diversity_weight
    weight = DiversityWeight(dw, dw.value, dw.max, actor)
    ppo = PPO(actor, task_critic, div_critic, ppo_cfg, cfg.cuda_graphs)
    return Learner(actor, task_critic, div_critic, normalizer, ppo, skill_method, weight)


def start_carry(env: Any, learner: Learner) -> Carry:
    """Reset every world and give each a fresh skill."""
    obs = env.reset()  # the env's persistent observation buffer
    skills = learner.skill_method.sample(env.num_envs)
    env.set_skill(skills)  # also writes the skill slice of that buffer
    obs = obs.clone()
    zeros = torch.zeros(env.num_envs, device=obs.device)
    return Carry(obs, skills, zeros.clone(), zeros.clone(), zeros.clone())


def checkpoint_state(cfg: TrainConfig, learner: Learner, carry: Carry, env: Any, iteration: int,
                     wall_time_s: float | None = None) -> dict:
    """Everything `restore_checkpoint` needs; `iteration` = completed iterations, `wall_time_s` the run's wall
    clock so far (None where a run resumed from a checkpoint that did not keep it)."""
    return {
        "format_version": FORMAT_VERSION,
        "iteration": iteration,
        "wall_time_s": wall_time_s,
        "config": to_dict(cfg),
        "actor": learner.actor.state_dict(),
        "task_critic": learner.task_critic.state_dict(),
        "div_critic": learner.div_critic.state_dict(),
        "normalizer": learner.normalizer.state_dict(),
        "ppo": learner.ppo.state_dict(),
        "skill_method": learner.skill_method.state_dict(),
        "diversity_weight": learner.diversity_weight.state_dict(),
        "rng": capture_rng_state(env.device),
        "env": env.state_dict() if hasattr(env, "state_dict") else None,
        "carry": {k: v.clone() for k, v in vars(carry).items()},
    }


def restore_checkpoint(state: dict, learner: Learner, env: Any) -> tuple[Carry, int]:
    """Load a checkpoint into a freshly built learner and env; returns (carry, completed iterations)."""
    try:
        learner.actor.load_state_dict(state["actor"])
        learner.task_critic.load_state_dict(state["task_critic"])
        learner.div_critic.load_state_dict(state["div_critic"])
        learner.normalizer.load_state_dict(state["normalizer"])
        learner.ppo.load_state_dict(state["ppo"])
        learner.skill_method.load_state_dict(state["skill_method"])
        learner.diversity_weight.load_state_dict(state["diversity_weight"])
    except (RuntimeError, KeyError, ValueError) as e:
        first_line = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"checkpoint does not fit this run: {first_line}") from None
    device = torch.device(env.device)
    if state.get("env") is not None and hasattr(env, "load_state_dict"):
        env.load_state_dict(state["env"])
        carry = Carry(**{k: v.to(device) for k, v in state["carry"].items()})
        env.set_skill(carry.skills)
    else:  # the env cannot be restored: start fresh episodes (the run continues, not bit for bit)
        carry = start_carry(env, learner)
    restore_rng_state(state["rng"], device)  # last: building the learner consumed random numbers
    return carry, int(state["iteration"])


def _check_resumable(cfg: TrainConfig, saved: TrainConfig) -> None:
    now, then = _flatten(to_dict(cfg)), _flatten(to_dict(saved))
    for key in sorted(set(now) | set(then)):
        if key.split(".")[0] in RESUME_FREE_KEYS:
            continue
        if key == "course" and RENAMED_COURSES.get(now.get(key)) == then.get(key):
            continue
        if now.get(key) != then.get(key):
            raise ConfigError(f"cannot resume: {key} is {now.get(key)!r} but the run used {then.get(key)!r}")


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _git_commit() -> tuple[str, bool | None]:
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5, check=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=5, check=True).stdout.strip())
        return commit, dirty
    except (OSError, subprocess.SubprocessError):
        return "unknown", None


def _run_info(env: Any) -> dict:
    versions = {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__}
    for name in ("warp-lang", "mujoco", "mujoco-warp", "sdax"):
        try:
            from importlib.metadata import version

            versions[name] = version(name)
        except Exception:  # noqa: BLE001 - not installed is fine
            versions[name] = None
    commit, dirty = _git_commit()
    return {"versions": versions, "git_commit": commit, "git_dirty": dirty, "argv": sys.argv,
            "started": datetime.now().isoformat(timespec="seconds"), "host": platform.node(),
            "env": {"course": env.course.name, "num_envs": env.num_envs, "num_obs": env.num_obs,
                    "num_actions": env.num_actions, "skill_dim": env.skill_dim,
                    "max_episode_steps": env.max_episode_steps, "reward_names": list(env.reward_names),
                    "observe_base_x": bool(env.course.observe_base_x)}}


def _new_run_dir(cfg: TrainConfig, course_name: str) -> Path:
    name = cfg.run_name or f"{datetime.now():%Y%m%d-%H%M%S}_{course_name}_{cfg.method}_s{cfg.seed}"
    base = Path(cfg.out_dir) / name
    path, n = base, 1
    while path.exists():
        path, n = base.with_name(f"{base.name}-{n}"), n + 1
    (path / "checkpoints").mkdir(parents=True)
    return path


class _StopRequest:
    """SIGINT/SIGTERM: the first finishes the iteration, saves and stops; a second one interrupts at once."""

    def __init__(self):
        self.requested = False
        self._previous: dict[int, Any] = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(f"\n{signal.Signals(signum).name}: finishing this iteration, then saving a checkpoint "
              "(signal again to abort)", file=sys.stderr)

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        return False


def run_train(cfg: TrainConfig, env: Any = None, resume_dir: str | Path | None = None) -> Path:
    """Train with SDAX (or a baseline preset) and return the run folder.

    `env` defaults to sdax.env.make_env(cfg.course, ...). With `resume_dir`, continue that run from its latest
    checkpoint up to cfg.iterations; cfg must match the run's config except RESUME_FREE_KEYS.
    """
    t_process = time.perf_counter()  # the run's wall clock counts this process from here, start-up included
    cfg.validate()
    state = None
    if resume_dir is not None:
        state = load_checkpoint(latest_checkpoint(Path(resume_dir) / "checkpoints"))
        cfg = replace(cfg, out_dir=str(Path(resume_dir).parent), run_name=Path(resume_dir).name)

    own_env = env is None  # the periodic evaluation makes its env as make_env does, so only for an env made here
    device = resolve_device(cfg.device) if env is None else torch.device(env.device)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    random.seed(cfg.seed)
    if env is None:
        from sdax.env import make_env  # lazy: the learner itself never imports the simulator

        env = make_env(cfg.course, cfg.num_envs, str(device), cfg.seed, skill_dim=cfg.skill.skill_dim,
                       domain_rand=cfg.domain_rand, obs_noise=cfg.obs_noise)
    _check_env(cfg, env)
    cfg = resolve_config(cfg, env)
    if state is not None:
        _check_resumable(cfg, from_dict(state["config"]))

    if device.type == "cuda":
        torch.backends.cuda.matmul.allow_tf32 = cfg.tf32
    learner = build_learner(cfg, env)
    if state is None:
        if cfg.init_from:  # finetuning: the parent's learner, fresh episodes, iterations counted anew
            parent = load_checkpoint(cfg.init_from, map_location=device)
            restore_checkpoint({**parent, "env": None}, learner, env)
            learner.ppo.load_state_dict({**learner.ppo.state_dict(), "learning_rate": cfg.ppo.learning_rate})
        run_dir = _new_run_dir(cfg, env.course.name)
        carry, start = start_carry(env, learner), 0
    else:
        run_dir = Path(resume_dir)
        carry, start = restore_checkpoint(state, learner, env)
    # wall clock of the processes that trained this run, each from its start to its last checkpoint (the time
    # between a kill and the checkpoint it resumes from is not kept); unknown after a checkpoint without it
    wall_offset = 0.0 if state is None else state.get("wall_time_s")

    def wall_time() -> float | None:
        return None if wall_offset is None else wall_offset + time.perf_counter() - t_process

    write_text_atomic(run_dir / "config.json", json.dumps(to_dict(cfg), indent=2) + "\n")
    write_text_atomic(run_dir / "run_info.json", json.dumps(_run_info(env), indent=2, default=str) + "\n")

    H, N, K = cfg.ppo.horizon, env.num_envs, env.skill_dim
    storage = RolloutStorage(H, N, env.num_obs, env.num_actions, K, device)
    actor, task_critic, div_critic, normalizer = (learner.actor, learner.task_critic, learner.div_critic,
                                                  learner.normalizer)
    skill_method, weight = learner.skill_method, learner.diversity_weight
    div_scale, task_scale = cfg.skill.reward_scale, cfg.task_reward_scale
    logger = RunLogger(run_dir, cfg.iterations)
    stats = _EpisodeStats(env.reward_names, device, getattr(env, "termination_names", ()))

    def collect() -> None:
        """The rollout's H control steps into storage: device work only, no host sync, every result written
        into a tensor that keeps its storage (so that it can be replayed as a captured graph)."""
        for t in range(H):
            actions, log_probs, means, stds = actor.act(normalizer(carry.obs))
            storage.obs[t] = carry.obs
            storage.skills[t] = carry.skills
            storage.actions[t] = actions
            storage.log_probs[t] = log_probs
            storage.means[t] = means
            storage.stds[t] = stds

            out = env.step(actions)
            storage.next_obs[t] = out.final_obs  # the final observation, before any reset
            storage.task_rewards[t] = task_scale * out.task_reward
            storage.dones[t] = out.done
            storage.timeouts[t] = out.timeout
            stats.add(carry, out, getattr(env, "done_cause", None) if stats.termination_names else None)

            # a new skill for every world whose episode ended; z is fixed within an episode
            new_skills = skill_method.sample(N)
            env.set_skill(new_skills, out.done)
            carry.skills.copy_(torch.where(out.done[:, None], new_skills, carry.skills))
            carry.obs.copy_(out.obs)  # set_skill already wrote the new z into out.obs

    rollout = CapturedRollout(collect, env, cfg.rollout_graph and device.type == "cuda")
    evaluator = _Evaluator(cfg, env, learner, run_dir) if own_env and cfg.eval_every > 0 else None

    with _StopRequest() as stop:
        try:
            for iteration in range(start, cfg.iterations):
                t_start = time.perf_counter()
                clock = _PhaseClock(device)

                # ROLLOUT ------------------------------------------------------------------------------
                stats.reset()
                with torch.no_grad():
                    rollout()
                    # Values and diversity rewards of the whole rollout in one batch each: the critics, the
                    # normalizer and the skill module do not change during the rollout, so this equals
                    # computing them step by step. Algorithm 1: r_div from s, s' and z.
                    rollout_policy_obs = normalizer(storage.obs)  # (H, N, num_obs)
                    storage.task_values.copy_(task_critic(rollout_policy_obs))
                    storage.div_values.copy_(div_critic(rollout_policy_obs))
                    storage.div_rewards.copy_(div_scale * skill_method.intrinsic_reward(
                        storage.obs.flatten(0, 1), storage.next_obs.flatten(0, 1),
                        storage.skills.flatten(0, 1)).view(H, N))
                    stats.add_diversity(carry, storage.div_rewards, storage.dones)
                t_rollout = time.perf_counter()
                clock.mark("rollout")

                # ADVANTAGES ---------------------------------------------------------------------------
                with torch.no_grad():
                    next_policy_obs = normalizer(storage.next_obs)
                    storage.next_task_values.copy_(task_critic(next_policy_obs))
                    storage.next_div_values.copy_(div_critic(next_policy_obs))
                    for rewards, values, next_values, advantages, returns in (
                        (storage.task_rewards, storage.task_values, storage.next_task_values,
                         storage.task_advantages, storage.task_returns),
                        (storage.div_rewards, storage.div_values, storage.next_div_values,
                         storage.div_advantages, storage.div_returns),
                    ):
                        a, r = gae(rewards, values, next_values, storage.dones, storage.timeouts,
                                   cfg.ppo.gamma, cfg.ppo.gae_lambda)
                        advantages.copy_(a)
                        returns.copy_(r)
                    batch = storage.flat()
                    batch.policy_obs = rollout_policy_obs.flatten(0, 1)
                clock.mark("advantages")

                # POLICY UPDATE ------------------------------------------------------------------------
                weight.snapshot(actor)  # theta, for the diversity gradient of Eq. 3
                ppo_metrics = learner.ppo.update(batch, weight.value)
                clock.mark("ppo")

                # SKILL UPDATE -------------------------------------------------------------------------
                skill_metrics = skill_method.update(batch)
                clock.mark("skill")

                # DIVERSITY WEIGHT ---------------------------------------------------------------------
                weight_metrics = weight.update(actor, batch.policy_obs, batch.actions, batch.task_advantages,
                                               batch.div_advantages, learner.ppo.learning_rate)

                normalizer.update(storage.obs)  # after the update, see the module docstring
                clock.mark("weight")  # before t_end: on CPU the phases then lie inside [t_start, t_end]
                t_end = time.perf_counter()

                # LOGGING AND CHECKPOINTS --------------------------------------------------------------
                done_iterations = iteration + 1
                metrics = stats.summary(storage)  # one host copy per iteration
                metrics.update({f"charts/time_{k}_s": v for k, v in clock.seconds().items()})
                metrics.update({f"losses/{k}": v for k, v in ppo_metrics.items()})
                metrics.update({f"skills/{k}": v for k, v in skill_metrics.items()})
                metrics.update({f"diversity/{k}": float(v) for k, v in weight_metrics.items()})
                metrics.update({
                    "charts/env_steps": done_iterations * H * N,
                    "charts/steps_per_s": H * N / (t_end - t_start),
                    "charts/rollout_time_s": t_rollout - t_start,
                    "charts/update_time_s": t_end - t_rollout,
                    "charts/learning_rate": learner.ppo.learning_rate,
                    "charts/action_std": float(actor.std.detach().mean()),
                })
                if device.type == "cuda":
                    metrics["charts/device_memory_mb"] = device_memory_used() / 2**20
                if hasattr(env, "nonfinite_resets"):  # worlds reset for a non-finite state or lost contacts
                    metrics["charts/nonfinite_resets"] = env.nonfinite_resets()
                    metrics["charts/overflow_resets"] = env.overflow_resets()
                if evaluator is not None and done_iterations % cfg.eval_every == 0:
                    metrics.update(evaluator(done_iterations))
                if wall_offset is not None:
                    metrics["charts/wall_time_s"] = wall_time()  # this iteration's evaluation included
                last = done_iterations == cfg.iterations
                show = done_iterations % cfg.log_every == 0 or last
                logger.log(done_iterations, metrics, print_status=show)
                if "eval/seconds" in metrics:
                    logger.console.print(
                        f"evaluation at iteration {done_iterations} ({cfg.eval_skills} skills): "
                        f"{metrics['eval/success_all_pct']:.1f} % pass every obstacle, "
                        f"{metrics['eval/success_any_pct']:.1f} % at least one, "
                        f"{metrics['eval/obstacles_passed']:.2f} obstacles ({metrics['eval/seconds']:.0f} s)",
                        markup=False, soft_wrap=True)

                periodic = cfg.checkpoint_every > 0 and done_iterations % cfg.checkpoint_every == 0
                if periodic or last or stop.requested:
                    save_checkpoint(checkpoint_path(run_dir / "checkpoints", done_iterations),
                                    checkpoint_state(cfg, learner, carry, env, done_iterations, wall_time()))
                if stop.requested:
                    logger.console.print(f"stopped after iteration {done_iterations}; checkpoint saved in "
                                         f"{run_dir / 'checkpoints'}")
                    break
        finally:
            logger.close()
    return run_dir


class _Evaluator:
    """`sdax evaluate-skills` (one repeat) of the live policy during training, in an evaluation env of its own
    made at the first call, so the training env, its episodes and every random stream are left as they were."""

    def __init__(self, cfg: TrainConfig, env: Any, learner: Learner, run_dir: Path):
        from sdax.evaluate import EvalConfig

        self.cfg, self.course, self.learner, self.run_dir, self.env = cfg, env.course, learner, run_dir, None
        self.ecfg = EvalConfig(skills=cfg.eval_skills, repeats=1, device=str(env.device),
                               episode_length_s=cfg.eval_episode_s)

    def __call__(self, iteration: int) -> dict:
        from sdax.evaluate import evaluate_policy, evaluation_env, write_result

        if self.env is None:
            self.env = evaluation_env(self.course, self.ecfg, self.cfg.skill.skill_dim)
        result = {"run": str(self.run_dir), "checkpoint": None, "iteration": iteration, "during_training": True,
                  **evaluate_policy(self.env, self.learner.actor, self.learner.normalizer, self.ecfg)}
        write_result(result, self.run_dir / f"eval_{iteration:06d}.json")
        return {"eval/success_all_pct": result["success_all_obstacles_pct"]["mean"],
                "eval/success_any_pct": result["success_any_obstacle_pct"]["mean"],
                "eval/obstacles_passed": result["obstacles_passed"]["mean"], "eval/seconds": result["seconds"]}


def _check_env(cfg: TrainConfig, env: Any) -> None:
    if env.skill_dim != cfg.skill.skill_dim:
        raise ConfigError(f"skill.skill_dim = {cfg.skill.skill_dim} but the env's skill slice is "
                          f"{env.skill_dim} wide")
    if env.num_envs != cfg.num_envs:
        raise ConfigError(f"num_envs = {cfg.num_envs} but the env has {env.num_envs} worlds")


class _PhaseClock:
    """Seconds each phase of an iteration took on the device: CUDA events on a GPU (they wait for the work
    queued before them, read after the iteration's host copy), the wall clock on CPU. `mark(name)` ends phase
    `name`; the first phase starts when the clock is made."""

    def __init__(self, device: torch.device):
        self.cuda = device.type == "cuda"
        self.marks: list[tuple[str, Any]] = []
        self.mark("start")

    def mark(self, name: str) -> None:
        if self.cuda:
            event = torch.cuda.Event(enable_timing=True)
            event.record()
            self.marks.append((name, event))
        else:
            self.marks.append((name, time.perf_counter()))

    def seconds(self) -> dict[str, float]:
        if self.cuda:
            self.marks[-1][1].synchronize()
        span = (lambda a, b: a.elapsed_time(b) / 1000.0) if self.cuda else (lambda a, b: b - a)
        return {name: span(a, b) for (_, a), (name, b) in pairwise(self.marks)}


class _EpisodeStats:
    """On-device sums over the rollout; `summary` copies them to the host once."""

    def __init__(self, reward_names: tuple[str, ...], device: torch.device, termination_names=()):
        self.names = tuple(reward_names)
        self.sums = torch.zeros(6 + len(self.names), device=device)
        self.termination_names = tuple(termination_names)  # name of bit i of env.done_cause
        self._shifts = torch.arange(len(self.termination_names), device=device)
        self.causes = torch.zeros(len(self.termination_names), dtype=torch.long, device=device)
        # 0 episodes ended, 1 task return, 2 obstacles passed, 3 episode length (summed over ended episodes),
        # 4 env task reward summed over steps, 5 diversity return (of ended episodes), 6.. each reward term
        # summed over steps

    def reset(self) -> None:
        self.sums.zero_()
        self.causes.zero_()

    def add(self, carry: Carry, out: Any, cause: torch.Tensor | None = None) -> None:
        """One control step's env output (everything but the diversity reward, see `add_diversity`)."""
        done = out.done.float()
        if cause is not None:  # termination bits of the envs that ended (sdax.kernels.TERMINATION_NAMES)
            bits = (cause[:, None].long() >> self._shifts) & 1
            self.causes += bits.sum(0)
        carry.episode_task_return += out.task_reward
        carry.episode_length += 1.0
        ended = torch.stack([done.sum(), (carry.episode_task_return * done).sum(), (out.obstacles_passed * done).sum(),
                             (carry.episode_length * done).sum(), out.task_reward.sum()])
        self.sums[:5] += ended
        if self.names:
            self.sums[6:] += torch.stack([out.reward_terms[name].sum() for name in self.names])
        keep = 1.0 - done
        carry.episode_task_return *= keep
        carry.episode_length *= keep

    def add_diversity(self, carry: Carry, div_rewards: torch.Tensor, dones: torch.Tensor) -> None:
        """The rollout's diversity rewards (H, N), step by step into the episodes' diversity returns."""
        for reward, done in zip(div_rewards, dones.float(), strict=True):
            carry.episode_div_return += reward
            self.sums[5] += (carry.episode_div_return * done).sum()
            carry.episode_div_return *= 1.0 - done

    def summary(self, storage: RolloutStorage) -> dict[str, float]:
        values = torch.cat([self.sums, storage.div_rewards.mean()[None], self.causes.float()]).tolist()
        values, causes = values[:len(self.sums) + 1], values[len(self.sums) + 1:]
        episodes = values[0]
        per_episode = (lambda x: x / episodes) if episodes > 0 else (lambda x: math.nan)
        steps = storage.batch_size
        out = {
            "charts/episodes": episodes,
            "charts/obstacles_passed": per_episode(values[2]),
            "charts/episode_length": per_episode(values[3]),
            "reward/task_return": per_episode(values[1]),
            "reward/diversity_return": per_episode(values[5]),
            "reward/task_per_step": values[4] / steps,
            "reward/diversity_per_step": values[-1],
        }
        for i, name in enumerate(self.names):
            out[f"reward/{name}"] = values[6 + i] / steps
        if any(causes):  # share of ended episodes that each termination ended (several may fire at once)
            for i, name in enumerate(self.termination_names):
                out[f"charts/ended_{name}"] = causes[i] / episodes if episodes > 0 else 0.0
        return out
