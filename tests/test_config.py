"""Config: validation messages, `--set` overrides, JSON round trip, field docs."""

import json
from dataclasses import fields, replace

import pytest

from sdax.config import (
    PRESETS,
    SKILL_METHOD_NAMES,
    ConfigError,
    DiversityWeightConfig,
    NetworkConfig,
    PPOConfig,
    SkillConfig,
    TrainConfig,
    apply_overrides,
    field_docs,
    from_dict,
    preset,
    to_dict,
)


def test_defaults_match_the_paper_table():
    cfg = TrainConfig().validate()
    assert (cfg.ppo.learning_rate, cfg.ppo.clip, cfg.ppo.epochs, cfg.ppo.minibatches) == (5e-4, 0.2, 5, 4)
    assert (cfg.ppo.gae_lambda, cfg.ppo.gamma) == (0.95, 0.99)
    assert (cfg.ppo.horizon, cfg.ppo.entropy_coef) == (24, 0.001)
    assert cfg.network.actor_hidden == cfg.network.critic_hidden == (512, 256, 128)
    assert cfg.network.phi_hidden == (256, 256, 256) and cfg.network.phi_activation == "relu"
    assert cfg.skill.metra_dual_init == 30.0 and cfg.skill.metra_epsilon == 1e-3
    assert cfg.batch_size == 4096 * 24 and cfg.minibatch_size == 4096 * 24 // 4


@pytest.mark.parametrize(
    "change, fragment",
    [
        (dict(method="sac"), "method must be one of"),
        (dict(iterations=0), "iterations"),
        (dict(num_envs=-3), "num_envs"),
        (dict(num_envs=5, ppo=PPOConfig(horizon=3, minibatches=4)), "not divisible by ppo.minibatches"),
        (dict(diversity_weight=DiversityWeightConfig(value=-1.0)), "diversity_weight.value"),
        (dict(diversity_weight=DiversityWeightConfig(value=float("nan"))), "diversity_weight.value"),
        (dict(diversity_weight=DiversityWeightConfig(max=float("inf"))), "diversity_weight.max"),
        (dict(diversity_weight=DiversityWeightConfig(mode="adaptive")), "diversity_weight.mode"),
        (dict(skill=SkillConfig(method="vic")), "skill.method"),
        (dict(ppo=PPOConfig(learning_rate=0.0)), "ppo.learning_rate"),
        (dict(ppo=PPOConfig(gamma=1.5)), "ppo.gamma"),
        (dict(network=NetworkConfig(actor_hidden=(64, 0))), "network.actor_hidden"),
        (dict(device="tpu"), "device"),
        (dict(task_reward_scale=-1.0), "task_reward_scale"),
    ],
)
def test_validation_errors_are_one_line(change, fragment):
    with pytest.raises(ConfigError) as info:
        replace(TrainConfig(), **change).validate()
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


def test_presets():
    assert set(PRESETS) == {"metra", "diayn", "rnd", "task-only", "div-only"}
    assert preset("metra").skill.method == "metra" and preset("metra").diversity_weight.mode == "learned"
    assert preset("diayn").skill.method == "diayn" and preset("diayn").diversity_weight.mode == "learned"
    task_only = preset("task-only")
    assert task_only.skill.method == "none"
    assert (task_only.diversity_weight.mode, task_only.diversity_weight.value) == ("fixed", 0.0)
    div_only = preset("div-only")
    assert div_only.task_reward_scale == 0.0 and div_only.skill.extra_dims == (0,)
    assert div_only.diversity_weight.mode == "fixed"
    for name in PRESETS:
        preset(name).validate()
        assert preset(name).skill.method in SKILL_METHOD_NAMES
    with pytest.raises(ConfigError, match="available: metra"):
        preset("ppo")


def test_apply_overrides_parses_by_field_type():
    cfg = apply_overrides(TrainConfig(), [
        "ppo.learning_rate=3e-4", "ppo.epochs=3", "ppo.clipped_value_loss=false", "ppo.desired_kl=0.01",
        "network.actor_hidden=64,32", "diversity_weight.value=none", "diversity_weight.max=5", "seed=7",
        "course=crawl", "skill.extra_dims=[0, 2]",
    ])
    assert cfg.ppo.learning_rate == 3e-4 and isinstance(cfg.ppo.learning_rate, float)
    assert cfg.ppo.epochs == 3 and isinstance(cfg.ppo.epochs, int)
    assert cfg.ppo.clipped_value_loss is False
    assert cfg.ppo.desired_kl == 0.01
    assert cfg.network.actor_hidden == (64, 32)
    assert cfg.diversity_weight.value is None and cfg.diversity_weight.max == 5.0
    assert cfg.seed == 7 and cfg.course == "crawl" and cfg.skill.extra_dims == (0, 2)
    assert TrainConfig().ppo.learning_rate == 5e-4  # the original is untouched (frozen copies)


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("ppo.lr=1e-3", "unknown key 'ppo.lr': ppo has learning_rate, clip"),
        ("optimizer.lr=1", "unknown key 'optimizer.lr': the config has course, method"),
        ("ppo=3", "'ppo' is a section; set one of its keys: learning_rate"),
        ("ppo.epochs=five", "bad value for ppo.epochs: 'five' is not a valid int"),
        ("ppo.clipped_value_loss=maybe", "bad value for ppo.clipped_value_loss"),
        ("seed", "must look like key=value"),
        ("seed.x=1", "seed is a value, not a section"),
    ],
)
def test_apply_overrides_rejects_bad_input(override, fragment):
    with pytest.raises(ConfigError) as info:
        apply_overrides(TrainConfig(), [override])
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_json_round_trip():
    cfg = apply_overrides(preset("div-only"), ["network.phi_hidden=8,8", "ppo.desired_kl=0.02"])
    text = json.dumps(to_dict(cfg))
    assert from_dict(json.loads(text)) == cfg
    data = to_dict(cfg)
    data["ppo"]["bogus"] = 1
    with pytest.raises(ConfigError, match="unknown key 'bogus' in PPOConfig"):
        from_dict(data)


@pytest.mark.parametrize("cls", [PPOConfig, NetworkConfig, SkillConfig, DiversityWeightConfig, TrainConfig])
def test_every_field_has_a_docstring(cls):
    docs = field_docs(cls)
    missing = [f.name for f in fields(cls) if not docs.get(f.name)]
    assert missing == []
