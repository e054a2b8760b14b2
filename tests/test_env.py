"""The batched environment on Warp's CPU device: physics parity with C MuJoCo, standing, resets, errors."""

import mujoco
import numpy as np
import pytest
import torch
import warp as wp

from sdax import kernels as K
from sdax.course import load_course
from sdax.env import (
    MIN_ROBOT_FRICTION,
    EnvConfig,
    EnvError,
    ParkourEnv,
    make_env,
    mjw,
    observation_layout,
    randomized_dynamics,
)


@pytest.fixture(scope="module")
def env():
    return make_env("leap", num_envs=4, device="cpu", seed=0)


def test_observation_layout_is_the_papers_table():
    layout = observation_layout(1)
    assert layout[-1] == ("skill", 64, 65)
    assert dict((n, e - s) for n, s, e in layout)["joint_positions"] == 12
    assert make_env("leap", num_envs=2, device="cpu").num_obs == 65
    assert ParkourEnv(load_course("leap"), EnvConfig(num_envs=2, device="cpu", skill_dim=3)).num_obs == 67


def test_warp_matches_c_mujoco_over_100_steps():
    """Same model, same controls: MuJoCo Warp (float32) tracks C MuJoCo (float64) over 100 physics steps."""
    env = make_env("leap", num_envs=2, device="cpu")
    mjm = env.scene.model
    mjd = mujoco.MjData(mjm)
    mujoco.mj_resetDataKeyframe(mjm, mjd, 0)
    mjd.qpos[2] = 0.30
    d = mjw.put_data(mjm, mjd, nworld=1, nconmax=env.nconmax, njmax=env.njmax)
    ctrl = env.scene.default_qpos + 0.3 * np.sin(np.arange(12))
    mjd.ctrl[:] = ctrl
    wp.to_torch(d.ctrl).copy_(torch.tensor(ctrl, dtype=torch.float32)[None])
    with wp.ScopedDevice("cpu"):
        for _ in range(100):
            mjw.step(env.m, d)
            mujoco.mj_step(mjm, mjd)
    qpos_w = d.qpos.numpy()[0]
    assert np.isfinite(qpos_w).all()
    np.testing.assert_allclose(qpos_w[:3], mjd.qpos[:3], atol=5e-3)     # base position within 5 mm
    np.testing.assert_allclose(qpos_w[7:], mjd.qpos[7:], atol=2e-2)     # joints within 0.02 rad
    np.testing.assert_allclose(d.qvel.numpy()[0][:3], mjd.qvel[:3], atol=5e-2)


def test_a1_stands_for_two_seconds(env):
    env.reset()
    zero = torch.zeros(env.num_envs, 12)
    heights = []
    for _ in range(100):  # 100 control steps = 2 s
        out = env.step(zero)
        assert not out.done.any(), f"terminated: {env.done_cause.tolist()}"
        heights.append(env.obs[:, 2].clone())
    heights = torch.stack(heights)
    assert heights[-1].min() > 0.25 and heights[-1].max() < 0.32
    assert (heights[-10:].std(0) < 2e-3).all()  # settled, not bouncing
    assert env.obs[:, 3:5].abs().max() < 0.05   # roll and pitch near level


def test_step_returns_named_terms_and_flags(env):
    env.reset()
    out = env.step(torch.zeros(env.num_envs, 12))
    assert set(out.reward_terms) == set(K.REWARD_TERMS)
    total = sum(out.reward_terms.values())
    torch.testing.assert_close(total, out.task_reward)
    assert out.done.dtype == torch.bool and out.timeout.dtype == torch.bool
    assert out.obs.shape == (env.num_envs, env.num_obs)
    alive = out.reward_terms["alive"]
    torch.testing.assert_close(alive, torch.full_like(alive, 2.0 * 0.02))


def test_reset_of_done_worlds_and_final_obs():
    env = make_env("leap", num_envs=3, device="cpu", seed=1)
    qpos = wp.to_torch(env.d.qpos)
    qpos[1, 1] = 0.7  # world 1 is out of track (|d_left - d_right| = 1.4 > 1)
    out = env.step(torch.zeros(3, 12))
    assert out.done.tolist() == [False, True, False]
    assert env.done_cause[1] & K.TERM_OUT_OF_TRACK
    assert out.final_obs[1, 1] > 0.6               # the observation the episode ended on
    assert abs(out.obs[1, 1]) <= 0.05 + 1e-6        # a fresh spawn
    assert env.episode_step.tolist()[1] == 0
    torch.testing.assert_close(out.final_obs[0], out.obs[0])


def test_an_ended_episode_reports_its_obstacles_after_the_reset():
    """The count a step returns for a done world is the ended episode's, not the fresh spawn's 0."""
    env = make_env("leap", num_envs=4, device="cpu", seed=1)
    qpos = wp.to_torch(env.d.qpos)
    qpos[:, 0] = torch.tensor([4.7, 6.7, 8.7, 8.7])  # counted as 1, 2 and 3 gaps passed
    qpos[:3, 1] = 0.7                               # worlds 0-2 leave the track and are reset; world 3 runs on
    out = env.step(torch.zeros(4, 12))
    assert out.done.tolist() == [True, True, True, False]
    assert out.obs[:3, 0].max() < 1.0               # fresh spawns in the first block
    assert out.obstacles_passed.tolist() == [1.0, 2.0, 3.0, 3.0]
    out = env.step(torch.zeros(4, 12))
    assert out.obstacles_passed.tolist() == [0.0, 0.0, 0.0, 3.0]  # the new episodes start from 0


def test_timeout_is_flagged_separately():
    env = make_env("leap", num_envs=2, device="cpu")
    env.episode_step[:] = env.max_episode_steps - 1
    out = env.step(torch.zeros(2, 12))
    assert out.done.all() and out.timeout.all()


def test_set_skill_writes_the_observation_slice(env):
    env.reset()
    z = torch.arange(4, dtype=torch.float32)[:, None]
    env.set_skill(z, torch.tensor([True, False, True, False]))
    assert env.obs[:, 64].tolist() == [0.0, 0.0, 2.0, 0.0]
    env.set_skill(torch.ones(4, 1))
    out = env.step(torch.zeros(4, 12))
    assert (out.obs[:, 64] == 1.0).all()


def test_non_finite_actions_are_refused(env):
    env.reset()
    actions = torch.zeros(env.num_envs, 12)
    actions[0, 3] = float("nan")
    with pytest.raises(EnvError, match="non-finite actions"):
        env.step(actions)
    assert torch.isfinite(env.obs).all()
    with pytest.raises(EnvError, match="shape"):
        env.step(torch.zeros(env.num_envs, 11))


def test_contact_overflow_is_reported():
    env = make_env("leap", num_envs=2, device="cpu", nconmax=1, njmax=160)
    with pytest.raises(EnvError, match="nconmax"):
        for _ in range(40):  # the robot lands on four feet: more contacts than allocated
            env.step(torch.zeros(2, 12))


def test_a_rare_overflow_resets_the_world_and_a_common_one_is_an_error():
    env = make_env("leap", num_envs=8, device="cpu")
    overflow = env.d.overflow.numpy()  # a view on the cpu: what mujoco_warp sets when a world loses constraints
    overflow[3] = int(mjw.OverflowType.NEFC)
    out = env.step(torch.zeros(8, 12))
    assert out.done[3] and out.done.sum() == 1
    assert env.done_cause[3] & K.TERM_OVERFLOW
    assert env.overflow_resets() == 1 and overflow[3] == 0  # the reset clears the world's bits
    env.step(torch.zeros(8, 12))
    assert not env.done[3]
    overflow[:] = int(mjw.OverflowType.NEFC)  # every world: the course's njmax is too small
    with pytest.raises(EnvError, match=f"8 of 8 worlds .* njmax={env.njmax}"):
        env.step(torch.zeros(8, 12))
    env.check_errors()  # the error above reset every world; nothing new since
    overflow[:] = int(mjw.OverflowType.NARROWPHASE)  # now contacts, not constraints: named as such
    with pytest.raises(EnvError, match=f"contact overflow: 8 of 8 worlds .* nconmax={env.nconmax}"):
        env.step(torch.zeros(8, 12))


def test_non_finite_state_is_reset_and_counted():
    env = make_env("leap", num_envs=2, device="cpu")
    before = env.obs.clone()
    wp.to_torch(env.d.qvel)[0, 2] = float("inf")
    wp.to_torch(env.d.qpos)[0, 0] = float("nan")
    out = env.step(torch.zeros(2, 12))
    assert out.done[0] and not out.done[1]
    assert env.done_cause[0] & K.TERM_NONFINITE
    assert env.nonfinite_resets() == 1
    assert torch.isfinite(out.obs).all()
    # its final observation is the last finite one (s' = s), not NaN: PPO and METRA read it
    assert torch.equal(out.final_obs[0], before[0]) and not torch.equal(out.final_obs[1], before[1])


def test_evaluation_protocol_keeps_only_trunk_and_timeout():
    env = make_env("leap_x", num_envs=2, device="cpu", evaluation=True)  # observes x: the spawn is seen
    assert env._terminations_enabled() == K.TERM_TRUNK | K.TERM_TIMEOUT
    assert torch.allclose(env.command[:, 0], torch.full((2,), 1.2))
    assert torch.allclose(env.obs[:, 0], torch.full((2,), 0.6))


def test_training_starts_with_random_velocities_and_evaluation_at_rest():
    course = load_course("leap")
    qvel = wp.to_torch(make_env(course, num_envs=64, device="cpu", seed=3).d.qvel)
    base, joints = qvel[:, :6].abs(), qvel[:, 6:].abs()
    assert base.max() <= course.start_base_vel + 1e-6 and base.max() > 0.9 * course.start_base_vel
    assert joints.max() <= course.start_joint_vel + 1e-6 and joints.max() > 0.9 * course.start_joint_vel
    assert abs(qvel[:, 6:].mean().item()) < 0.3  # U[-v, v]: centred
    rest = wp.to_torch(make_env(course, num_envs=4, device="cpu", evaluation=True).d.qvel)
    assert rest.abs().max() == 0.0


def test_state_dict_round_trip_is_exact():
    a = make_env("leap", num_envs=2, device="cpu", seed=5)
    gen = torch.Generator().manual_seed(0)
    for _ in range(3):
        a.step(0.3 * torch.randn(2, 12, generator=gen))
    state = a.state_dict()
    actions = [0.3 * torch.randn(2, 12, generator=gen) for _ in range(3)]
    for act in actions:
        a.step(act)
    b = make_env("leap", num_envs=2, device="cpu", seed=5)
    b.load_state_dict(state)
    for act in actions:
        b.step(act)
    torch.testing.assert_close(a.obs, b.obs, rtol=0, atol=0)


def test_domain_randomization_is_per_world_and_in_range():
    env = make_env("leap", num_envs=8, device="cpu", seed=2, domain_rand=True)
    mjm = env.scene.model
    trunk = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    mass = wp.to_torch(env.m.body_mass).numpy()
    assert mass.shape == (8, mjm.nbody)
    added = mass[:, trunk] - mjm.body_mass[trunk]
    assert added.min() >= -1.0 - 1e-5 and added.max() <= 3.0 + 1e-5 and added.std() > 0.1
    np.testing.assert_allclose(mass[:, trunk + 1:], np.tile(mjm.body_mass[trunk + 1:], (8, 1)), rtol=1e-6)
    gain = wp.to_torch(env.m.actuator_gainprm).numpy()[:, :, 0] / env.cfg.kp
    assert gain.min() >= 0.9 - 1e-6 and gain.max() <= 1.1 + 1e-6 and gain.std() > 0.01
    bias = wp.to_torch(env.m.actuator_biasprm).numpy()
    np.testing.assert_allclose(bias[:, :, 1], -env.cfg.kp * gain, rtol=1e-5)
    # the randomized model is the one simulated: identical states in the air, one step of the same action,
    # then worlds differ with DR and agree without it
    def spread(e):
        qpos, qvel = wp.to_torch(e.d.qpos), wp.to_torch(e.d.qvel)
        qpos.copy_(qpos[:1].expand_as(qpos))
        qpos[:, 2] = 1.0
        qvel.zero_()
        e.step(torch.full((e.num_envs, 12), 0.5))
        return qvel[:, 6:].std(0).max().item()

    assert spread(env) > 1e-3
    assert spread(make_env("leap", num_envs=8, device="cpu", seed=2)) == 0.0


def test_randomized_friction_stops_where_mujoco_stays_finite():
    """The paper's friction x U[0, 2] reaches 0, where MuJoCo's pyramidal cone goes non-finite: the draws stop at
    MIN_ROBOT_FRICTION, a world there stays finite under random actions, and a world at 0 does not."""
    mjm = make_env("leap", num_envs=1, device="cpu").scene.model
    _, params = randomized_dynamics(mjm, 4096, seed=6)
    friction = params["friction"]  # nominal 1.0
    assert friction.min() == pytest.approx(MIN_ROBOT_FRICTION) and friction.max() <= 2.0
    assert 0 < (friction <= MIN_ROBOT_FRICTION).mean() < 0.02 and friction.std() > 0.5

    env = make_env("leap", num_envs=2, device="cpu", seed=1, domain_rand=True)
    robot = torch.from_numpy(env.scene.model.geom_bodyid != 0)
    wp.to_torch(env.m.geom_friction)[:, robot, 0] = torch.tensor([[0.0], [MIN_ROBOT_FRICTION]])
    actions = torch.randn(50, 2, 12, generator=torch.Generator().manual_seed(0)) * 0.5
    non_finite = torch.zeros(2)
    for act in actions:
        out = env.step(act)
        non_finite += out.done & (env.done_cause & K.TERM_NONFINITE).bool()
    assert non_finite[0] > 0 and non_finite[1] == 0


def test_observation_noise_is_uniform_and_bounded():
    """The paper's noise is in physical units: +-1.5 rad/s on joint velocities observed x0.05, +-0.2 rad/s on the
    angular velocity observed x0.25, +-0.1 m/s on the linear velocity observed x2 (the authors' noise vector)."""
    quiet = make_env("leap", num_envs=64, device="cpu", seed=4)
    noisy = make_env("leap", num_envs=64, device="cpu", seed=4, obs_noise=True)
    diff = (noisy.obs - quiet.obs)[:, :64].numpy()
    for (a, b), bound in (((30, 42), 1.5 * 0.05), ((9, 12), 0.2 * 0.25), ((6, 9), 0.1 * 2.0), ((0, 3), 0.1)):
        assert bound * 0.9 < np.abs(diff[:, a:b]).max() <= bound + 1e-6, (a, b)
    assert np.abs(diff[:, 15:18]).max() == 0.0  # the command is not noised


def test_torque_limit_term_counts_applied_torque_over_the_limit(tmp_path):
    text = (load_course("leap").path.read_text()
            .replace("torque_limits = -0.2", "torque_limits = -0.2\ntorque_limit = 5.0"))
    path = tmp_path / "leap_low_limit.toml"
    path.write_text(text)
    low = ParkourEnv(load_course(path), EnvConfig(num_envs=2, device="cpu"))
    default = make_env("leap", num_envs=2, device="cpu")
    kick = torch.full((2, 12), 1.0)
    out_low, out_default = low.step(kick), default.step(kick)
    assert (out_low.reward_terms["torque_limits"] < -1e-4).all()   # |tau| up to 25 N m exceeds 5 N m
    assert (out_default.reward_terms["torque_limits"] == 0).all()  # the clamp keeps |tau| <= 25 N m
