"""`sdax evaluate-skills`: the ratio of successful skills (paper, Table 1) under the authors' protocol.

Protocol (the authors' play_result.py): the course's evaluation speed and spawn, full episodes in which only
trunk contact and the timeout end an episode, the deterministic mean action, obstacles passed =
clip(floor(x / block_length) - 1, 0, n) at the episode's end. Skills z ~ N(0, I), one world per
(skill, episode); the ratio is taken over skills and reported as mean +- std over repeats.

A skill is successful when it succeeds in more than half of its episodes (with one episode per skill, as
in the paper, when that episode succeeds). Two definitions side by side:
- `all`: the episode passes every obstacle of the track;
- `any`: it passes at least one (what the authors' analysis script counts, n_obstacle_passed >= 1).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from sdax import kernels as K
from sdax.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint
from sdax.config import ConfigError
from sdax.files import write_text_atomic
from sdax.train import build_learner, load_run_config, resolve_config


@dataclass(frozen=True)
class EvalConfig:
    """What `sdax evaluate-skills` measures."""

    skills: int = 100
    """Skills sampled per repeat."""
    repeats: int = 10
    """Repeats (new skills each) for the mean +- std."""
    episodes_per_skill: int = 1
    """Episodes run with each skill (different spawns)."""
    checkpoint: str | None = None
    """Checkpoint file (default: the run's latest)."""
    device: str = "auto"
    """auto, cpu or cuda."""
    seed: int = 0
    """Seed of the sampled skills and spawns."""
    episode_length_s: float | None = None
    """Episode length override (default: the course's 20 s)."""
    obs_noise: bool = False
    """Add the paper's observation noise (a robustness check; Table 1 is measured without)."""
    domain_rand: bool = False
    """Randomize the dynamics as the paper's DR table (a robustness check; Table 1 is measured without)."""
    course: str | None = None
    """Another course (name or TOML file) than the run's: a generalization check, kept out of Table 1."""

    @property
    def suffix(self) -> str:
        """'' for the authors' protocol, else '_noise', '_dr', '_noise_dr', and '_on-STEM' on another course
        (default JSON names differ)."""
        other = f"_on-{Path(self.course).stem}" if self.course else ""
        return "_noise" * self.obs_noise + "_dr" * self.domain_rand + other

    def validate(self) -> None:
        for name in ("skills", "repeats", "episodes_per_skill"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"--{name.replace('_', '-')} must be > 0, got {getattr(self, name)}")
        if self.episode_length_s is not None and self.episode_length_s <= 0:
            raise ConfigError(f"--episode-length must be > 0, got {self.episode_length_s}")


def load_policy(run_dir: Path, checkpoint: str | None, env):
    """Build the learner of a run folder and load a checkpoint into it; returns (learner, state, path)."""
    cfg = load_run_config(run_dir)
    path = Path(checkpoint) if checkpoint else latest_checkpoint(run_dir / "checkpoints")
    state = load_checkpoint(path, map_location=env.device)
    cfg = resolve_config(cfg, env)
    learner = build_learner(cfg, env)
    try:
        learner.actor.load_state_dict(state["actor"])
        learner.normalizer.load_state_dict(state["normalizer"])
    except (RuntimeError, KeyError) as exc:
        raise CheckpointError(f"{path}: does not fit run {run_dir}: {str(exc).splitlines()[0]}") from None
    learner.actor.eval()
    return cfg, learner, state, path


def cause_names(bits: int) -> list[str]:
    """The termination names (sdax.kernels.TERMINATION_NAMES) set in a done_cause bitmask."""
    return [name for bit, name in K.TERMINATION_NAMES.items() if bits & bit]


def run_episodes(env, actor, normalizer, skills: torch.Tensor) -> dict:
    """Run one full episode in every world with its skill (N, k); returns per-world outcomes."""
    n = env.num_envs
    obs = env.reset()
    env.set_skill(skills)
    finished = torch.zeros(n, dtype=torch.bool, device=env.device)
    passed = torch.zeros(n, device=env.device)
    final_x = torch.zeros(n, device=env.device)
    cause = torch.zeros(n, dtype=torch.int32, device=env.device)
    task_return = torch.zeros(n, device=env.device)
    with torch.no_grad():
        for _ in range(env.max_episode_steps):
            actions = actor(normalizer(obs))  # the deterministic mean action
            out = env.step(actions)
            active = ~finished
            task_return += torch.where(active, out.task_reward, 0.0)
            ended = out.done & active
            passed = torch.where(ended, out.obstacles_passed, passed)
            final_x = torch.where(ended, env.base_x, final_x)  # not the observation's: leap observes 0
            cause = torch.where(ended, env.done_cause, cause)
            finished |= out.done  # a reset world keeps its skill: the env never changes z by itself
            if bool(finished.all()):
                break
    return {"passed": passed.cpu().numpy(), "final_x": final_x.cpu().numpy(), "cause": cause.cpu().numpy(),
            "task_return": task_return.cpu().numpy()}


def _mean_std(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    return {"mean": float(values.mean()), "std": float(values.std())}


def evaluation_env(course, ecfg: EvalConfig, skill_dim: int):
    """An env of one world per (skill, episode) of a repeat, under the authors' evaluation protocol, for a policy
    trained on `course` (name, file or Course): on `ecfg.course` if given, else on the course's evaluation_course
    (a training terrain evaluated on the paper's track), else on the course itself."""
    from sdax.course import evaluated_on
    from sdax.env import make_env

    course = ecfg.course or evaluated_on(course)

    overrides = {"evaluation": True, "skill_dim": skill_dim, "obs_noise": ecfg.obs_noise,
                 "domain_rand": ecfg.domain_rand}
    if ecfg.episode_length_s is not None:
        overrides["episode_length_s"] = ecfg.episode_length_s
    return make_env(course, ecfg.skills * ecfg.episodes_per_skill, ecfg.device, ecfg.seed, **overrides)


def evaluate_policy(env, actor, normalizer, ecfg: EvalConfig) -> dict:
    """Table 1 of a policy in an evaluation env (`evaluation_env`): the result fields of `sdax evaluate-skills`."""
    gen = torch.Generator(device="cpu").manual_seed(ecfg.seed)
    n_obstacles = env.course.num_obstacles
    ratio_all, ratio_any, passed_means, final_x, causes = [], [], [], [], {}
    ended_after = np.zeros(n_obstacles + 1, dtype=np.int64)  # episodes by obstacles passed: where skills stop
    spread_x, spread_passed = [], []  # how far apart the skills end: the std over skills of their means
    best = {"obstacles_passed": -1.0}
    start = time.perf_counter()
    for repeat in range(ecfg.repeats):
        z = torch.randn(ecfg.skills, env.skill_dim, generator=gen)
        skills = z.repeat_interleave(ecfg.episodes_per_skill, dim=0).to(env.device)
        res = run_episodes(env, actor, normalizer, skills)
        passed = res["passed"].reshape(ecfg.skills, ecfg.episodes_per_skill)
        ok_all = ((passed >= n_obstacles).mean(1) > 0.5)
        ok_any = ((passed >= 1).mean(1) > 0.5)
        ratio_all.append(ok_all.mean() * 100)
        ratio_any.append(ok_any.mean() * 100)
        passed_means.append(passed.mean())
        final_x.append(res["final_x"].mean())
        skill_score = passed.mean(1)  # each skill's obstacles passed, over its episodes
        spread_x.append(res["final_x"].reshape(ecfg.skills, ecfg.episodes_per_skill).mean(1).std())
        spread_passed.append(skill_score.std())
        ended_after += np.bincount(res["passed"].astype(np.int64), minlength=n_obstacles + 1)
        for c in res["cause"]:
            for name in cause_names(int(c)):
                causes[name] = causes.get(name, 0) + 1
        i = int(np.argmax(skill_score))
        if skill_score[i] > best["obstacles_passed"]:
            best = {"obstacles_passed": float(skill_score[i]), "skill": z[i].tolist(), "repeat": repeat}
    return {
        "course": env.course.name, "num_obstacles": n_obstacles,
        "protocol": {"command_vx": env.course.eval_command_vx, "spawn_x": env.course.eval_spawn_x,
                     "terminations": ["trunk_contact", "timeout"], "episode_s": env.max_episode_steps * env.cfg.dt,
                     "action": "deterministic mean", "obs_noise": env.cfg.obs_noise,
                     "domain_rand": env.cfg.domain_rand, "other_course": ecfg.course},
        "skills": ecfg.skills, "repeats": ecfg.repeats, "episodes_per_skill": ecfg.episodes_per_skill,
        "success_all_obstacles_pct": _mean_std(ratio_all),
        "success_any_obstacle_pct": _mean_std(ratio_any),
        "obstacles_passed": _mean_std(passed_means),
        "final_x": _mean_std(final_x),
        "skill_spread": {"final_x": _mean_std(spread_x), "obstacles_passed": _mean_std(spread_passed)},
        "episode_end_causes": causes,
        "episodes_by_obstacles_passed": {str(k): int(v) for k, v in enumerate(ended_after)},
        "best_skill": best,
        "seconds": time.perf_counter() - start,
        "device": str(env.device),
    }


def write_result(result: dict, target: Path) -> Path:
    """Write an evaluation result as JSON, atomically."""
    return write_text_atomic(target, json.dumps(result, indent=2) + "\n")


def run_evaluate(run_dir: str | Path, ecfg: EvalConfig, out_json: Path | None = None) -> dict:
    """Evaluate a run folder; returns the result dict (also written as JSON into the run folder)."""
    ecfg.validate()
    run_dir = Path(run_dir)
    if not (run_dir / "config.json").is_file():
        raise CheckpointError(f"{run_dir} is not a run folder (no config.json)")
    tcfg = load_run_config(run_dir)
    env = evaluation_env(tcfg.course, ecfg, tcfg.skill.skill_dim)
    cfg, learner, state, ckpt = load_policy(run_dir, ecfg.checkpoint, env)
    result = {"run": str(run_dir), "checkpoint": str(ckpt), "iteration": int(state.get("iteration", 0)),
              **evaluate_policy(env, learner.actor, learner.normalizer, ecfg)}
    target = write_result(result, out_json or (run_dir / f"eval_{result['iteration']:06d}{ecfg.suffix}.json"))
    result["json"] = str(target)
    return result
