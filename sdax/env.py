"""The batched parkour environment: N worlds of one course on MuJoCo Warp, with torch views.

One control step = PD targets -> `substeps` physics steps (with contact and energy accounting after each)
-> reward terms, terminations, progress -> final observation -> masked reset -> observation.
On CUDA the whole step is one captured graph, launched on the env's own stream and ordered against torch's
current stream by events, so the tensors torch reads are the ones the step wrote; nothing in a step syncs with
the host.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import NamedTuple

import mujoco
import mujoco_warp as mjw  # noqa: E402
import numpy as np
import torch
import warp as wp

from sdax import kernels as K
from sdax.course import OBSTACLE_IDS, Course, build_scene, configure_actuators, load_course

wp.config.quiet = True
wp.config.log_level = wp.LOG_WARNING  # no line per compiled module
wp.config.cuda_output = "cubin"  # sm-exact binaries; scripts/gpu_kernels.py precompiles these for sm_90

# d.overflow bits that mean lost contacts or constraints (solver iteration limits are not errors)
_OVERFLOW_ERRORS = (mjw.OverflowType.NEFC | mjw.OverflowType.NJMAX_NNZ | mjw.OverflowType.BROADPHASE
                    | mjw.OverflowType.NARROWPHASE | mjw.OverflowType.CCD)
_CHECK_EVERY = 24  # steps between host checks of the error flags (one sync per PPO horizon)

# Observation noise of the paper's table (Leap column), per observation entry of the 64-wide base layout. The
# table is in physical units (m, rad, m/s, rad/s); as in the authors' noise vector (noise scale x observation
# scale), each is multiplied by the scale its slice has in the observation (kernels._observe).
_NOISE_TABLE = {
    (0, 3): 0.1,            # base position
    (3, 6): 0.1,            # base rotation
    (6, 9): 0.1 * 2.0,      # base linear velocity, observed x2
    (9, 12): 0.2 * 0.25,    # base angular velocity, observed x0.25
    (12, 15): 0.05,         # gravity projection
    (18, 30): 0.01,         # joint positions
    (30, 42): 1.5 * 0.05,   # joint velocities, observed x0.05
    (54, 55): 0.05,         # distance to obstacle
}

OBS_LAYOUT = (
    ("base_position", 3), ("base_rotation", 3), ("base_velocity", 3), ("base_angular_velocity", 3),
    ("gravity_projection", 3), ("velocity_command", 3), ("joint_positions", 12), ("joint_velocities", 12),
    ("previous_action", 12), ("distance_to_obstacle", 1), ("obstacle_properties", 2), ("obstacle_type", 5),
    ("sidewall_distance", 2),
)
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in ("FR", "FL", "RR", "RL") for j in ("hip", "thigh", "calf"))
# The least friction a randomized robot geom gets. The paper's x U[0, 2] reaches 0, where MuJoCo's pyramidal cone
# breaks down: with the fine-tuned leap policy on the CPU VM (2026-12-22), worlds at robot friction 0, 0.001,
# 0.002 and 0.003 went non-finite once in about 1.4, 5, 90 and 6000 world steps; at 0.005 and 0.01 none did in
# 24,000 world steps each. 0.01 leaves a margin and changes 0.5 % of the draws.
MIN_ROBOT_FRICTION = 0.01
RANDOMIZED_FIELDS = ("body_mass", "geom_friction", "actuator_gainprm", "actuator_biasprm")  # per-world Model fields


class EnvError(RuntimeError):
    """A simulation problem the user can fix (the message says which setting)."""


@dataclass(frozen=True)
class EnvConfig:
    """Settings of the batched environment that are not part of the course."""

    num_envs: int = 4096
    """Number of parallel worlds."""
    device: str = "auto"
    """auto, cpu or cuda."""
    seed: int = 0
    """Seed of the spawn, command and noise streams."""
    skill_dim: int = 1
    """Width of the skill slice at the end of the observation."""
    substeps: int = 4
    """Physics steps per control step (sim dt 0.005 s, policy dt 0.02 s)."""
    action_scale: float = 0.5
    """q_target = default pose + action_scale * action."""
    kp: float = 50.0
    """PD stiffness (N m / rad)."""
    kd: float = 1.0
    """PD damping (N m s / rad)."""
    torque_limit: float = 25.0
    """Torque clamp of every joint (N m)."""
    evaluation: bool = False
    """The authors' evaluation protocol: evaluation speed and spawn; only trunk contact and timeout end episodes."""
    obs_noise: bool = False
    """Add the paper's uniform observation noise."""
    domain_rand: bool = False
    """Randomize spawn position and initial joint positions per episode (paper's DR table)."""
    capture: bool = True
    """Capture the control step as a CUDA graph (CUDA only)."""
    episode_length_s: float | None = None
    """Episode length (None: the course's value)."""
    nconmax: int | None = None
    """Contacts per world to allocate (None: the course's value)."""
    njmax: int | None = None
    """Constraints per world to allocate (None: the course's value)."""

    @property
    def dt(self) -> float:
        return 0.005 * self.substeps

    def validate(self) -> None:
        if self.num_envs <= 0:
            raise EnvError(f"num_envs must be > 0, got {self.num_envs}")
        if self.skill_dim < 0:
            raise EnvError(f"skill_dim must be >= 0, got {self.skill_dim}")
        if self.substeps <= 0:
            raise EnvError(f"substeps must be > 0, got {self.substeps}")
        if self.device not in ("auto", "cpu", "cuda") and not self.device.startswith("cuda:"):
            raise EnvError(f"device must be auto, cpu or cuda, got '{self.device}'")


class StepOut(NamedTuple):
    obs: torch.Tensor           # (N, num_obs) after the auto-reset of done worlds
    final_obs: torch.Tensor     # (N, num_obs) before the reset (== obs where not done)
    task_reward: torch.Tensor   # (N,) sum of the scaled task terms
    reward_terms: dict          # name -> (N,) scaled term
    done: torch.Tensor          # (N,) bool: terminated or timed out
    timeout: torch.Tensor       # (N,) bool: time limit reached
    obstacles_passed: torch.Tensor  # (N,) obstacles passed this episode (the ended one where done)


def resolve_device(device: str) -> str:
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise EnvError("device 'cuda' asked for, but torch sees no CUDA device; use --device cpu")
    return device


class ParkourEnv:
    """N worlds of one course. All tensors are zero-copy torch views of Warp arrays."""

    def __init__(self, course: Course, cfg: EnvConfig):
        cfg.validate()
        self.course, self.cfg = course, cfg
        self.device = torch.device(resolve_device(cfg.device))
        self.wp_device = wp.get_device("cpu" if self.device.type == "cpu" else f"cuda:{self.device.index or 0}")
        self.num_envs = cfg.num_envs
        self.skill_dim = cfg.skill_dim
        self.num_obs = K.OBS_BASE + cfg.skill_dim
        self.num_actions = K.NUM_JOINTS
        self.max_episode_steps = int(round((cfg.episode_length_s or course.episode_length_s) / cfg.dt))
        self.reward_names = K.REWARD_TERMS
        self.reward_torque_limit = course.rewards.torque_limit or cfg.torque_limit
        self.termination_names = tuple(K.TERMINATION_NAMES.values())  # bit i of done_cause
        self.scene = build_scene(course)
        self._configure_model(self.scene.model)
        self._steps = 0
        self._overflow_checked = 0  # overflow_worlds at the last check_errors
        self._graph = None
        self._caller_stream = None  # set while a caller's torch CUDA-graph capture records our steps
        # On CUDA the step runs on a stream of its own (torch's default stream is the legacy null stream,
        # which cannot be captured), ordered against torch's current stream by events: no host sync.
        self.stream = torch.cuda.Stream(self.device) if self.device.type == "cuda" else None
        self.wp_stream = wp.stream_from_torch(self.stream) if self.stream is not None else None
        with wp.ScopedDevice(self.wp_device):
            self._allocate()
        self.reset()

    # -----------------------------------------------------------------------------------------
    # set-up
    # -----------------------------------------------------------------------------------------
    def _configure_model(self, mjm: mujoco.MjModel) -> None:
        configure_actuators(mjm, self.cfg.kp, self.cfg.kd, self.cfg.torque_limit)

    def _allocate(self) -> None:
        cfg, course, scene, n = self.cfg, self.course, self.scene, self.num_envs
        mjm = scene.model
        self.nconmax = cfg.nconmax or course.nconmax
        self.njmax = cfg.njmax or course.njmax
        self.m = mjw.put_model(mjm, batch_sizes={f: n for f in RANDOMIZED_FIELDS} if cfg.domain_rand else None)
        self.m.opt.warn_overflow = 0
        if cfg.domain_rand:
            self._randomize_model(mjm)
        self.d = mjw.make_data(mjm, nworld=n, nconmax=self.nconmax, njmax=self.njmax)

        rs = course.rewards
        dt_factor = cfg.dt if rs.dt_scaling else 1.0
        scales = np.array([rs.tracking_ang_vel, rs.lin_vel, rs.alive, rs.energy, rs.dof_pos_limits,
                           rs.torque_limits, rs.guideline], dtype=np.float32) * dt_factor
        lo = mjm.jnt_range[1:, 0]
        hi = mjm.jnt_range[1:, 1]
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * rs.soft_dof_pos_limit
        geom_kind = np.zeros(mjm.ngeom, dtype=np.int32)
        geom_kind[scene.terrain_geoms] = 1
        geom_kind[scene.trunk_geoms] = 2
        noise = np.zeros(K.OBS_BASE, dtype=np.float32)
        for (a, b), v in _NOISE_TABLE.items():
            noise[a:b] = v
        noise[0] *= float(course.observe_base_x)  # an x observed as 0 stays 0
        f32 = wp.float32

        def z(*shape, dtype=f32):
            return wp.zeros(shape, dtype=dtype)

        self.b = SimpleNamespace(**{
            "actions": z(n, K.NUM_JOINTS), "last_actions": z(n, K.NUM_JOINTS),
            "command": z(n, 3), "skill": z(n, cfg.skill_dim),
            "obs": z(n, self.num_obs), "final_obs": z(n, self.num_obs),
            "terms": z(n, K.NUM_TERMS), "task_reward": z(n), "done": z(n, dtype=wp.bool),
            "timeout": z(n, dtype=wp.bool), "done_cause": z(n, dtype=wp.int32), "passed": z(n), "base_x": z(n),
            "energy_acc": z(n), "torque_acc": z(n), "trunk_contact": z(n, dtype=wp.int32),
            "contact_count": z(n, dtype=wp.int32), "episode_step": z(n, dtype=wp.int32),
            "guideline_index": z(n, dtype=wp.int32), "rng_reset": z(n, dtype=wp.int32),
            "rng_noise": z(n, dtype=wp.int32), "error_flags": z(1, dtype=wp.int32),
            "overflow": z(1, dtype=wp.int32), "peaks": z(3, dtype=wp.int32), "nonfinite": z(1, dtype=wp.int32),
            "overflow_worlds": z(1, dtype=wp.int32),
            "all_true": wp.array(np.ones(n, dtype=bool), dtype=wp.bool),
            "default_qpos": wp.array(scene.default_qpos.astype(np.float32)),
            "qpos0": wp.array(mjm.key_qpos[0].astype(np.float32)),
            "joint_low": wp.array((mid - half).astype(np.float32)),
            "joint_high": wp.array((mid + half).astype(np.float32)),
            "scales": wp.array(scales), "geom_kind": wp.array(geom_kind, dtype=wp.int32),
            "obstacles": wp.array(scene.obstacles.reshape(-1, 5) if len(scene.obstacles) else np.zeros((0, 5)),
                                  dtype=f32),
            "guideline": wp.array(scene.guideline.reshape(-1, 3), dtype=wp.vec3),
            "noise_scale": wp.array(noise),
        })
        t = wp.to_torch
        self.actions = t(self.b.actions)
        self.obs = t(self.b.obs)
        self.final_obs = t(self.b.final_obs)
        self.skill = t(self.b.skill)
        self.terms = t(self.b.terms)
        self.task_reward = t(self.b.task_reward)
        self.done = t(self.b.done)
        self.timeout = t(self.b.timeout)
        self.done_cause = t(self.b.done_cause)
        self.obstacles_passed = t(self.b.passed)
        self.base_x = t(self.b.base_x)  # (N,) the ended episode's last base x where done, as obstacles_passed
        self.episode_step = t(self.b.episode_step)
        self.command = t(self.b.command)
        self.reward_terms = {name: self.terms[:, i] for i, name in enumerate(K.REWARD_TERMS)}

    def _randomize_model(self, mjm: mujoco.MjModel) -> None:
        """Write the per-world dynamics of `randomized_dynamics` into the batched model."""
        fields, self.domain_params = randomized_dynamics(mjm, self.num_envs, self.cfg.seed)
        for name, value in fields.items():
            wp.to_torch(getattr(self.m, name)).copy_(torch.from_numpy(value.astype(np.float32)))

    def _spawn_params(self):
        c, cfg = self.course, self.cfg
        if cfg.evaluation:  # the authors' protocol: one spawn and speed, default pose, at rest
            spawn = wp.vec4(c.eval_spawn_x, c.eval_spawn_x, -0.05, 0.05)
            command = wp.vec2(c.eval_command_vx, c.eval_command_vx)
            joint_scale, start_vel = wp.vec2(1.0, 1.0), wp.vec2(0.0, 0.0)
        else:
            y = (-0.25, 0.25) if cfg.domain_rand else c.spawn_y
            spawn = wp.vec4(c.spawn_x[0], c.spawn_x[1], y[0], y[1])
            command = wp.vec2(c.command_vx[0], c.command_vx[1])
            joint_scale = wp.vec2(0.5, 1.5) if cfg.domain_rand else wp.vec2(1.0, 1.0)
            start_vel = wp.vec2(c.start_base_vel, c.start_joint_vel)
        return spawn, joint_scale, start_vel, command

    def _terminations_enabled(self) -> int:
        t = self.course.terminations
        if self.cfg.evaluation:
            return K.TERM_TRUNK | K.TERM_TIMEOUT
        bits = K.TERM_ROLL | K.TERM_PITCH | K.TERM_Z_HIGH | K.TERM_OUT_OF_TRACK | K.TERM_TIMEOUT
        if t.trunk_contact:
            bits |= K.TERM_TRUNK
        if t.z_low > -1.0:
            bits |= K.TERM_Z_LOW
        return bits

    # -----------------------------------------------------------------------------------------
    # the control step
    # -----------------------------------------------------------------------------------------
    def _launch_reset(self, mask) -> None:
        b, d, n = self.b, self.d, self.num_envs
        spawn, joint_scale, start_vel, command = self._spawn_params()
        wp.launch(K._reset, dim=n, inputs=[
            mask, b.qpos0, b.default_qpos, spawn, joint_scale, start_vel, command, int(self.cfg.seed), b.rng_reset,
            d.qpos, d.qvel, d.qacc_warmstart, d.ctrl, b.command, b.last_actions, b.episode_step,
            b.guideline_index, d.overflow])

    def _launch_observe(self, out, fresh=None, kept=None) -> None:
        """Observe the `fresh` worlds (all if None) into `out`; the others, and any world whose state is not
        finite, get their row of `kept` (final_obs if None)."""
        b, d, c = self.b, self.d, self.course
        wp.launch(K._observe, dim=self.num_envs, inputs=[
            d.qpos, d.qvel, b.command, b.last_actions, b.skill, b.default_qpos, b.obstacles, b.noise_scale,
            int(self.cfg.seed) + 1, b.rng_noise, c.track_width, c.track_length + 2 * c.block_length,
            float(c.observe_base_x), int(self.cfg.obs_noise), b.all_true if fresh is None else fresh,
            b.final_obs if kept is None else kept, out])

    def _launch_evaluate(self) -> None:
        b, d, c, t = self.b, self.d, self.course, self.course.terminations
        wp.launch(K._evaluate, dim=self.num_envs, inputs=[
            d.qpos, d.qvel, b.command, b.energy_acc, b.torque_acc, b.trunk_contact, b.joint_low, b.joint_high,
            int(c.rewards.dof_limit_count), b.scales, b.guideline, float(c.guideline_reach), b.obstacles,
            float(OBSTACLE_IDS["leap"]), self.scene.trunk_half_length, wp.vec4(t.roll, t.pitch, t.z_low, t.z_high),
            float(t.out_of_track), self._terminations_enabled(), float(self.cfg.substeps), float(c.block_length),
            float(c.num_obstacles), float(c.obstacle.spacing), self.max_episode_steps, d.overflow,
            int(_OVERFLOW_ERRORS), b.episode_step, b.guideline_index, b.terms, b.task_reward, b.done, b.timeout,
            b.done_cause, b.passed, b.base_x, b.nonfinite, b.overflow_worlds])

    def _step_body(self) -> None:
        """Everything of one control step, as device launches only (captured on CUDA)."""
        b, d, m, n, cfg = self.b, self.d, self.m, self.num_envs, self.cfg
        wp.launch(K._set_targets, dim=n, inputs=[b.actions, b.default_qpos, cfg.action_scale, d.ctrl,
                                                   b.last_actions, b.energy_acc, b.torque_acc, b.trunk_contact,
                                                   b.error_flags])
        for _ in range(cfg.substeps):
            mjw.step(m, d)
            wp.launch(K._accumulate_substep, dim=n, inputs=[d.qvel, d.actuator_force, self.reward_torque_limit,
                                                              b.energy_acc, b.torque_acc])
            b.contact_count.zero_()
            wp.launch(K._contacts, dim=d.naconmax, inputs=[d.nacon, d.contact.geom, d.contact.worldid,
                                                            b.geom_kind, d.naconmax, b.trunk_contact,
                                                            b.contact_count])
            wp.launch(K._track_peaks, dim=n, inputs=[d.nacon, d.nefc, b.contact_count, d.overflow,
                                                      b.peaks, b.overflow])
        self._launch_evaluate()
        self._launch_observe(b.final_obs, kept=b.obs)  # a blown-up world's final observation: the last one
        self._launch_reset(b.done)
        self._launch_observe(b.obs, fresh=b.done)

    def _run_step(self) -> None:
        with wp.ScopedDevice(self.wp_device):
            if self.device.type != "cuda":
                self._step_body()
                return
            if self._caller_stream is not None:  # recorded into the caller's graph, on its stream
                with wp.ScopedStream(self._caller_stream, sync_enter=False):  # no wait on an uncaptured stream
                    self._step_body()
                return
            torch_stream = torch.cuda.current_stream(self.device)
            self.stream.wait_stream(torch_stream)  # the step reads the actions torch wrote
            with wp.ScopedStream(self.wp_stream):
                if not self.cfg.capture:
                    self._step_body()
                elif self._graph is None:
                    self._step_body()  # compile every module before capture
                    with wp.ScopedCapture(stream=self.wp_stream) as capture:
                        self._step_body()
                    self._graph = capture.graph
                else:
                    wp.capture_launch(self._graph, stream=self.wp_stream)
            torch_stream.wait_stream(self.stream)  # torch reads what the step wrote

    def step(self, actions: torch.Tensor) -> StepOut:
        """Apply actions (N, 12) for one control step; done worlds are reset and observed anew."""
        if actions.shape != (self.num_envs, self.num_actions):
            raise EnvError(f"actions must have shape ({self.num_envs}, {self.num_actions}), got {tuple(actions.shape)}")
        self.actions.copy_(actions)
        self._run_step()
        self._steps += 1
        if self._caller_stream is None and (self._steps % _CHECK_EVERY == 0 or self.device.type == "cpu"):
            self.check_errors()
        return StepOut(self.obs, self.final_obs, self.task_reward, self.reward_terms, self.done, self.timeout,
                       self.obstacles_passed)

    @contextmanager
    def captured_by_caller(self):
        """Within a caller's `torch.cuda.graph` capture (CUDA): steps record their launches on the capturing
        stream, as part of the caller's graph, and skip the host checks; call `check_errors` after a replay."""
        stream = wp.stream_from_torch(torch.cuda.current_stream(self.device))
        with wp.ScopedCapture(stream=stream, external=True, capture_mode=wp.CaptureMode.GLOBAL) as capture:
            self._caller_stream = stream
            try:
                yield capture
            finally:
                self._caller_stream = None

    def reset(self) -> torch.Tensor:
        """Reset every world; returns the observation buffer (N, num_obs)."""
        with wp.ScopedDevice(self.wp_device):
            self._sync_torch()
            self._launch_reset(self.b.all_true)
            self._launch_observe(self.b.obs)
            wp.synchronize_device(self.wp_device)
        return self.obs

    def set_skill(self, z: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Write skills z (N, skill_dim) for the masked worlds (all if None), also into the observation."""
        if self.skill_dim == 0:
            return
        if mask is None:
            self.skill.copy_(z)
        else:
            self.skill.copy_(torch.where(mask[:, None], z, self.skill))
        self.obs[:, K.OBS_BASE:].copy_(self.skill)

    def _sync_torch(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.current_stream(self.device).synchronize()

    # -----------------------------------------------------------------------------------------
    # errors, statistics, state
    # -----------------------------------------------------------------------------------------
    def check_errors(self) -> None:
        """Raise EnvError for non-finite actions, or for lost contacts/constraints in more than 1 % of the
        worlds since the last check (one host sync). Fewer such worlds (a rare blow-up) were reset and counted."""
        self._sync_torch()  # torch's stream waits for the step's; warp's copies below run on warp's own
        flags = int(self.b.error_flags.numpy()[0])
        overflow = int(self.b.overflow.numpy()[0]) & int(_OVERFLOW_ERRORS)
        # flags are zeroed on torch's stream, which the next step waits on; the next check names the overflow
        # kinds seen after this one
        wp.to_torch(self.b.overflow).zero_()
        if flags & 1:
            wp.to_torch(self.b.error_flags).zero_()
            raise EnvError("the policy produced non-finite actions (NaN or inf); they were replaced by 0")
        worlds = int(self.b.overflow_worlds.numpy()[0])
        new, self._overflow_checked = worlds - self._overflow_checked, worlds
        if new > max(1, self.num_envs // 100):
            peaks, lost = self.peaks(), f"{new} of {self.num_envs} worlds since the last check"
            if overflow & (mjw.OverflowType.NEFC | mjw.OverflowType.NJMAX_NNZ):
                raise EnvError(f"constraint overflow: {lost} needed more than njmax={self.njmax} constraints "
                               f"(peak seen {peaks['constraints_per_world']}); raise njmax in the course file")
            raise EnvError(f"contact overflow: {lost} had more than nconmax={self.nconmax} contacts "
                           f"(peak seen {peaks['contacts_per_world']}); raise nconmax in the course file")

    def peaks(self) -> dict:
        self._sync_torch()
        p = self.b.peaks.numpy()
        return {"contacts_per_world": int(p[0]), "constraints_per_world": int(p[1]), "contacts_total": int(p[2])}

    def nonfinite_resets(self) -> int:
        """Worlds reset so far because their state became non-finite."""
        self._sync_torch()
        return int(self.b.nonfinite.numpy()[0])

    def overflow_resets(self) -> int:
        """Worlds reset so far because they lost contacts or constraint rows (see check_errors)."""
        self._sync_torch()
        return int(self.b.overflow_worlds.numpy()[0])

    def state_dict(self) -> dict:
        """Everything needed to continue bit for bit (physics state, episode counters, RNG streams)."""
        self._sync_torch()
        names = ["last_actions", "command", "skill", "obs", "episode_step", "guideline_index", "rng_reset",
                 "rng_noise", "passed"]
        state = {k: wp.to_torch(getattr(self.b, k)).detach().cpu().clone() for k in names}
        for k in ("qpos", "qvel", "qacc_warmstart", "ctrl", "act", "time"):
            arr = getattr(self.d, k)
            state["d." + k] = wp.to_torch(arr).detach().cpu().clone()
        state["steps"] = self._steps
        return state

    def load_state_dict(self, state: dict) -> None:
        for k, v in state.items():
            if k == "steps":
                self._steps = int(v)
                continue
            arr = getattr(self.d, k[2:]) if k.startswith("d.") else getattr(self.b, k)
            wp.to_torch(arr).copy_(v.to(self.device))
        self._sync_torch()


def randomized_dynamics(mjm: mujoco.MjModel, n: int, seed: int) -> tuple[dict, dict]:
    """Per-world dynamics (paper, Table "Domain randomization"), drawn once from the seed: trunk mass + U[-1, 3] kg,
    robot friction x U[0, 2] (at least MIN_ROBOT_FRICTION), motor strength x U[0.9, 1.1] per joint. Returns the
    model fields, shaped (n, ...), and the drawn parameters by name."""
    rng = np.random.default_rng(seed + 12345)
    trunk = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    mass = np.tile(mjm.body_mass, (n, 1))
    mass[:, trunk] += rng.uniform(-1.0, 3.0, n)
    friction = np.tile(mjm.geom_friction, (n, 1, 1))
    robot = mjm.geom_bodyid != 0
    friction[:, robot, 0] = np.maximum(friction[:, robot, 0] * rng.uniform(0.0, 2.0, (n, 1)), MIN_ROBOT_FRICTION)
    strength = rng.uniform(0.9, 1.1, (n, mjm.nu, 1))
    gain = np.tile(mjm.actuator_gainprm, (n, 1, 1))
    bias = np.tile(mjm.actuator_biasprm, (n, 1, 1))
    gain[..., :1] *= strength
    bias[..., 1:3] *= strength
    fields = dict(zip(RANDOMIZED_FIELDS, (mass, friction, gain, bias), strict=True))
    params = {"trunk_mass": mass[:, trunk], "friction": friction[:, robot, 0][:, 0], "motor_strength": strength[..., 0]}
    return fields, params


def make_env(course: str | Course = "leap", num_envs: int = 4096, device: str = "auto", seed: int = 0,
             **overrides) -> ParkourEnv:
    """Build the environment of a course by name (or a loaded Course)."""
    if isinstance(course, str):
        course = load_course(course)
    cfg = replace(EnvConfig(), num_envs=num_envs, device=device, seed=seed, **overrides)
    return ParkourEnv(course, cfg)


def observation_layout(skill_dim: int = 1) -> list[tuple[str, int, int]]:
    """(name, start, end) of each slice of the observation vector."""
    out, start = [], 0
    for name, width in OBS_LAYOUT + (("skill", skill_dim),):
        out.append((name, start, start + width))
        start += width
    return out


__all__ = ["EnvConfig", "EnvError", "ParkourEnv", "StepOut", "make_env", "observation_layout", "JOINT_NAMES"]
