"""One world of a course in plain C MuJoCo (float64, no Warp, no torch): the deployment check of an export.

The numpy observation builder here is the one numpy implementation of `kernels._observe` (the kernel test
compares the two on random states). The episode follows the authors' evaluation protocol, as
`EnvConfig(evaluation=True)` does on MuJoCo Warp: spawn at the course's evaluation x, y 0, default pose;
command vx = the course's evaluation speed; only trunk contact and the timeout end the episode;
obstacles passed = `sdax.course.obstacles_passed` at the end (clip(floor(x / block_length) - 1, 0, n) for
obstacles back to back).
`sdax.env` is imported for `EnvConfig`'s defaults (Kp, Kd, torque limit, substeps, action scale) only.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from sdax.course import Course, Scene, build_scene, configure_actuators, load_course, obstacles_passed
from sdax.env import EnvConfig

OBS_BASE = 64  # observation width without the skill (kernels.OBS_BASE; kernels imports Warp)
NUM_JOINTS = 12
COMMAND_SCALE = np.array([2.0, 2.0, 0.25])  # vx, vy, yaw rate


def _rpy(quat: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (ZYX) of a unit quaternion (w, x, y, z), as `kernels._rpy`."""
    w, x, y, z = quat
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def _rotation(quat: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix (base to world) of a unit quaternion (w, x, y, z)."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
    return mat.reshape(3, 3)


def observe(scene: Scene, qpos: np.ndarray, qvel: np.ndarray, command: np.ndarray, last_action: np.ndarray,
            skill: np.ndarray) -> np.ndarray:
    """The observation of one world, (64 + k,) float64; `kernels._observe` with the noise off.

    qpos (19,), qvel (18,), command (3,) vx, vy, yaw rate (unscaled), last_action (12,), skill (k,).
    """
    course = scene.course
    qpos, qvel = np.asarray(qpos, np.float64), np.asarray(qvel, np.float64)
    skill = np.asarray(skill, np.float64).reshape(-1)
    x, y = qpos[0], qpos[1]
    R = _rotation(qpos[3:7])
    obs = np.zeros(OBS_BASE + skill.size)
    obs[0:3] = qpos[0:3]                          # base position 3 (from the track start)
    obs[0] *= float(course.observe_base_x)        # x observed as 0 where the course says so
    obs[3:6] = _rpy(qpos[3:7])                    # base rotation 3
    obs[6:9] = 2.0 * R.T @ qvel[0:3]              # base velocity 3 (base frame, x2)
    obs[9:12] = 0.25 * qvel[3:6]                  # base angular velocity 3 (free joint: already base frame)
    obs[12:15] = R.T @ np.array([0.0, 0.0, -1.0])  # gravity projection 3
    obs[15:18] = COMMAND_SCALE * np.asarray(command, np.float64)  # velocity command 3
    obs[18:30] = qpos[7:19] - scene.default_qpos  # joint positions 12 (minus the default pose)
    obs[30:42] = 0.05 * qvel[6:18]                # joint velocities 12 (x0.05)
    obs[42:54] = last_action                      # previous action 12
    ahead = [ob for ob in scene.obstacles if ob[1] > x]  # first obstacle whose end is ahead
    if ahead:
        start, _, kind, prop0, prop1 = ahead[0]
        obs[54], obs[55], obs[56], kind = start - x, prop0, prop1, int(kind)  # distance 1, properties 2
    else:
        obs[54], obs[55], obs[56], kind = course.track_length + 2 * course.block_length - x, 0.0, 0.0, 0
    obs[57 + kind] = 1.0                          # obstacle type one-hot 5
    obs[62] = 0.5 * course.track_width - y        # sidewall distance 2 (left, right)
    obs[63] = 0.5 * course.track_width + y
    obs[64:] = skill                              # skill k
    return obs


def _trunk_touches_terrain(data: mujoco.MjData, trunk: np.ndarray, terrain: np.ndarray) -> bool:
    """Whether a contact of the last physics step pairs a trunk geom with a terrain geom."""
    geoms = data.contact.geom[:data.ncon]
    a, b = np.isin(geoms[:, 0], trunk), np.isin(geoms[:, 1], terrain)
    c, d = np.isin(geoms[:, 0], terrain), np.isin(geoms[:, 1], trunk)
    return bool(np.any((a & b) | (c & d)))


def make_world(course: str | Course, cfg: EnvConfig | None = None) -> tuple[Scene, mujoco.MjData]:
    """The compiled scene with the environment's actuators, and one MjData at the evaluation spawn."""
    course = load_course(course) if isinstance(course, str) else course
    cfg = cfg or EnvConfig()
    scene = build_scene(course)
    configure_actuators(scene.model, cfg.kp, cfg.kd, cfg.torque_limit)  # the PD servos of ParkourEnv
    data = mujoco.MjData(scene.model)
    reset(scene, data)
    return scene, data


def reset(scene: Scene, data: mujoco.MjData) -> None:
    """The evaluation spawn: the home keyframe (default pose, ctrl = default) at x = eval_spawn_x, y = 0."""
    mujoco.mj_resetDataKeyframe(scene.model, data, 0)
    data.qpos[0] = scene.course.eval_spawn_x
    data.qpos[1] = 0.0


def run_policy_episode(policy_fn: Callable[[np.ndarray], np.ndarray], course: str | Course, skill,
                       max_steps: int | None = None, cfg: EnvConfig | None = None) -> dict:
    """One evaluation episode in C MuJoCo; policy_fn maps an observation (64 + k,) to 12 actions.

    Returns obstacles_passed, final_x (m from the track start), steps (policy steps run) and cause
    ('trunk_contact', 'timeout' or 'non_finite', the names of `kernels.TERMINATION_NAMES`).
    max_steps: policy steps before the timeout (default: the course's episode length).
    """
    cfg = cfg or EnvConfig()
    scene, data = make_world(course, cfg)
    course, model = scene.course, scene.model
    skill = np.asarray(skill, np.float64).reshape(-1)
    limit = max_steps if max_steps is not None else int(round(course.episode_length_s / cfg.dt))
    command = np.array([course.eval_command_vx, 0.0, 0.0])
    last_action = np.zeros(NUM_JOINTS)
    x = float(data.qpos[0])
    obs = observe(scene, data.qpos, data.qvel, command, last_action, skill)
    step, cause = 0, "timeout"
    while step < limit:
        action = np.asarray(policy_fn(obs), np.float64).reshape(NUM_JOINTS)
        action = np.where(np.isfinite(action), action, 0.0)  # as kernels._set_targets
        data.ctrl[:NUM_JOINTS] = scene.default_qpos + cfg.action_scale * action
        trunk = False
        for _ in range(cfg.substeps):
            mujoco.mj_step(model, data)
            trunk |= _trunk_touches_terrain(data, scene.trunk_geoms, scene.terrain_geoms)
        step += 1
        last_action = action
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            cause = "non_finite"
            break
        x = float(data.qpos[0])
        if trunk:
            cause = "trunk_contact"
            break
        obs = observe(scene, data.qpos, data.qvel, command, last_action, skill)
    return {"obstacles_passed": int(obstacles_passed(x, course)), "final_x": x, "steps": step, "cause": cause}
