"""Warp kernels of the parkour environment: PD targets, reward terms, terminations, progress,
observations and masked resets. One thread per world unless noted (`worldid = wp.tid()`).

Joint order is FR, FL, RR, RL (hip, thigh, calf): qpos[7:19], qvel[6:18], ctrl[0:12].
Every kernel here has a numpy twin in tests/test_kernels.py.
"""

import warp as wp

NUM_JOINTS = 12
NUM_TERMS = 7  # reward-term columns, in REWARD_TERMS order
REWARD_TERMS = ("tracking_ang_vel", "lin_vel", "alive", "energy", "dof_pos_limits", "torque_limits", "guideline")
OBS_BASE = 64  # observation width without the skill (Table: A1 robot observations)

vec7 = wp.types.vector(length=7, dtype=float)

# termination bits (the `done_cause` array and the enabled-terminations mask)
TERM_TRUNK = 1
TERM_ROLL = 2
TERM_PITCH = 4
TERM_Z_LOW = 8
TERM_Z_HIGH = 16
TERM_OUT_OF_TRACK = 32
TERM_TIMEOUT = 64
TERM_NONFINITE = 128
TERM_OVERFLOW = 256  # the world lost contacts or constraint rows (nconmax / njmax): its physics is wrong
TERMINATION_NAMES = {
    TERM_TRUNK: "trunk_contact", TERM_ROLL: "roll", TERM_PITCH: "pitch", TERM_Z_LOW: "z_low",
    TERM_Z_HIGH: "z_high", TERM_OUT_OF_TRACK: "out_of_track", TERM_TIMEOUT: "timeout", TERM_NONFINITE: "non_finite",
    TERM_OVERFLOW: "overflow",
}


@wp.func
def _rpy(w: float, x: float, y: float, z: float) -> wp.vec3:
    """Roll, pitch, yaw (ZYX convention) of the quaternion (w, x, y, z)."""
    roll = wp.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = wp.clamp(2.0 * (w * y - z * x), -1.0, 1.0)
    pitch = wp.asin(s)
    yaw = wp.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return wp.vec3(roll, pitch, yaw)


@wp.func
def _rotate_inverse(w: float, x: float, y: float, z: float, v: wp.vec3) -> wp.vec3:
    """R^T v for the rotation of the unit quaternion (w, x, y, z): a world vector in the base frame."""
    q = wp.quat(x, y, z, w)  # warp stores (x, y, z, w)
    return wp.quat_rotate_inv(q, v)


@wp.kernel
def _set_targets(
    # In:
    actions: wp.array2d(dtype=float),        # (nworld, 12) policy actions
    default_qpos: wp.array(dtype=float),     # (12,)
    action_scale: float,
    # Out:
    ctrl: wp.array2d(dtype=float),           # (nworld, nu) PD position targets
    last_actions: wp.array2d(dtype=float),   # (nworld, 12) the action used (non-finite -> 0), observed next
    energy_acc: wp.array(dtype=float),       # (nworld,) zeroed
    torque_acc: wp.array(dtype=float),       # (nworld,) zeroed
    trunk_contact: wp.array(dtype=int),      # (nworld,) zeroed
    error_flags: wp.array(dtype=int),        # (1,) bit 0: a non-finite action arrived
):
    worldid = wp.tid()
    for j in range(NUM_JOINTS):
        a = actions[worldid, j]
        if not wp.isfinite(a):
            a = 0.0
            error_flags[0] = error_flags[0] | 1
        last_actions[worldid, j] = a
        ctrl[worldid, j] = default_qpos[j] + action_scale * a
    energy_acc[worldid] = 0.0
    torque_acc[worldid] = 0.0
    trunk_contact[worldid] = 0


@wp.kernel
def _accumulate_substep(
    # In:
    qvel: wp.array2d(dtype=float),           # (nworld, nv)
    actuator_force: wp.array2d(dtype=float),  # (nworld, nu) applied torque (after the actuator's clamp)
    torque_limit: float,
    # Out:
    energy_acc: wp.array(dtype=float),       # (nworld,) += sum_j (tau_j qdot_j)^2
    torque_acc: wp.array(dtype=float),       # (nworld,) += sum_j max(|tau_j| - limit, 0)
):
    # The excess is taken on the applied torque, as in the authors' code, whose PD targets are clipped so the
    # torque stays inside the limit: the term only bites when the reward's limit is below the actuator clamp.
    worldid = wp.tid()
    energy = float(0.0)
    excess = float(0.0)
    for j in range(NUM_JOINTS):
        qd = qvel[worldid, 6 + j]
        tau = actuator_force[worldid, j]
        p = tau * qd
        energy += p * p
        excess += wp.max(wp.abs(tau) - torque_limit, 0.0)
    energy_acc[worldid] = energy_acc[worldid] + energy
    torque_acc[worldid] = torque_acc[worldid] + excess


@wp.kernel
def _contacts(
    # In:
    nacon: wp.array(dtype=int),              # (1,) contacts found in all worlds
    contact_geom: wp.array(dtype=wp.vec2i),  # (naconmax,)
    contact_worldid: wp.array(dtype=int),    # (naconmax,)
    geom_kind: wp.array(dtype=int),          # (ngeom,) 0 robot, 1 terrain, 2 trunk
    naconmax: int,
    # Out:
    trunk_contact: wp.array(dtype=int),      # (nworld,) set to 1 on trunk-terrain contact
    contact_count: wp.array(dtype=int),      # (nworld,) += contacts of the world
):
    conid = wp.tid()
    if conid >= wp.min(nacon[0], naconmax):
        return
    worldid = contact_worldid[conid]
    g = contact_geom[conid]
    k0 = geom_kind[g[0]]
    k1 = geom_kind[g[1]]
    wp.atomic_add(contact_count, worldid, 1)
    if (k0 == 2 and k1 == 1) or (k0 == 1 and k1 == 2):
        trunk_contact[worldid] = 1


@wp.kernel
def _track_peaks(
    # In:
    nacon: wp.array(dtype=int),              # (1,)
    nefc: wp.array(dtype=int),               # (nworld,)
    contact_count: wp.array(dtype=int),      # (nworld,)
    overflow: wp.array(dtype=int),           # (nworld,) mujoco_warp's overflow bits
    # Out:
    peaks: wp.array(dtype=int),              # (3,) max contacts per world, max constraints per world, max nacon
    overflow_any: wp.array(dtype=int),       # (1,) OR of every world's overflow bits
):
    worldid = wp.tid()
    if overflow[worldid] != 0:
        wp.atomic_or(overflow_any, 0, overflow[worldid])
    wp.atomic_max(peaks, 0, contact_count[worldid])
    wp.atomic_max(peaks, 1, nefc[worldid])
    if worldid == 0:
        wp.atomic_max(peaks, 2, nacon[0])


@wp.func
def _engaged(x: float, obstacles: wp.array2d(dtype=float), track_end: float) -> wp.vec4:
    """(distance, type id, property 0, property 1) of the first obstacle whose end is ahead of x."""
    for i in range(obstacles.shape[0]):
        if obstacles[i, 1] > x:
            return wp.vec4(obstacles[i, 0] - x, obstacles[i, 2], obstacles[i, 3], obstacles[i, 4])
    return wp.vec4(track_end - x, 0.0, 0.0, 0.0)


@wp.kernel
def _observe(
    # In:
    qpos: wp.array2d(dtype=float),           # (nworld, nq)
    qvel: wp.array2d(dtype=float),           # (nworld, nv)
    command: wp.array2d(dtype=float),        # (nworld, 3)
    last_actions: wp.array2d(dtype=float),   # (nworld, 12)
    skill: wp.array2d(dtype=float),          # (nworld, skill_dim)
    default_qpos: wp.array(dtype=float),     # (12,)
    obstacles: wp.array2d(dtype=float),      # (nobstacle, 5)
    noise_scale: wp.array(dtype=float),      # (64,) uniform +-scale noise per observation entry
    rng_seed: int,
    rng_step: wp.array(dtype=int),           # (nworld,) advances the noise stream
    track_width: float,
    track_end: float,
    observe_x: float,                        # 1: base x from the track start; 0: observed as 0
    noise_on: int,
    fresh: wp.array(dtype=bool),             # (nworld,) observe these worlds; copy the others from `kept`
    kept: wp.array2d(dtype=float),           # (nworld, 64 + skill_dim) rows for worlds not in `fresh`, and
                                             # for worlds whose state is not finite
    # Out:
    obs: wp.array2d(dtype=float),            # (nworld, 64 + skill_dim)
):
    worldid = wp.tid()
    if not fresh[worldid]:  # not reset this step: the observation is the final one already computed
        for i in range(obs.shape[1]):
            obs[worldid, i] = kept[worldid, i]
        return
    w = qpos[worldid, 3]
    x = qpos[worldid, 4]
    y = qpos[worldid, 5]
    z = qpos[worldid, 6]
    px = qpos[worldid, 0]
    py = qpos[worldid, 1]
    rpy = _rpy(w, x, y, z)
    v_world = wp.vec3(qvel[worldid, 0], qvel[worldid, 1], qvel[worldid, 2])
    v_base = _rotate_inverse(w, x, y, z, v_world)
    gravity = _rotate_inverse(w, x, y, z, wp.vec3(0.0, 0.0, -1.0))
    eng = _engaged(px, obstacles, track_end)

    # base position 3 (x, y, z from the track start; x observed as 0 where the course says so)
    obs[worldid, 0] = observe_x * px
    obs[worldid, 1] = py
    obs[worldid, 2] = qpos[worldid, 2]
    # base rotation 3 (roll, pitch, yaw)
    obs[worldid, 3] = rpy[0]
    obs[worldid, 4] = rpy[1]
    obs[worldid, 5] = rpy[2]
    # base velocity 3 (base frame, x2 as in parkour's proprioception)
    obs[worldid, 6] = 2.0 * v_base[0]
    obs[worldid, 7] = 2.0 * v_base[1]
    obs[worldid, 8] = 2.0 * v_base[2]
    # base angular velocity 3 (base frame, x0.25)
    obs[worldid, 9] = 0.25 * qvel[worldid, 3]
    obs[worldid, 10] = 0.25 * qvel[worldid, 4]
    obs[worldid, 11] = 0.25 * qvel[worldid, 5]
    # gravity projection 3
    obs[worldid, 12] = gravity[0]
    obs[worldid, 13] = gravity[1]
    obs[worldid, 14] = gravity[2]
    # velocity command 3 (vx, vy, yaw rate scaled 2, 2, 0.25)
    obs[worldid, 15] = 2.0 * command[worldid, 0]
    obs[worldid, 16] = 2.0 * command[worldid, 1]
    obs[worldid, 17] = 0.25 * command[worldid, 2]
    for j in range(NUM_JOINTS):
        # joint positions 12 (minus the default pose), joint velocities 12 (x0.05), previous action 12
        obs[worldid, 18 + j] = qpos[worldid, 7 + j] - default_qpos[j]
        obs[worldid, 30 + j] = 0.05 * qvel[worldid, 6 + j]
        obs[worldid, 42 + j] = last_actions[worldid, j]
    # distance to obstacle 1, obstacle properties 2
    obs[worldid, 54] = eng[0]
    obs[worldid, 55] = eng[2]
    obs[worldid, 56] = eng[3]
    # obstacle one-hot 5
    kind = int(eng[1])
    for k in range(5):
        obs[worldid, 57 + k] = wp.where(k == kind, 1.0, 0.0)
    # sidewall distance 2 (left, right)
    obs[worldid, 62] = 0.5 * track_width - py
    obs[worldid, 63] = 0.5 * track_width + py
    # skill
    for k in range(skill.shape[1]):
        obs[worldid, 64 + k] = skill[worldid, k]

    if noise_on != 0:
        state = wp.rand_init(rng_seed + 7919 * rng_step[worldid], worldid)
        for i in range(64):
            obs[worldid, i] = obs[worldid, i] + noise_scale[i] * (2.0 * wp.randf(state) - 1.0)
        rng_step[worldid] = rng_step[worldid] + 1

    # a world whose physics blew up (the env resets it) keeps its `kept` row: s' = s, not NaN
    finite = int(1)
    for i in range(obs.shape[1]):
        if not wp.isfinite(obs[worldid, i]):
            finite = 0
    if finite == 0:
        for i in range(obs.shape[1]):
            obs[worldid, i] = kept[worldid, i]


@wp.kernel
def _evaluate(
    # In:
    qpos: wp.array2d(dtype=float),           # (nworld, nq)
    qvel: wp.array2d(dtype=float),           # (nworld, nv)
    command: wp.array2d(dtype=float),        # (nworld, 3)
    energy_acc: wp.array(dtype=float),       # (nworld,)
    torque_acc: wp.array(dtype=float),       # (nworld,)
    trunk_contact: wp.array(dtype=int),      # (nworld,)
    joint_low: wp.array(dtype=float),        # (12,) soft lower limits
    joint_high: wp.array(dtype=float),       # (12,) soft upper limits
    limit_count: int,                        # 1: dof_pos_limits counts joints outside, 0: sums their excess
    scales: wp.array(dtype=float),           # (NUM_TERMS,) coefficients (dt included)
    guideline: wp.array(dtype=wp.vec3),      # (npoints,)
    guideline_reach: float,
    obstacles: wp.array2d(dtype=float),      # (nobstacle, 5) start, end, type id, properties
    gap_kind: float,                         # type id of gaps, over which z_low is not checked
    gap_margin: float,                       # ... while the base is within this of a gap (trunk half-length)
    limits: wp.vec4,                         # roll, pitch, z_low, z_high
    out_of_track: float,
    enabled: int,                            # termination bits that end episodes
    substeps: float,
    block_length: float,
    num_obstacles: float,
    spacing: float,                          # blocks from one obstacle to the next
    max_steps: int,
    overflow: wp.array(dtype=int),           # (nworld,) mujoco_warp's overflow bits (the reset clears them)
    overflow_errors: int,                    # the bits that mean lost contacts or constraints
    # In/Out:
    episode_step: wp.array(dtype=int),       # (nworld,) += 1
    guideline_index: wp.array(dtype=int),    # (nworld,)
    # Out:
    terms: wp.array2d(dtype=float),          # (nworld, NUM_TERMS) scaled reward terms
    task_reward: wp.array(dtype=float),      # (nworld,)
    done: wp.array(dtype=bool),              # (nworld,)
    timeout: wp.array(dtype=bool),           # (nworld,)
    done_cause: wp.array(dtype=int),         # (nworld,) termination bits that fired
    passed: wp.array(dtype=float),           # (nworld,) obstacles passed this episode
    base_x: wp.array(dtype=float),           # (nworld,) base x from the track start (kept while not finite)
    nonfinite_count: wp.array(dtype=int),    # (1,) worlds reset for a non-finite state
    overflow_count: wp.array(dtype=int),     # (1,) worlds reset for lost contacts or constraints
):
    worldid = wp.tid()
    finite = int(1)
    for i in range(qpos.shape[1]):
        if not wp.isfinite(qpos[worldid, i]):
            finite = 0
    for i in range(qvel.shape[1]):
        if not wp.isfinite(qvel[worldid, i]):
            finite = 0

    px = qpos[worldid, 0]
    py = qpos[worldid, 1]
    pz = qpos[worldid, 2]
    rpy = _rpy(qpos[worldid, 3], qpos[worldid, 4], qpos[worldid, 5], qpos[worldid, 6])

    # Table: task rewards (unscaled)
    r_ang = wp.exp(-wp.abs(qvel[worldid, 5]))
    r_lin = wp.abs(qvel[worldid, 0] - command[worldid, 0])
    r_energy = energy_acc[worldid] / substeps
    r_torque = torque_acc[worldid] / substeps
    r_limits = float(0.0)
    for j in range(NUM_JOINTS):
        q = qpos[worldid, 7 + j]
        excess = wp.max(q - joint_high[j], 0.0) + wp.max(joint_low[j] - q, 0.0)
        if limit_count != 0:
            excess = wp.where(excess > 0.0, 1.0, 0.0)
        r_limits += excess
    r_guide = float(0.0)
    npoints = guideline.shape[0]
    if npoints > 0:
        gi = guideline_index[worldid]
        base = wp.vec3(px, py, pz)
        dist = wp.length(base - guideline[gi])
        if dist < guideline_reach and gi < npoints - 1:
            gi = gi + 1
            dist = wp.length(base - guideline[gi])
        guideline_index[worldid] = gi
        r_guide = wp.exp(-dist)

    raw = vec7(r_ang, r_lin, 1.0, r_energy, r_limits, r_torque, r_guide)
    total = float(0.0)
    for t in range(NUM_TERMS):
        v = raw[t] * scales[t]
        if finite == 0:
            v = 0.0
        terms[worldid, t] = v
        total += v
    task_reward[worldid] = total

    # terminations
    step = episode_step[worldid] + 1
    episode_step[worldid] = step
    cause = int(0)
    if trunk_contact[worldid] != 0:
        cause = cause | 1
    if wp.abs(rpy[0]) > limits[0]:
        cause = cause | 2
    if wp.abs(rpy[1]) > limits[1]:
        cause = cause | 4
    low = int(pz < limits[2])
    for i in range(obstacles.shape[0]):  # as the authors: over a gap the base may dip below z_low and recover
        if obstacles[i, 2] == gap_kind and px > obstacles[i, 0] - gap_margin and px < obstacles[i, 1] + gap_margin:
            low = 0
    if low != 0:
        cause = cause | 8
    if pz > limits[3]:
        cause = cause | 16
    if 2.0 * wp.abs(py) > out_of_track:
        cause = cause | 32
    if step >= max_steps:
        cause = cause | 64
    cause = cause & enabled
    if finite == 0:
        cause = cause | 128
        wp.atomic_add(nonfinite_count, 0, 1)
    if (overflow[worldid] & overflow_errors) != 0:
        cause = cause | 256
        wp.atomic_add(overflow_count, 0, 1)
    done_cause[worldid] = cause
    done[worldid] = cause != 0
    timeout[worldid] = cause == 64

    # obstacle progress, the authors' count: clip(floor(x / block_length) - 1, 0, n), with obstacles `spacing`
    # blocks apart clip(floor((floor(x / block_length) - 2) / spacing) + 1, 0, n) (sdax.course.obstacles_passed).
    # The reset leaves it, so after a step it is the ended episode's count in the worlds that were reset.
    if finite != 0:
        blocks = wp.floor(px / block_length)
        passed[worldid] = wp.clamp(wp.floor((blocks - 2.0) / spacing) + 1.0, 0.0, num_obstacles)
        base_x[worldid] = px  # as `passed`, the ended episode's where the world was reset (the observed x may be 0)


@wp.kernel
def _reset(
    # In:
    done: wp.array(dtype=bool),              # (nworld,)
    qpos0: wp.array(dtype=float),            # (nq,) the home keyframe
    default_qpos: wp.array(dtype=float),     # (12,)
    spawn: wp.vec4,                          # x low, x high, y low, y high
    joint_scale: wp.vec2,                    # initial joint positions x U[low, high] of the default
    start_vel: wp.vec2,                      # initial base (6 dofs) and joint velocities U[-v, v]
    command_range: wp.vec2,                  # vx low, high
    rng_seed: int,
    # In/Out:
    rng_step: wp.array(dtype=int),           # (nworld,)
    # Out:
    qpos: wp.array2d(dtype=float),           # (nworld, nq)
    qvel: wp.array2d(dtype=float),           # (nworld, nv)
    qacc_warmstart: wp.array2d(dtype=float),  # (nworld, nv)
    ctrl: wp.array2d(dtype=float),           # (nworld, nu)
    command: wp.array2d(dtype=float),        # (nworld, 3)
    last_actions: wp.array2d(dtype=float),   # (nworld, 12)
    episode_step: wp.array(dtype=int),       # (nworld,)
    guideline_index: wp.array(dtype=int),    # (nworld,)
    overflow: wp.array(dtype=int),           # (nworld,) mujoco_warp's overflow bits, cleared
):
    worldid = wp.tid()
    if not done[worldid]:
        return
    overflow[worldid] = 0
    state = wp.rand_init(rng_seed + 104729 * rng_step[worldid], worldid + 1000003)
    rng_step[worldid] = rng_step[worldid] + 1
    for i in range(qpos.shape[1]):
        qpos[worldid, i] = qpos0[i]
    qpos[worldid, 0] = spawn[0] + (spawn[1] - spawn[0]) * wp.randf(state)
    qpos[worldid, 1] = spawn[2] + (spawn[3] - spawn[2]) * wp.randf(state)
    for j in range(NUM_JOINTS):
        s = joint_scale[0] + (joint_scale[1] - joint_scale[0]) * wp.randf(state)
        qpos[worldid, 7 + j] = default_qpos[j] * s
        ctrl[worldid, j] = default_qpos[j]
        last_actions[worldid, j] = 0.0
    for i in range(qvel.shape[1]):
        v = start_vel[0]
        if i >= 6:
            v = start_vel[1]
        qvel[worldid, i] = v * (2.0 * wp.randf(state) - 1.0)
        qacc_warmstart[worldid, i] = 0.0
    command[worldid, 0] = command_range[0] + (command_range[1] - command_range[0]) * wp.randf(state)
    command[worldid, 1] = 0.0
    command[worldid, 2] = 0.0
    episode_step[worldid] = 0
    guideline_index[worldid] = 0

