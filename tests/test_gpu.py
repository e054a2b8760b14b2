"""GPU-only checks (run on the GPU machine: `pytest -m gpu`)."""

import json

import pytest
import torch

from sdax.config import NetworkConfig, PPOConfig, SkillConfig, apply_overrides, preset
from sdax.env import make_env
from sdax.networks import Critic, GaussianActor
from sdax.ppo import PPO
from sdax.skills import make_skill_method
from sdax.storage import Batch
from sdax.train import run_train

pytestmark = [pytest.mark.gpu,
              pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")]


def test_captured_graph_equals_eager_launches():
    """The captured control step writes the same tensors as launching every kernel eagerly.

    The contact solver's atomic sums may round differently from run to run, so the two drift apart by float
    noise. Every continuous quantity is compared closely; the joint-limit term counts joints outside a band,
    and a joint at its edge can fall on either side: one joint for one control step (0.1 x 0.02) in a few
    worlds is allowed there.
    """
    eager = make_env("leap", num_envs=256, device="cuda", seed=7, capture=False)
    graph = make_env("leap", num_envs=256, device="cuda", seed=7, capture=True)
    gen = torch.Generator(device="cuda").manual_seed(0)
    for _ in range(60):
        actions = 0.5 * torch.randn(256, 12, device="cuda", generator=gen)
        a, b = eager.step(actions), graph.step(actions)
        # torch reads what the step wrote: its stream waits for the env stream, no stale buffers
        torch.testing.assert_close(a.obs, b.obs, rtol=1e-4, atol=1e-4)
        assert torch.equal(a.done, b.done)
        count_a, count_b = a.reward_terms["dof_pos_limits"], b.reward_terms["dof_pos_limits"]
        torch.testing.assert_close(a.task_reward - count_a, b.task_reward - count_b, rtol=1e-4, atol=1e-5)
        flipped = (count_a - count_b).abs() > 1e-6
        assert flipped.sum() <= 3 and (count_a - count_b).abs().max() <= 0.002 + 1e-6
    assert graph._graph is not None


def _batch(actor: GaussianActor, n: int, num_obs: int) -> Batch:
    """A rollout-like batch: actions sampled from `actor`, so PPO's ratios start at 1."""
    g = torch.Generator(device="cuda").manual_seed(3)

    def r(*shape):
        return torch.randn(*shape, device="cuda", generator=g)

    obs = r(n, num_obs)
    with torch.no_grad():
        actions, log_probs, means, stds = actor.act(obs)
    return Batch(obs=obs, next_obs=obs + 0.1 * r(n, num_obs), actions=actions, log_probs=log_probs, means=means,
                 stds=stds, task_values=r(n), div_values=r(n), task_returns=r(n), div_returns=r(n),
                 task_advantages=r(n), div_advantages=r(n), skills=r(n, 1), policy_obs=obs)


def test_captured_updates_equal_eager_updates():
    """PPO's and METRA's captured minibatch steps move the parameters as eager steps do (3 updates, 60 steps).

    Capturable Adam keeps its step count on the device and cuBLAS may pick other kernels under capture, so the
    two differ by rounding, which Adam's normalization lifts for parameters whose gradient is near zero. For
    phi that lift is large: two eager updates whose inputs differ by one part in a million already end 53 %
    apart (CPU, 2026-12-15). So a third run, eager, gets phi's inputs (batch.obs) scaled by 1 + 1e-6, and each
    captured gap must be within the larger of 5 % and three times that run's gap; the losses, which do not
    lift rounding, must agree closely. A captured step that read a stale input or kept the weight as a
    constant would miss both by far more.
    """
    def build(graphs: bool):
        torch.manual_seed(0)
        hidden = (512, 256, 128)
        actor, task, div = (GaussianActor(65, 12, hidden).cuda(), Critic(65, hidden).cuda(),
                            Critic(65, hidden).cuda())
        ppo = PPO(actor, task, div, PPOConfig(), cuda_graphs=graphs)
        metra = make_skill_method(SkillConfig(), NetworkConfig(), (6,), "cuda", cuda_graphs=graphs)
        return ppo, metra

    def flat(ppo, metra):  # (PPO's actor and critics, METRA's phi)
        return (torch.cat([p.detach().flatten() for p in ppo.parameters]),
                torch.cat([p.detach().flatten() for p in metra.phi.parameters()]))

    results = []
    for graphs, perturb in ((False, 0.0), (False, 1e-6), (True, 0.0)):
        ppo, metra = build(graphs)
        assert ppo.graphs == graphs and metra.graphs == graphs
        start = [x.clone() for x in flat(ppo, metra)]
        batch = _batch(ppo.actor, 4096, 65)
        batch.obs = batch.obs * (1 + perturb)
        torch.manual_seed(1)  # the same minibatch permutations
        for weight in (10.0, 5.0, 0.5):  # the weight is an input of the captured step, not a constant
            stats = ppo.update(batch, torch.tensor(weight, device="cuda"))
            stats.update(metra.update(batch))
        results.append(([x - x0 for x, x0 in zip(flat(ppo, metra), start, strict=True)], stats))
    (eager, eager_stats), (perturbed, _), (captured, captured_stats) = results
    gaps, noise = {}, {}
    for name, e, p, c in zip(("ppo", "phi"), eager, perturbed, captured, strict=True):
        assert e.norm() > 1e-3, name  # the updates did move the parameters
        gaps[name] = float((c - e).norm() / e.norm())
        noise[name] = float((p - e).norm() / e.norm())
    print("captured vs eager parameter change, |difference| / |change|: "
          + ", ".join(f"{k} {gaps[k]:.2e} (eager on perturbed inputs {noise[k]:.2e})" for k in gaps))
    for name in gaps:
        assert gaps[name] <= max(0.05, 3 * noise[name]), (gaps, noise)
    for key in ("surrogate", "task_value", "diversity_value", "approx_kl"):
        assert captured_stats[key] == pytest.approx(eager_stats[key], rel=0.05, abs=1e-4), key
    for key in ("phi_loss", "metra_dual_loss", "metra_dual"):
        assert captured_stats[key] == pytest.approx(eager_stats[key], rel=0.01, abs=1e-4), key


def test_captured_rollout_trains_like_eager(tmp_path):
    """Training with the rollout replayed as one graph (`rollout_graph`) sees the episodes an eager rollout sees.

    The first iteration is eager in both runs; from the second on, one replays the recorded steps. Replayed
    random numbers follow the generator as eager ones do, so the runs differ only by float rounding, which the
    contact solver's atomic sums and cuBLAS amplify a little per step. A replay that read stale observations,
    kept one iteration's skills or actions, or lost the env's resets would differ by far more. A second eager
    run measures that rounding: on an H100 the captured action std was 1.2e-3 off the eager one at iteration
    4, after the episodes had drifted apart (1080 against 1090), with iterations 1-2 equal to 5 digits.
    """
    def metrics(graph: bool, name: str):
        cfg = preset("metra", num_envs=1024, iterations=4, out_dir=str(tmp_path), device="cuda", seed=5,
                     checkpoint_every=0, run_name=name)
        cfg = apply_overrides(cfg, [f"rollout_graph={str(graph).lower()}", "cuda_graphs=false", "tf32=false"])
        run_dir = run_train(cfg)
        return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]

    eager, captured, eager2 = metrics(False, "eager"), metrics(True, "graph"), metrics(False, "eager2")
    keys = ("reward/task_per_step", "reward/diversity_per_step", "charts/episodes", "charts/action_std")
    for it, (e, c, e2) in enumerate(zip(eager, captured, eager2, strict=True), start=1):
        print(f"iteration {it} eager vs captured (vs eager again): "
              + ", ".join(f"{k.split('/')[1]} {e[k]:.5g} / {c[k]:.5g} ({e2[k]:.5g})" for k in keys))
    for e, c, e2 in zip(eager, captured, eager2, strict=True):
        assert c["charts/episodes"] == pytest.approx(e["charts/episodes"], rel=0.05, abs=5)
        assert c["reward/task_per_step"] == pytest.approx(e["reward/task_per_step"], rel=0.05, abs=2e-4)
        noise = abs(e2["charts/action_std"] - e["charts/action_std"])
        assert abs(c["charts/action_std"] - e["charts/action_std"]) <= max(3 * noise, 2.5e-3 * e["charts/action_std"])
    assert captured[0]["charts/action_std"] == pytest.approx(eager[0]["charts/action_std"], rel=1e-5)  # both eager
    # the replays did run new steps: each iteration's episodes differ from the one before
    assert len({round(m["reward/task_per_step"], 7) for m in captured}) == len(captured)


def test_evaluation_during_captured_training(tmp_path):
    """`eval_every` on CUDA, between iterations whose updates replay captured graphs: the evaluation env of its
    own runs, writes its JSON and metrics, and training goes on after it."""
    cfg = preset("metra", num_envs=256, iterations=3, out_dir=str(tmp_path), device="cuda", seed=5,
                 checkpoint_every=0, run_name="eval")
    run_dir = run_train(apply_overrides(cfg, ["eval_every=1", "eval_skills=8", "eval_episode_s=0.5"]))
    metrics = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [m["iteration"] for m in metrics] == [1, 2, 3]
    assert all("eval/obstacles_passed" in m for m in metrics)
    result = json.loads((run_dir / "eval_000003.json").read_text())
    assert result["device"].startswith("cuda") and result["skills"] == 8
    assert sum(result["episode_end_causes"].values()) >= 8
