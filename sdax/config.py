"""Learner configuration: frozen dataclasses, presets, validation, `--set` overrides, JSON round trip.

Each field carries a docstring right under it (read by `field_docs`, shown by `--help`). Defaults follow the
paper's hyperparameter table (Appendix, "Hyperparameters of our method") unless a docstring says otherwise.
"""

from __future__ import annotations

import ast
import inspect
import json
import math
import textwrap
import types
import typing
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any

SKILL_METHOD_NAMES = ("metra", "diayn", "rnd", "none")
"""Skill modules known to `sdax.skills.SKILL_METHODS` (kept here so config validation needs no torch)."""

ACTIVATIONS = ("elu", "relu", "tanh", "selu", "leaky_relu")
MEAN_ACTIVATIONS = ("none", "tanh")
DIVERSITY_WEIGHT_MODES = ("learned", "fixed")
DIVERSITY_WEIGHT_ESTIMATORS = ("paper", "split")


class ConfigError(ValueError):
    """A user mistake in the configuration; the message is one line: what, where, what is allowed."""


@dataclass(frozen=True)
class PPOConfig:
    learning_rate: float = 5e-4
    """Adam step size of actor and both critics; also the alpha of Eq. 3."""
    clip: float = 0.2
    """PPO ratio clip threshold (also clips the value change when `clipped_value_loss`)."""
    epochs: int = 5
    """Passes over the rollout per iteration."""
    minibatches: int = 4
    """Minibatches per pass; num_envs * horizon must be divisible by it."""
    gae_lambda: float = 0.95
    """GAE lambda (not the diversity weight)."""
    gamma: float = 0.99
    """Discount factor."""
    horizon: int = 24
    """Environment steps per world per iteration."""
    entropy_coef: float = 0.001
    """Weight of the policy entropy bonus."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip over actor + critics."""
    value_coef: float = 1.0
    """Weight of (task value loss + diversity value loss)."""
    clipped_value_loss: bool = True
    """Clip the value change to +-clip around the rollout value, as rsl_rl does."""
    init_noise_std: float = 1.0
    """Initial action standard deviation (state-independent, learned as log-std)."""
    min_std: float = 0.2
    """Floor of the action standard deviation, applied after every update (the authors' clip_min_std; 0: none)."""
    desired_kl: float | None = None
    """Target KL for rsl_rl's adaptive learning rate; None keeps the learning rate fixed."""


@dataclass(frozen=True)
class NetworkConfig:
    actor_hidden: tuple[int, ...] = (512, 256, 128)
    """Hidden widths of the Gaussian actor MLP."""
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    """Hidden widths of the task critic and of the diversity critic."""
    activation: str = "elu"
    """Activation of actor and critics."""
    actor_mean_activation: str = "tanh"
    """Squashing of the action means: 'tanh' (the authors' code) or 'none'."""
    phi_hidden: tuple[int, ...] = (256, 256, 256)
    """Hidden widths of METRA's phi (also DIAYN's discriminator and RND's networks)."""
    phi_activation: str = "relu"
    """Activation of the skill-module networks."""
    normalize_obs: bool = True
    """Feed actor and critics observations standardized by running statistics."""


@dataclass(frozen=True)
class SkillConfig:
    method: str = "metra"
    """Diversity reward module: 'metra', 'diayn', 'rnd' or 'none'."""
    skill_dim: int = 1
    """Width of z ~ N(0, I); must equal the env's skill slice."""
    metra_dual_init: float = 30.0
    """Initial METRA Lagrange multiplier kappa (metra_dual)."""
    metra_epsilon: float = 1e-3
    """METRA slack epsilon in min(epsilon, 1 - ||phi(s) - phi(s')||^2)."""
    phi_learning_rate: float = 5e-4
    """Adam step size of phi / the DIAYN discriminator / the RND predictor."""
    dual_learning_rate: float = 5e-4
    """Adam step size of log(metra_dual)."""
    epochs: int = 5
    """Passes over the rollout for the skill-module update."""
    minibatches: int = 4
    """Minibatches per pass of the skill-module update."""
    reward_scale: float | None = None
    """Multiplier of the raw intrinsic reward; None takes course.diversity_reward_scale[method]."""
    extra_dims: tuple[int, ...] = ()
    """Observation indices read by the skill module in addition to course.diversity_dims."""
    rnd_embedding_dim: int = 16
    """Output width of RND's target and predictor networks."""


@dataclass(frozen=True)
class DiversityWeightConfig:
    mode: str = "learned"
    """'learned' (bi-level update, Eq. 3) or 'fixed'."""
    value: float | None = None
    """Initial (learned) or constant (fixed) diversity weight; None takes course.diversity_weight_init."""
    beta: float = 40.0
    """Meta step scale: weight += beta * alpha * <g_task, g_div>. 40 * 5e-4 = 0.02 per iteration, the
    authors' 0.001 per minibatch times 20 minibatches."""
    max: float | None = None
    """Upper clip of the diversity weight; None takes course.diversity_weight_max."""
    estimator: str = "split"
    """'split' (default): g_task on one half of the rollout times g_div on the other (alternate samples,
    i.e. alternate worlds when the world count is even; both ways, averaged), which drops the same-sample
    term (1/N^2) sum_i A_task,i A_div,i |grad log pi_i|^2 that biases the same-sample estimate by O(1/N);
    the authors' code, too, multiplies gradients of different minibatches. 'paper': <g_task, g_div> with
    both gradients on the same samples, as Eq. 3 is written."""


@dataclass(frozen=True)
class TrainConfig:
    course: str = "leap"
    """Course name handed to sdax.env.make_env."""
    method: str = "metra"
    """Preset the run was built from: metra, diayn, rnd, task-only, div-only (see `preset`)."""
    num_envs: int = 4096
    """Parallel simulated worlds."""
    iterations: int = 10000
    """Total PPO iterations (a resumed run continues up to this number)."""
    seed: int = 1
    """Seed of torch, numpy, python and the env."""
    device: str = "auto"
    """'auto' (cuda when available), 'cpu', 'cuda' or 'cuda:N'."""
    out_dir: str = "runs"
    """Folder that receives one sub-folder per run."""
    run_name: str | None = None
    """Run folder name; None = '<time>_<course>_<method>_s<seed>'."""
    checkpoint_every: int = 500
    """Save a checkpoint every this many iterations (0 = only at the end and on interrupt)."""
    log_every: int = 1
    """Print the status line every this many iterations (metrics are recorded every iteration)."""
    eval_every: int = 500
    """Every this many iterations, evaluate the policy under `sdax evaluate-skills`' protocol (one repeat of
    `eval_skills` skills, in a separate env) into eval_ITERATION.json and the metrics' eval/ keys (0 = never).
    Runs whose env `run_train` makes itself (every CLI run); an env passed in is not evaluated."""
    eval_skills: int = 100
    """Skills of each evaluation during training."""
    eval_episode_s: float | None = None
    """Episode length of the evaluations during training (default: the course's, as `sdax evaluate-skills`)."""
    domain_rand: bool = False
    """Per-world dynamics and spawn randomization (paper's DR table); `sdax finetune --domain-rand`."""
    obs_noise: bool = False
    """The paper's uniform observation noise; `sdax finetune --obs-noise`."""
    init_from: str | None = None
    """Checkpoint whose learner (networks, optimizers, skill module, weight) a new run starts from."""
    task_reward_scale: float = 1.0
    """Multiplier of the env's task reward (0 for the div-only baseline)."""
    cuda_graphs: bool = True
    """On CUDA, replay each PPO and METRA minibatch step as one captured graph (sdax.graphs); eager on CPU.
    H100, 4096 envs: 416 k env steps/s against 306 k eager (docs/benchmarks.md); tests/test_gpu.py checks it."""
    rollout_graph: bool = False
    """On CUDA, record the rollout's control steps (policy, env step, statistics, skill resampling) once as
    one CUDA graph and replay it every iteration (sdax.graphs.CapturedRollout); eager on CPU. Off until a GPU
    measurement shows it helps."""
    tf32: bool = True
    """On CUDA, let float32 matrix products use TF32 tensor cores (10-bit mantissa inputs, float32 sums):
    519 k env steps/s with cuda_graphs on an H100, and the leap run of docs/results.md learned with it."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters."""
    network: NetworkConfig = field(default_factory=NetworkConfig)
    """Network shapes."""
    skill: SkillConfig = field(default_factory=SkillConfig)
    """Skill-discovery module."""
    diversity_weight: DiversityWeightConfig = field(default_factory=DiversityWeightConfig)
    """The paper's balancing parameter lambda."""

    @property
    def batch_size(self) -> int:
        """Transitions per iteration."""
        return self.num_envs * self.ppo.horizon

    @property
    def minibatch_size(self) -> int:
        """Transitions per PPO minibatch."""
        return self.batch_size // self.ppo.minibatches

    def validate(self) -> TrainConfig:
        """Check ranges and divisibility; raise ConfigError with a one-line message. Returns self."""
        _validate(self)
        return self


# ----------------------------------------------------------------------------------------------------------
# Presets (`--method`)


def _metra(cfg: TrainConfig) -> TrainConfig:
    return replace(cfg, skill=replace(cfg.skill, method="metra"),
                   diversity_weight=replace(cfg.diversity_weight, mode="learned"))


def _diayn(cfg: TrainConfig) -> TrainConfig:
    return replace(cfg, skill=replace(cfg.skill, method="diayn"),
                   diversity_weight=replace(cfg.diversity_weight, mode="learned"))


def _rnd(cfg: TrainConfig) -> TrainConfig:
    # The authors' RND baseline mixes in the exploration bonus with a constant weight of 1.
    return replace(cfg, skill=replace(cfg.skill, method="rnd"),
                   diversity_weight=replace(cfg.diversity_weight, mode="fixed", value=1.0))


def _task_only(cfg: TrainConfig) -> TrainConfig:
    return replace(cfg, skill=replace(cfg.skill, method="none"),
                   diversity_weight=replace(cfg.diversity_weight, mode="fixed", value=0.0))


def _div_only(cfg: TrainConfig) -> TrainConfig:
    # Paper, Sec. 4.1: the div-only agent also sees base x (obs index 0) in its skill input.
    return replace(cfg, task_reward_scale=0.0,
                   skill=replace(cfg.skill, method="metra", extra_dims=(0,)),
                   diversity_weight=replace(cfg.diversity_weight, mode="fixed"))


PRESETS = {"metra": _metra, "diayn": _diayn, "rnd": _rnd, "task-only": _task_only, "div-only": _div_only}
"""`--method` name -> function that sets the fields of that baseline on a TrainConfig."""


def preset(method: str = "metra", **fields_: Any) -> TrainConfig:
    """TrainConfig of one `--method` preset; keyword arguments set top-level fields first."""
    if method not in PRESETS:
        raise ConfigError(f"unknown method {method!r}; available: {', '.join(PRESETS)}")
    return PRESETS[method](TrainConfig(method=method, **fields_))


# ----------------------------------------------------------------------------------------------------------
# Validation


def _finite(name: str, value: float, *, low: float | None = None, strict: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if strict else value >= low
    if not ok:
        bound = "" if low is None else f" {'>' if strict else '>='} {low:g}"
        raise ConfigError(f"{name} must be a finite number{bound}, got {value!r}")


def _positive_int(name: str, value: int, *, allow_zero: bool = False) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < (0 if allow_zero else 1):
        raise ConfigError(f"{name} must be an integer {'>= 0' if allow_zero else '>= 1'}, got {value!r}")


def _choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"{name} must be one of {', '.join(allowed)}; got {value!r}")


def _validate(cfg: TrainConfig) -> None:
    _choice("method", cfg.method, tuple(PRESETS))
    if not cfg.course:
        raise ConfigError("course must be a non-empty name")
    _positive_int("num_envs", cfg.num_envs)
    _positive_int("iterations", cfg.iterations)
    _positive_int("seed", cfg.seed, allow_zero=True)
    if cfg.device != "auto" and cfg.device != "cpu" and not (
        cfg.device == "cuda" or (cfg.device.startswith("cuda:") and cfg.device[5:].isdigit())
    ):
        raise ConfigError(f"device must be auto, cpu, cuda or cuda:N; got {cfg.device!r}")
    _positive_int("checkpoint_every", cfg.checkpoint_every, allow_zero=True)
    _positive_int("log_every", cfg.log_every)
    _positive_int("eval_every", cfg.eval_every, allow_zero=True)
    _positive_int("eval_skills", cfg.eval_skills)
    if cfg.eval_episode_s is not None:
        _finite("eval_episode_s", cfg.eval_episode_s, low=0.0, strict=True)
    _finite("task_reward_scale", cfg.task_reward_scale, low=0.0)

    p = cfg.ppo
    _finite("ppo.learning_rate", p.learning_rate, low=0.0, strict=True)
    _finite("ppo.clip", p.clip, low=0.0, strict=True)
    _positive_int("ppo.epochs", p.epochs)
    _positive_int("ppo.minibatches", p.minibatches)
    _positive_int("ppo.horizon", p.horizon)
    for name, value in (("ppo.gamma", p.gamma), ("ppo.gae_lambda", p.gae_lambda)):
        _finite(name, value, low=0.0)
        if value > 1.0:
            raise ConfigError(f"{name} must lie in [0, 1], got {value!r}")
    _finite("ppo.entropy_coef", p.entropy_coef, low=0.0)
    _finite("ppo.max_grad_norm", p.max_grad_norm, low=0.0, strict=True)
    _finite("ppo.value_coef", p.value_coef, low=0.0)
    _finite("ppo.init_noise_std", p.init_noise_std, low=0.0, strict=True)
    _finite("ppo.min_std", p.min_std, low=0.0)
    if p.desired_kl is not None:
        _finite("ppo.desired_kl", p.desired_kl, low=0.0, strict=True)
    if cfg.batch_size % p.minibatches:
        raise ConfigError(
            f"num_envs * ppo.horizon = {cfg.num_envs} * {p.horizon} = {cfg.batch_size} "
            f"is not divisible by ppo.minibatches = {p.minibatches}"
        )

    n = cfg.network
    for name in ("actor_hidden", "critic_hidden", "phi_hidden"):
        widths = getattr(n, name)
        if not all(isinstance(w, int) and not isinstance(w, bool) and w > 0 for w in widths):
            raise ConfigError(f"network.{name} must be positive integers, got {widths!r}")
    _choice("network.activation", n.activation, ACTIVATIONS)
    _choice("network.phi_activation", n.phi_activation, ACTIVATIONS)
    _choice("network.actor_mean_activation", n.actor_mean_activation, MEAN_ACTIVATIONS)

    s = cfg.skill
    _choice("skill.method", s.method, SKILL_METHOD_NAMES)
    _positive_int("skill.skill_dim", s.skill_dim)
    _finite("skill.metra_dual_init", s.metra_dual_init, low=0.0, strict=True)
    _finite("skill.metra_epsilon", s.metra_epsilon, low=0.0, strict=True)
    _finite("skill.phi_learning_rate", s.phi_learning_rate, low=0.0, strict=True)
    _finite("skill.dual_learning_rate", s.dual_learning_rate, low=0.0, strict=True)
    _positive_int("skill.epochs", s.epochs)
    _positive_int("skill.minibatches", s.minibatches)
    _positive_int("skill.rnd_embedding_dim", s.rnd_embedding_dim)
    if s.reward_scale is not None:
        _finite("skill.reward_scale", s.reward_scale, low=0.0)
    if not all(isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in s.extra_dims):
        raise ConfigError(f"skill.extra_dims must be observation indices >= 0, got {s.extra_dims!r}")
    if cfg.batch_size % s.minibatches:
        raise ConfigError(
            f"num_envs * ppo.horizon = {cfg.batch_size} is not divisible by "
            f"skill.minibatches = {s.minibatches}"
        )

    w = cfg.diversity_weight
    _choice("diversity_weight.mode", w.mode, DIVERSITY_WEIGHT_MODES)
    _choice("diversity_weight.estimator", w.estimator, DIVERSITY_WEIGHT_ESTIMATORS)
    if w.value is not None:
        _finite("diversity_weight.value", w.value, low=0.0)
    if w.max is not None:
        _finite("diversity_weight.max", w.max, low=0.0)
    _finite("diversity_weight.beta", w.beta, low=0.0)
    if w.value is not None and w.max is not None and w.mode == "learned" and w.value > w.max:
        raise ConfigError(f"diversity_weight.value = {w.value!r} exceeds diversity_weight.max = {w.max!r}")


# ----------------------------------------------------------------------------------------------------------
# Overrides, JSON round trip, field docs


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _parse_value(key: str, text: str, tp: Any) -> Any:
    """Parse `text` as a value of type `tp`: int, float, bool, str, X | None or tuple[int, ...]."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if text.strip().lower() in ("none", "null"):
            return None
        return _parse_value(key, text, inner[0])
    raw = text.strip()
    try:
        if tp is bool:
            if raw.lower() in ("true", "1", "yes", "on"):
                return True
            if raw.lower() in ("false", "0", "no", "off"):
                return False
            raise ValueError
        if tp is int:
            return int(raw)
        if tp is float:
            return float(raw)
        if tp is str:
            return raw
        if origin is tuple:
            body = raw.strip("()[] ")
            return tuple(int(x) for x in body.split(",") if x.strip()) if body else ()
    except ValueError:
        pass
    raise ConfigError(f"bad value for {key}: {text!r} is not a valid {_type_name(tp)}")


def apply_overrides(cfg: Any, overrides: list[str] | tuple[str, ...]) -> Any:
    """Return a copy of `cfg` with `dotted.key=value` overrides applied (values parsed by field type)."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key=value, e.g. ppo.learning_rate=3e-4")
        key, text = item.split("=", 1)
        cfg = _set(cfg, key.strip(), key.strip().split("."), text)
    return cfg


def _set(node: Any, full_key: str, path: list[str], text: str) -> Any:
    names = [f.name for f in fields(node)]
    head = path[0]
    if head not in names:
        where = full_key[: -len(".".join(path))].rstrip(".") or "the config"
        raise ConfigError(f"unknown key {full_key!r}: {where} has {', '.join(names)}")
    current = getattr(node, head)
    if is_dataclass(current):
        if len(path) == 1:
            sub = ", ".join(f.name for f in fields(current))
            raise ConfigError(f"{full_key!r} is a section; set one of its keys: {sub}")
        return replace(node, **{head: _set(current, full_key, path[1:], text)})
    if len(path) > 1:
        raise ConfigError(f"unknown key {full_key!r}: {head} is a value, not a section")
    return replace(node, **{head: _parse_value(full_key, text, _field_types(type(node))[head])})


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain JSON-ready dict of a (nested) config dataclass."""
    return {f.name: (to_dict(v) if is_dataclass(v := getattr(cfg, f.name)) else
                     list(v) if isinstance(v, tuple) else v) for f in fields(cfg)}


def read_config_json(path: str | Path) -> dict[str, Any]:
    """A run folder's config.json as a dict; ConfigError (one line) when it is not a JSON object."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path} is unreadable (half-written run folder?): {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


def from_dict(data: dict[str, Any], cls: type = TrainConfig) -> Any:
    """Inverse of `to_dict`; unknown keys raise ConfigError, missing keys keep their defaults."""
    if not isinstance(data, dict):
        raise ConfigError(f"{cls.__name__} must be read from a JSON object, got {type(data).__name__}")
    hints = _field_types(cls)
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"unknown key {unknown[0]!r} in {cls.__name__}; it has {', '.join(sorted(names))}")
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        if is_dataclass(tp):
            value = from_dict(value, tp)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


def field_docs(cls: type) -> dict[str, str]:
    """Field name -> the docstring written under it (for --help)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs
