"""Every observation, reward and termination kernel against a numpy twin on random states."""

from dataclasses import replace

import numpy as np
import pytest
import torch
import warp as wp

from sdax import kernels as K
from sdax.course import OBSTACLE_IDS, load_course, obstacles_passed
from sdax.env import make_env
from sdax.mjc import observe

N = 16


@pytest.fixture(scope="module")
def env():
    return make_env("leap_x", num_envs=N, device="cpu", seed=3)


@pytest.fixture(scope="module")
def guide_env():
    return make_env("walljump", num_envs=4, device="cpu", seed=3)


def _random_state(env, rng, spread=1.0):
    n = env.num_envs
    qpos = np.zeros((n, 19), np.float32)
    qpos[:, 0] = rng.uniform(-1, 9, n)
    qpos[:, 1] = rng.uniform(-0.8, 0.8, n)
    qpos[:, 2] = rng.uniform(0.0, 2.2, n)
    quat = rng.normal(size=(n, 4)) * np.array([3, spread, spread, spread])
    qpos[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qpos[:, 7:] = env.scene.default_qpos + rng.normal(0, 0.8, (n, 12))
    qvel = rng.normal(0, 2, (n, 18)).astype(np.float32)
    wp.to_torch(env.d.qpos).copy_(torch.from_numpy(qpos))
    wp.to_torch(env.d.qvel).copy_(torch.from_numpy(qvel))
    return qpos.astype(np.float64), qvel.astype(np.float64)


def _rpy(q):
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def observe_twin(env, qpos, qvel):
    """numpy twin of kernels._observe (noise off): sdax.mjc.observe for every world."""
    command = env.command.numpy()
    last = wp.to_torch(env.b.last_actions).numpy()
    skill = env.skill.numpy()
    return np.stack([observe(env.scene, qpos[i], qvel[i], command[i], last[i], skill[i])
                     for i in range(env.num_envs)])


def test_observe_matches_twin(env):
    rng = np.random.default_rng(0)
    qpos, qvel = _random_state(env, rng)
    env.set_skill(torch.from_numpy(rng.normal(size=(N, 1)).astype(np.float32)))
    wp.to_torch(env.b.last_actions).copy_(torch.from_numpy(rng.normal(size=(N, 12)).astype(np.float32)))
    with wp.ScopedDevice(env.wp_device):
        env._launch_observe(env.b.final_obs)
    np.testing.assert_allclose(env.final_obs.numpy(), observe_twin(env, qpos, qvel), atol=2e-5, rtol=1e-5)


def limits_twin(q, lo, hi, count):
    excess = np.maximum(q - hi, 0) + np.maximum(lo - q, 0)
    return float(np.sum(excess > 0) if count else np.sum(excess))


def evaluate_twin(env, qpos, qvel, energy, torque, trunk, step_before):
    """numpy twin of kernels._evaluate: scaled reward terms, termination causes, progress."""
    c, cfg = env.course, env.cfg
    rs, t = c.rewards, c.terminations
    lo, hi = wp.to_torch(env.b.joint_low).numpy(), wp.to_torch(env.b.joint_high).numpy()
    scales = np.array([rs.tracking_ang_vel, rs.lin_vel, rs.alive, rs.energy, rs.dof_pos_limits, rs.torque_limits,
                       rs.guideline]) * cfg.dt
    command = env.command.numpy()
    margin = env.scene.trunk_half_length
    terms = np.zeros((env.num_envs, K.NUM_TERMS))
    causes = np.zeros(env.num_envs, int)
    for i in range(env.num_envs):
        q = qpos[i, 7:]
        raw = [np.exp(-abs(qvel[i, 5])), abs(qvel[i, 0] - command[i, 0]), 1.0, energy[i] / cfg.substeps,
               limits_twin(q, lo, hi, rs.dof_limit_count), torque[i] / cfg.substeps, 0.0]
        terms[i] = np.array(raw) * scales
        roll, pitch, _ = _rpy(qpos[i, 3:7])
        cause = 0
        cause |= K.TERM_TRUNK * (trunk[i] != 0)
        cause |= K.TERM_ROLL * (abs(roll) > t.roll)
        cause |= K.TERM_PITCH * (abs(pitch) > t.pitch)
        over_gap = any(kind == OBSTACLE_IDS["leap"] and a - margin < qpos[i, 0] < b + margin
                       for a, b, kind, _, _ in env.scene.obstacles)
        cause |= K.TERM_Z_LOW * (qpos[i, 2] < t.z_low and not over_gap)
        cause |= K.TERM_Z_HIGH * (qpos[i, 2] > t.z_high)
        cause |= K.TERM_OUT_OF_TRACK * (2 * abs(qpos[i, 1]) > t.out_of_track)
        cause |= K.TERM_TIMEOUT * (step_before[i] + 1 >= env.max_episode_steps)
        causes[i] = cause & env._terminations_enabled()
    return terms, causes, obstacles_passed(qpos[:, 0], c)


@pytest.fixture(scope="module", params=[True, False], ids=["limit-count", "limit-excess"])
def limit_env(request):
    course = load_course("leap")
    course = replace(course, rewards=replace(course.rewards, dof_limit_count=request.param))
    return make_env(course, num_envs=N, device="cpu", seed=3)


def test_evaluate_matches_twin(limit_env):
    env = limit_env
    rng = np.random.default_rng(1)
    qpos, qvel = _random_state(env, rng, spread=0.3)
    energy = rng.uniform(0, 1e5, N).astype(np.float32)
    torque = rng.uniform(0, 20, N).astype(np.float32)
    trunk = (rng.uniform(size=N) < 0.3).astype(np.int32)
    step_before = rng.integers(0, env.max_episode_steps, N).astype(np.int32)
    step_before[:3] = env.max_episode_steps - 1
    for name, value in (("energy_acc", energy), ("torque_acc", torque), ("trunk_contact", trunk),
                        ("episode_step", step_before)):
        wp.to_torch(getattr(env.b, name)).copy_(torch.from_numpy(value))
    with wp.ScopedDevice(env.wp_device):
        env._launch_evaluate()
    terms, causes, passed = evaluate_twin(env, qpos, qvel, energy, torque, trunk, step_before)
    np.testing.assert_allclose(env.terms.numpy(), terms, rtol=2e-4, atol=1e-7)
    np.testing.assert_allclose(env.task_reward.numpy(), terms.sum(1), rtol=2e-4, atol=1e-6)
    np.testing.assert_array_equal(env.done_cause.numpy(), causes)
    np.testing.assert_array_equal(env.done.numpy(), causes != 0)
    np.testing.assert_array_equal(env.timeout.numpy(), causes == K.TERM_TIMEOUT)
    np.testing.assert_array_equal(env.obstacles_passed.numpy(), passed)
    assert len(set(causes.tolist())) > 2  # the random states exercise several terminations


def _place_at(env, xs, z=None):
    """Every world at rest in the default pose at base x = xs (and base height z if given); returns the qpos."""
    qpos = np.tile(env.scene.model.key_qpos[0], (env.num_envs, 1)).astype(np.float32)
    qpos[:, 0] = xs
    if z is not None:
        qpos[:, 2] = z
    wp.to_torch(env.d.qpos).copy_(torch.from_numpy(qpos))
    wp.to_torch(env.d.qvel).zero_()
    return qpos


def test_obstacles_passed_on_scripted_positions(env):
    _place_at(env, [0.4, 1.99, 4.01, 5.0, 6.2, 8.05, 11.0, 3.0] * 2)
    with wp.ScopedDevice(env.wp_device):
        env._launch_evaluate()
    np.testing.assert_array_equal(env.obstacles_passed.numpy(), [0, 0, 1, 1, 2, 3, 3, 0] * 2)


def test_spaced_obstacles_count_and_observation():
    """leap_spaced (a gap every 4 m): the kernel counts the gaps whose block is behind the base, and past a gap the
    observation shows the flat block after it as a walk block, then the next gap from 1.2 m before its block."""
    spaced = make_env("leap_spaced", num_envs=N, device="cpu", seed=3)
    qpos = _place_at(spaced, [0.4, 3.99, 4.01, 7.9, 8.05, 12.2, 27.9, 28.1, 3.0, 4.5, 4.9, 2.3, 0, 0, 0, 0])
    with wp.ScopedDevice(spaced.wp_device):
        spaced._launch_evaluate()
        spaced._launch_observe(spaced.b.final_obs)
    np.testing.assert_array_equal(spaced.obstacles_passed.numpy()[:8], [0, 0, 1, 1, 2, 3, 6, 7])
    obs = spaced.final_obs.numpy()
    kinds = obs[8:12, 57:62].argmax(1)  # x 3.0 and 4.5: the walk block at 4.0; 4.9: the gap at 6.025; 2.3: in gap 0
    np.testing.assert_array_equal(kinds, [OBSTACLE_IDS["walk"], OBSTACLE_IDS["walk"], OBSTACLE_IDS["leap"],
                                          OBSTACLE_IDS["leap"]])
    np.testing.assert_allclose(obs[8:12, 54], [1.0, -0.5, 1.125, -0.275], atol=1e-5)
    qpos64 = qpos.astype(np.float64)
    np.testing.assert_allclose(obs, observe_twin(spaced, qpos64, np.zeros((N, spaced.scene.model.nv))), atol=2e-5)


def test_base_x_observed_as_zero_where_the_course_leaves_it_out(env):
    """leap: the same observation as leap_x but a 0 for the base x, in the kernel and the numpy twin, and no
    noise there; the counting of obstacles still uses the real x."""
    nox = make_env("leap", num_envs=N, device="cpu", seed=3)
    xs = [0.4, 1.9, 2.3, 3.0, 4.3, 6.8, 8.1, 1.0] * 2
    qpos = _place_at(nox, xs)
    _place_at(env, xs)
    wp.to_torch(env.b.last_actions).zero_()  # as the fresh env's, whatever earlier tests left in the shared one
    env.set_skill(torch.zeros(N, 1))
    for e in (nox, env):
        with wp.ScopedDevice(e.wp_device):
            e._launch_observe(e.b.final_obs)
            e._launch_evaluate()
    seen, full = nox.final_obs.numpy(), env.final_obs.numpy()
    assert not seen[:, 0].any() and np.allclose(full[:, 0], xs)
    np.testing.assert_allclose(seen[:, 1:], full[:, 1:], atol=1e-6)
    np.testing.assert_allclose(seen, observe_twin(nox, qpos.astype(np.float64), np.zeros((N, nox.scene.model.nv))),
                               atol=2e-5)
    assert nox.b.noise_scale.numpy()[0] == 0 and env.b.noise_scale.numpy()[0] > 0
    np.testing.assert_array_equal(nox.obstacles_passed.numpy(), env.obstacles_passed.numpy())
    np.testing.assert_allclose(nox.base_x.numpy(), xs, atol=1e-6)  # the real x, for the evaluation's final x


def test_z_low_is_not_checked_over_a_gap(env):
    gap_start, gap_end = env.scene.obstacles[0, :2]
    margin = env.scene.trunk_half_length
    xs = [gap_start - margin - 0.05, gap_start - margin + 0.02, (gap_start + gap_end) / 2, gap_end + margin - 0.02,
          gap_end + margin + 0.05, 1.0, 2.0 * gap_end, 0.3] * 2
    _place_at(env, xs, z=0.05)  # below z_low = 0.15
    wp.to_torch(env.b.episode_step).zero_()
    with wp.ScopedDevice(env.wp_device):
        env._launch_evaluate()
    z_low = (env.done_cause.numpy() & K.TERM_Z_LOW) != 0
    np.testing.assert_array_equal(z_low, [True, False, False, False, True, True, True, True] * 2)


def test_guideline_targets_advance(guide_env):
    env = guide_env
    points = env.scene.guideline
    reach = env.course.guideline_reach
    index = wp.to_torch(env.b.guideline_index)
    index.zero_()
    qpos = np.tile(env.scene.model.key_qpos[0], (4, 1)).astype(np.float32)
    # world 0 sits on g0 (advances to g1), world 1 just outside reach of g0 (stays), world 2 on g1 while
    # targeting g0 (stays: targets are taken in order), world 3 on the last point with the last target
    qpos[0, :3] = points[0]
    qpos[1, :3] = points[0] + np.array([reach * 1.05, 0, 0])
    qpos[2, :3] = points[1]
    qpos[3, :3] = points[-1]
    index[3] = len(points) - 1
    wp.to_torch(env.d.qpos).copy_(torch.from_numpy(qpos))
    with wp.ScopedDevice(env.wp_device):
        env._launch_evaluate()
    np.testing.assert_array_equal(index.numpy(), [1, 0, 0, len(points) - 1])
    guide = env.reward_terms["guideline"].numpy() / (env.course.rewards.guideline * env.cfg.dt)
    expected = [np.exp(-np.linalg.norm(qpos[0, :3] - points[1])), np.exp(-reach * 1.05),
                np.exp(-np.linalg.norm(points[1] - points[0])), 1.0]
    np.testing.assert_allclose(guide, expected, rtol=1e-5)
