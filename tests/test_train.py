"""run_train on the pure-torch toy env: checkpoints, exact resume, signal handling, a learning test."""

import json
import os
import signal
from types import SimpleNamespace

import pytest
import torch

from sdax.checkpoint import latest_checkpoint, load_checkpoint
from sdax.config import ConfigError, apply_overrides, from_dict, preset
from sdax.networks import GaussianActor
from sdax.storage import RolloutStorage
from sdax.toy_env import ToyEnv
from sdax.train import Carry, _check_resumable, _EpisodeStats, load_run_config, run_train

TINY = ["network.actor_hidden=32,32", "network.critic_hidden=32,32", "network.phi_hidden=32,32",
        "skill.epochs=2", "skill.minibatches=2"]


def _cfg(tmp_path, method="metra", iterations=2, num_envs=16, extra=()):
    cfg = preset(method, num_envs=num_envs, iterations=iterations, out_dir=str(tmp_path), device="cpu",
                 checkpoint_every=0, seed=3)
    return apply_overrides(cfg, [*TINY, "ppo.horizon=8", "ppo.epochs=2", *extra])


def _env(num_envs=16, seed=3):
    return ToyEnv(num_envs=num_envs, seed=seed, max_episode_steps=10)


def _metrics(run_dir):
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_two_iterations_write_a_loadable_checkpoint(tmp_path):
    run_dir = run_train(_cfg(tmp_path), env=_env())
    state = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))
    assert state["iteration"] == 2
    cfg = from_dict(state["config"])
    assert cfg == load_run_config(run_dir)
    assert cfg.diversity_weight.value == 1.0 and cfg.skill.reward_scale == 0.1  # resolved from the course
    actor = GaussianActor(6, 4, cfg.network.actor_hidden, mean_activation=cfg.network.actor_mean_activation)
    actor.load_state_dict(state["actor"])
    metrics = _metrics(run_dir)
    assert [m["iteration"] for m in metrics] == [1, 2]
    for key in ("charts/steps_per_s", "losses/surrogate", "reward/task_return", "reward/lin_vel",
                "skills/metra_dual", "diversity/weight", "diversity/grad_cosine", "charts/obstacles_passed"):
        assert key in metrics[-1]
    phases = [metrics[-1][f"charts/time_{k}_s"] for k in ("rollout", "advantages", "ppo", "skill", "weight")]
    whole = metrics[-1]["charts/rollout_time_s"] + metrics[-1]["charts/update_time_s"]
    assert all(t >= 0 for t in phases) and 0.9 * whole <= sum(phases) <= whole  # the phases tile the iteration
    info = json.loads((run_dir / "run_info.json").read_text())
    assert info["versions"]["torch"] == torch.__version__ and "git_commit" in info
    assert list(run_dir.glob("events.out.tfevents.*"))


def _all_tensors(state):
    out = {}
    for section in ("actor", "task_critic", "div_critic", "normalizer", "ppo", "skill_method",
                    "diversity_weight", "carry", "env"):
        _flatten_tensors(state[section], section, out)
    return out


def _flatten_tensors(value, prefix, out):
    if isinstance(value, torch.Tensor):
        out[prefix] = value
    elif isinstance(value, dict):
        for k, v in value.items():
            _flatten_tensors(v, f"{prefix}.{k}", out)
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            _flatten_tensors(v, f"{prefix}.{i}", out)
    elif isinstance(value, int | float):
        out[prefix] = torch.tensor(value)


@pytest.mark.parametrize("method", ["metra", "diayn"])
def test_resume_is_bit_exact(tmp_path, method):
    straight = run_train(_cfg(tmp_path / "a", method, iterations=2), env=_env())
    half = run_train(_cfg(tmp_path / "b", method, iterations=1), env=_env())
    resumed = run_train(_cfg(tmp_path / "b", method, iterations=2), env=_env(seed=99), resume_dir=half)
    assert resumed == half
    a = load_checkpoint(latest_checkpoint(straight / "checkpoints"))
    b = load_checkpoint(latest_checkpoint(resumed / "checkpoints"))
    one = load_checkpoint(half / "checkpoints" / "ckpt_000001.pt")
    ta, tb, t1 = _all_tensors(a), _all_tensors(b), _all_tensors(one)
    assert ta.keys() == tb.keys() and len(ta) > 20
    different = [k for k in ta if not torch.equal(ta[k], tb[k])]
    assert different == []
    assert a["diversity_weight"]["value"].item() == b["diversity_weight"]["value"].item()
    assert not torch.equal(ta["actor.log_std"], t1["actor.log_std"])  # iteration 2 did change the policy
    assert [m["iteration"] for m in _metrics(resumed)] == [1, 2]
    assert _metrics(resumed)[-1]["reward/task_per_step"] == _metrics(straight)[-1]["reward/task_per_step"]


def test_wall_clock_counts_on_across_a_resume(tmp_path):
    """charts/wall_time_s: the run's wall clock, carried in the checkpoint; unknown (not logged, not restarted
    at 0) after resuming from a checkpoint that did not keep it."""
    half = run_train(_cfg(tmp_path, iterations=1), env=_env())
    saved = load_checkpoint(half / "checkpoints" / "ckpt_000001.pt")["wall_time_s"]
    assert 0 < _metrics(half)[0]["charts/wall_time_s"] <= saved
    run_train(_cfg(tmp_path, iterations=2), env=_env(), resume_dir=half)
    assert _metrics(half)[1]["charts/wall_time_s"] > saved
    path = half / "checkpoints" / "ckpt_000002.pt"
    older = load_checkpoint(path)
    del older["wall_time_s"]
    torch.save(older, path)
    run_train(_cfg(tmp_path, iterations=3), env=_env(), resume_dir=half)
    assert "charts/wall_time_s" not in _metrics(half)[2]
    assert load_checkpoint(half / "checkpoints" / "ckpt_000003.pt")["wall_time_s"] is None


def test_resume_rejects_a_different_config(tmp_path):
    half = run_train(_cfg(tmp_path, iterations=1), env=_env())
    with pytest.raises(ConfigError, match="cannot resume: ppo.learning_rate"):
        run_train(_cfg(tmp_path, iterations=2, extra=["ppo.learning_rate=1e-3"]), env=_env(), resume_dir=half)


def test_resume_takes_a_renamed_course_only_under_its_old_name():
    """leap became leap_x and leap_nox became leap: a checkpoint written before then names the old course, its
    config.json the new one; any other pair of names still refuses."""
    def check(now, then):
        _check_resumable(preset(course=now), preset(course=then))

    check("leap_x", "leap")
    check("leap", "leap_nox")
    for now, then in [("leap", "leap_x"), ("leap_x", "leap_nox"), ("climb", "leap")]:
        with pytest.raises(ConfigError, match="cannot resume: course"):
            check(now, then)


class _SignalAt(ToyEnv):
    """Sends SIGTERM to this process at one env step, like a cluster scheduler would."""

    def __init__(self, at_step, **kw):
        super().__init__(**kw)
        self.at_step, self.count = at_step, 0

    def step(self, actions):
        self.count += 1
        if self.count == self.at_step:
            os.kill(os.getpid(), signal.SIGTERM)
        return super().step(actions)


def test_sigterm_finishes_the_iteration_saves_and_returns(tmp_path):
    previous = signal.getsignal(signal.SIGTERM)
    env = _SignalAt(at_step=8 + 3, num_envs=16, seed=3, max_episode_steps=10)  # during iteration 2
    run_dir = run_train(_cfg(tmp_path, iterations=50), env=env)
    assert [m["iteration"] for m in _metrics(run_dir)] == [1, 2]
    assert load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["iteration"] == 2
    assert env.count == 16  # iteration 2 ran to its end, iteration 3 never started
    assert signal.getsignal(signal.SIGTERM) == previous


@pytest.mark.parametrize("method", ["rnd", "task-only", "div-only"])
def test_baseline_presets(tmp_path, method):
    run_dir = run_train(_cfg(tmp_path, method, iterations=2), env=_env())
    last = _metrics(run_dir)[-1]
    cfg = load_run_config(run_dir)
    if method == "task-only":
        assert last["reward/diversity_per_step"] == 0.0 and last["diversity/weight"] == 0.0
    if method == "div-only":
        assert cfg.task_reward_scale == 0.0
        state = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))
        assert state["skill_method"]["phi"]["0.weight"].shape[1] == 2  # base x + the course's dim
        assert last["diversity/weight"] == pytest.approx(1.0)  # fixed at the course's initial value
    if method == "rnd":
        assert last["diversity/weight"] == pytest.approx(1.0) and last["reward/diversity_per_step"] > 0


def test_env_mismatch_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="skill slice"):
        run_train(_cfg(tmp_path, extra=["skill.skill_dim=2"]), env=_env())
    with pytest.raises(ConfigError, match="num_envs = 16 but the env has 8 worlds"):
        run_train(_cfg(tmp_path), env=_env(num_envs=8))


def test_ppo_learns_the_toy_task(tmp_path):
    """Learning test: forward-speed tracking error must drop well below that of the initial policy."""
    torch.manual_seed(0)
    cfg = apply_overrides(_cfg(tmp_path, "task-only", iterations=25, num_envs=64),
                          ["ppo.horizon=24", "ppo.epochs=5", "ppo.learning_rate=1e-3"])
    run_dir = run_train(cfg, env=ToyEnv(num_envs=64, seed=0, max_episode_steps=50))
    metrics = _metrics(run_dir)
    first, last = metrics[0]["reward/lin_vel"], metrics[-1]["reward/lin_vel"]
    assert last > 0.5 * first  # lin_vel = -|vx - command|: the error at least halves
    assert metrics[-1]["reward/task_per_step"] > metrics[0]["reward/task_per_step"] + 0.2


def test_episode_stats_by_hand():
    """Two worlds, three steps: world 0 ends at step 1 and at step 3, world 1 never ends."""
    zeros = torch.zeros(2)
    carry = Carry(torch.zeros(2, 3), torch.zeros(2, 1), zeros.clone(), zeros.clone(), zeros.clone())
    stats = _EpisodeStats(("alive",), torch.device("cpu"))
    storage = RolloutStorage(3, 2, 3, 1, 1, "cpu")
    dones = torch.tensor([[True, False], [False, False], [True, False]])
    task = torch.tensor([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    for t in range(3):
        out = SimpleNamespace(done=dones[t], task_reward=task[t], obstacles_passed=torch.tensor([float(t), 9.0]),
                              reward_terms={"alive": torch.ones(2)})
        stats.add(carry, out)
    storage.dones.copy_(dones)
    storage.div_rewards.copy_(torch.tensor([[0.5, 1.0], [0.25, 1.0], [0.125, 1.0]]))
    stats.add_diversity(carry, storage.div_rewards, storage.dones)
    m = stats.summary(storage)
    assert m["charts/episodes"] == 2
    assert m["reward/task_return"] == pytest.approx((1.0 + (3.0 + 5.0)) / 2)
    assert m["reward/diversity_return"] == pytest.approx((0.5 + (0.25 + 0.125)) / 2)
    assert m["charts/episode_length"] == pytest.approx((1 + 2) / 2)
    assert m["charts/obstacles_passed"] == pytest.approx((0.0 + 2.0) / 2)
    assert m["reward/task_per_step"] == pytest.approx(21.0 / 6) and m["reward/alive"] == pytest.approx(1.0)
    assert carry.episode_task_return.tolist() == [0.0, 12.0] and carry.episode_div_return.tolist() == [0.0, 3.0]
    assert carry.episode_length.tolist() == [0.0, 3.0]
