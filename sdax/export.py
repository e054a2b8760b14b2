"""`sdax export`: a trained policy as one deployable file (ONNX or TorchScript) plus FILE.json metadata.

The file maps observations (B, 64 + k) with `skill="input"`, or (B, 64) with a fixed skill z baked in, to
the deterministic mean actions (B, 12); the observation normalizer is folded in. The JSON beside it says
everything a robot-side runner needs: joint order, default pose, PD gains, action scale, control dt,
torque limit and the observation layout.

`verify=True` checks the written file against the torch module it came from (max |difference| <= 1e-5 on
random and closed-loop observations, else ExportError) and runs it closed loop in plain C MuJoCo
(`sdax.mjc`) beside the MuJoCo Warp evaluation of the same skill. The two obstacle counts need not agree:
float64 and float32 physics drift apart over an episode.
"""

from __future__ import annotations

import copy
import json
import math
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

import sdax
from sdax import mjc
from sdax.checkpoint import CheckpointError
from sdax.config import ConfigError, read_config_json
from sdax.course import DEFAULT_JOINT_POS, Course, load_course
from sdax.env import JOINT_NAMES, EnvConfig, observation_layout
from sdax.evaluate import cause_names, load_policy, run_episodes
from sdax.networks import EmpiricalNormalizer, GaussianActor
from sdax.train import load_run_config

FORMATS = {"onnx": ".onnx", "torchscript": ".pt"}
PARITY_TOLERANCE = 1e-5
"""Largest |exported - torch| action difference `verify` accepts."""
PARITY_SAMPLES = 512
"""Random observations of the parity check (closed-loop observations come on top)."""
ONNX_OPSET = 17


class ExportError(CheckpointError):
    """An exported file that fails its verification (a CheckpointError, so the CLI prints one line)."""


class DeployedPolicy(nn.Module):
    """Observation -> deterministic mean action, with the normalizer folded in.

    skill None: input (B, 64 + k), skill included. skill (k,): input (B, 64); z is appended inside.
    """

    def __init__(self, actor: GaussianActor, normalizer: EmpiricalNormalizer, skill: torch.Tensor | None = None):
        super().__init__()
        num_obs = normalizer.mean.shape[0]
        if normalizer.enabled:
            mean, std = normalizer.mean.detach().clone(), (normalizer.var + normalizer.eps).sqrt().detach()
        else:
            mean, std = torch.zeros(num_obs), torch.ones(num_obs)
        self.register_buffer("obs_mean", mean.float().cpu())
        self.register_buffer("obs_std", std.float().cpu())
        self.fixed_skill = skill is not None
        z = torch.zeros(0) if skill is None else torch.as_tensor(skill, dtype=torch.float32).reshape(-1)
        self.register_buffer("skill", z.cpu())
        self.mean_net = _cpu_copy(actor.mean_net)
        self.squash = bool(actor.squash)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Mean actions (B, 12) of raw observations (B, 64 + k), or (B, 64) with the skill fixed."""
        if self.fixed_skill:
            obs = torch.cat([obs, self.skill.expand(obs.shape[0], self.skill.shape[0])], dim=-1)
        mean = self.mean_net((obs - self.obs_mean) / self.obs_std)
        return torch.tanh(mean) if self.squash else mean


def _cpu_copy(module: nn.Module) -> nn.Module:
    return copy.deepcopy(module).cpu().float().eval()


@dataclass(frozen=True)
class _PolicyShapes:
    """What `sdax.evaluate.load_policy` reads of an env, without building one (no Warp needed)."""

    course: Course
    skill_dim: int
    device: torch.device = torch.device("cpu")
    num_actions: int = mjc.NUM_JOINTS

    @property
    def num_obs(self) -> int:
        return mjc.OBS_BASE + self.skill_dim


# ---------------------------------------------------------------------------------------------
# choosing the skill
# ---------------------------------------------------------------------------------------------

def resolve_skill(skill: str, run_dir: Path, skill_dim: int) -> tuple[list[float] | None, str]:
    """'input' -> (None, 'input'); 'best' -> z of the newest eval_*.json; 'a,b,..' -> those k numbers.

    Returns (z or None, where z came from).
    """
    if skill == "input":
        return None, "input"
    if skill_dim == 0:
        raise ConfigError(f"skill {skill!r}: the run has no skill slice (skill.skill_dim = 0); use --skill input")
    if skill == "best":
        return _best_skill(run_dir, skill_dim)
    try:
        z = [float(v) for v in skill.split(",")]
    except ValueError:
        raise ConfigError(f"--skill must be 'best', 'input' or {skill_dim} comma-separated number(s), "
                          f"got {skill!r}") from None
    if len(z) != skill_dim or not all(math.isfinite(v) for v in z):
        raise ConfigError(f"--skill needs {skill_dim} finite number(s) (skill.skill_dim = {skill_dim}), "
                          f"got {skill!r}")
    return z, "value"


def _best_skill(run_dir: Path, skill_dim: int) -> tuple[list[float], str]:
    found = sorted(run_dir.glob("eval_*.json"), key=lambda p: (p.stat().st_mtime, p.name))
    if not found:
        raise ConfigError(f"--skill best: no eval_*.json in {run_dir}; run `sdax evaluate-skills {run_dir}` "
                          f"first, or pass --skill input or a number")
    path = found[-1]
    try:
        z = json.loads(path.read_text())["best_skill"]["skill"]
        z = [float(v) for v in z]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        raise ConfigError(f"--skill best: {path} has no best_skill.skill list") from None
    if len(z) != skill_dim or not all(math.isfinite(v) for v in z):
        raise ConfigError(f"--skill best: {path} holds a skill of width {len(z)}, the run's is {skill_dim}")
    return z, str(path)


# ---------------------------------------------------------------------------------------------
# writing and reading the file
# ---------------------------------------------------------------------------------------------

def _write_model(policy: DeployedPolicy, fmt: str, path: Path) -> None:
    example = torch.zeros(1, policy.obs_mean.shape[0] - policy.skill.shape[0])
    with warnings.catch_warnings():
        # TorchScript is deprecated in torch but still what C++ deployments load; the torch.export-based ONNX
        # exporter needs onnxscript, which sdax does not depend on, so the TorchScript-based one is used
        warnings.simplefilter("ignore", DeprecationWarning)
        if fmt == "torchscript":
            torch.jit.save(torch.jit.script(policy), str(path))
            return
        torch.onnx.export(policy, (example,), str(path), dynamo=False, input_names=["obs"],
                          output_names=["actions"], dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
                          opset_version=ONNX_OPSET)


def load_exported(path: str | Path, fmt: str) -> Callable[[np.ndarray], np.ndarray]:
    """A function observations (B, n) -> actions (B, 12), both float32, running the exported file."""
    if fmt == "onnx":
        import onnxruntime as ort

        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        name = session.get_inputs()[0].name
        return lambda obs: session.run(None, {name: np.asarray(obs, np.float32)})[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(str(path), map_location="cpu").eval()

    def run(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return module(torch.from_numpy(np.asarray(obs, np.float32))).numpy()

    return run


def _write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n")


def _metadata(target: Path, fmt: str, policy: DeployedPolicy, z, skill_source: str, course: Course,
              skill_dim: int, checkpoint: Path, iteration: int, run_dir: Path) -> dict:
    env_cfg = EnvConfig()
    layout = [{"name": n, "start": a, "end": b} for n, a, b in observation_layout(skill_dim)]
    inputs = [s for s in layout if not (z is not None and s["name"] == "skill")]
    width = inputs[-1]["end"] if inputs else 0
    return {
        "file": target.name,
        "format": fmt,
        "sdax_version": sdax.__version__,
        "run": str(run_dir),
        "course": course.name,
        "checkpoint": str(checkpoint),
        "iteration": iteration,
        "input": {"name": "obs", "shape": ["batch", width], "dtype": "float32"},
        "output": {"name": "actions", "shape": ["batch", mjc.NUM_JOINTS], "dtype": "float32",
                   "meaning": "deterministic mean action; q_target = default_joint_pos + action_scale * action"},
        "observation_layout": inputs,
        "observe_base_x": course.observe_base_x,  # false: the policy was trained with 0 as the base x; feed 0
        "skill": {"mode": "input" if z is None else "fixed", "skill_dim": skill_dim, "z": z,
                  "source": skill_source, "slice": None if z is not None else [mjc.OBS_BASE, mjc.OBS_BASE + skill_dim]},
        "normalizer": "folded in: (obs - mean) / sqrt(var + eps) of the training run",
        "squash": "tanh" if policy.squash else "none",
        "joint_names": list(JOINT_NAMES),
        "default_joint_pos": DEFAULT_JOINT_POS.tolist(),
        "kp": env_cfg.kp,
        "kd": env_cfg.kd,
        "torque_limit": env_cfg.torque_limit,
        "action_scale": env_cfg.action_scale,
        "control_dt": env_cfg.dt,
        "sim_dt": env_cfg.dt / env_cfg.substeps,
        "substeps": env_cfg.substeps,
        "eval_command_vx": course.eval_command_vx,
    }


# ---------------------------------------------------------------------------------------------
# verification
# ---------------------------------------------------------------------------------------------

def check_parity(policy: DeployedPolicy, exported: Callable[[np.ndarray], np.ndarray], obs: np.ndarray) -> float:
    """Max |exported(obs) - policy(obs)| over a batch of observations (B, n); raise ExportError past 1e-5."""
    with torch.no_grad():
        expected = policy(torch.from_numpy(obs.astype(np.float32))).numpy()
    got = exported(obs.astype(np.float32))
    if got.shape != expected.shape:
        raise ExportError(f"the exported file returns shape {got.shape}, the policy {expected.shape}")
    diff = float(np.max(np.abs(got - expected)))
    if not diff <= PARITY_TOLERANCE:
        raise ExportError(f"the exported file differs from the torch policy by {diff:.3g} "
                          f"(> {PARITY_TOLERANCE:g}) on {len(obs)} observations")
    return diff


def _random_observations(policy: DeployedPolicy, n: int, seed: int = 0) -> np.ndarray:
    """Observations around the training statistics: mean + std * N(0, 1), widened x3 for half of them."""
    gen = torch.Generator().manual_seed(seed)
    width = policy.obs_mean.shape[0] - policy.skill.shape[0]
    noise = torch.randn(n, width, generator=gen)
    noise[n // 2:] *= 3.0
    return (policy.obs_mean[:width] + policy.obs_std[:width] * noise).numpy()


def _verify(policy: DeployedPolicy, exported, z_run: list[float], fixed: bool, run_dir: Path, checkpoint: Path,
            course: Course, skill_dim: int, episode_length_s: float | None, device: str) -> dict:
    """Closed loop in C MuJoCo with the exported file, the Warp evaluation beside it, then parity."""
    from sdax.env import make_env

    seen: list[np.ndarray] = []

    def policy_fn(obs: np.ndarray) -> np.ndarray:
        x = obs[:mjc.OBS_BASE] if fixed else obs
        seen.append(x)
        return exported(x[None])[0]

    env_cfg = EnvConfig()
    max_steps = None if episode_length_s is None else int(round(episode_length_s / env_cfg.dt))
    mujoco_result = mjc.run_policy_episode(policy_fn, course, z_run, max_steps=max_steps)

    overrides = {"evaluation": True, "skill_dim": skill_dim}
    if episode_length_s is not None:
        overrides["episode_length_s"] = episode_length_s
    env = make_env(course, 1, device, 0, **overrides)
    _, learner, _, _ = load_policy(run_dir, str(checkpoint), env)
    skills = torch.tensor([z_run], dtype=torch.float32, device=env.device).reshape(1, skill_dim)
    res = run_episodes(env, learner.actor, learner.normalizer, skills)
    warp_result = {"obstacles_passed": int(res["passed"][0]), "final_x": float(res["final_x"][0]),
                   "cause": "+".join(cause_names(int(res["cause"][0]))) or "none"}

    obs = np.concatenate([_random_observations(policy, PARITY_SAMPLES), np.stack(seen)])
    diff = check_parity(policy, exported, obs)
    return {"max_abs_diff": diff, "samples": len(obs), "tolerance": PARITY_TOLERANCE, "skill": z_run,
            "mujoco": mujoco_result, "warp": warp_result,
            "note": "C MuJoCo (float64, spawn y 0) vs MuJoCo Warp (float32, spawn y ~ U[-0.05, 0.05]) "
                    "physics; they drift apart, so the counts need not agree"}


def _verification_skill(run_dir: Path, skill_dim: int) -> list[float]:
    """The z that `--skill input` exports are verified with: the best evaluated one, else 0 (the prior's mean)."""
    if skill_dim == 0:
        return []
    try:
        return _best_skill(run_dir, skill_dim)[0]
    except ConfigError:
        return [0.0] * skill_dim


# ---------------------------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------------------------

def _check_run_folder(run_dir: Path) -> None:
    if not run_dir.is_dir():
        raise CheckpointError(f"{run_dir}: no such run folder")
    config = run_dir / "config.json"
    if not config.is_file():
        raise CheckpointError(f"{run_dir} is not a run folder (no config.json)")
    read_config_json(config)


def run_export(run_dir: str | Path, fmt: str = "onnx", skill: str = "best", out: str | Path | None = None,
               checkpoint: str | Path | None = None, verify: bool = False, *, episode_length_s: float | None = None,
               device: str = "cpu") -> dict:
    """Export a run's policy to FILE (+ FILE.json), written atomically; nothing is replaced on failure.

    fmt: 'onnx' or 'torchscript'. skill: 'best' (z of the newest eval_*.json), 'input' (z is part of the
    input) or k comma-separated numbers. out: FILE (default RUN/export/policy_<iteration>_<mode>.<ext>).
    verify: parity check + closed-loop C MuJoCo vs MuJoCo Warp run (episode_length_s caps both episodes;
    device is where the Warp evaluation runs). Returns the metadata, plus `verify` results when asked.
    """
    run_dir = Path(run_dir)
    if fmt not in FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; available: {', '.join(FORMATS)}")
    if episode_length_s is not None and not episode_length_s > 0:
        raise ConfigError(f"--episode-length must be > 0, got {episode_length_s}")
    _check_run_folder(run_dir)
    tcfg = load_run_config(run_dir)
    skill_dim = tcfg.skill.skill_dim
    z, skill_source = resolve_skill(skill, run_dir, skill_dim)
    course = load_course(tcfg.course)
    _, learner, state, ckpt = load_policy(run_dir, str(checkpoint) if checkpoint else None,
                                          _PolicyShapes(course, skill_dim))
    iteration = int(state.get("iteration", 0))
    policy = DeployedPolicy(learner.actor, learner.normalizer, None if z is None else torch.tensor(z)).eval()

    mode = "skill_input" if z is None else "fixed_skill"
    target = Path(out) if out else run_dir / "export" / f"policy_{iteration:06d}_{mode}{FORMATS[fmt]}"
    meta_path = target.with_name(target.name + ".json")
    if target.is_dir():
        raise ConfigError(f"--out {target} is a folder; give a file name")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp, meta_tmp = target.with_name(target.name + ".tmp"), meta_path.with_name(meta_path.name + ".tmp")
    meta = _metadata(target, fmt, policy, z, skill_source, course, skill_dim, ckpt, iteration, run_dir)
    try:
        _write_model(policy, fmt, tmp)
        if verify:
            z_run = z if z is not None else _verification_skill(run_dir, skill_dim)
            meta["verify"] = _verify(policy, load_exported(tmp, fmt), z_run, z is not None, run_dir, ckpt,
                                     course, skill_dim, episode_length_s, device)
        _write_json(meta_tmp, meta)
        os.replace(tmp, target)
        os.replace(meta_tmp, meta_path)
    finally:
        for leftover in (tmp, meta_tmp):
            leftover.unlink(missing_ok=True)
    return {**meta, "path": str(target), "metadata_path": str(meta_path)}
