"""Can the simulated A1 clear the leap course's first gap at all, with the training actuators?

    python scripts/leap_jump_check.py [--phases 5] [--generations 40] [--population 64] [--seed 0] [--warp]

A physics check, not a policy: an open-loop jump from standing at the gap's edge (phases of joint
targets, each `default + action_scale * a` with |a| <= 1, the range of the policy's tanh mean; left and right
legs alike), searched with the cross-entropy method in C MuJoCo on the leap course's scene with the
environment's PD servos (Kp, Kd, torque limit, 4 substeps of 0.005 s per control step). The jump clears the gap
when, 1.5 s after its last phase, every foot stands beyond the gap on the track, the trunk never touched
the terrain and the base is upright. `--warp` replays the best jump in MuJoCo Warp (the training simulator, CPU device).
Prints one JSON line: whether it cleared, where the base and the feet ended, and the jump's parameters.
"""

from __future__ import annotations

import argparse
import json

import mujoco
import numpy as np

from sdax.course import load_course
from sdax.env import EnvConfig
from sdax.mjc import _trunk_touches_terrain, make_world

LEGS = {"front": (1, 2, 4, 5), "rear": (7, 8, 10, 11)}  # thigh, calf of the right and the left leg
FEET = ("FR_foot", "FL_foot", "RR_foot", "RL_foot")
EDGE_GAP = 0.03  # the front feet start this far before the gap (m)
SETTLE_STEPS, LAND_STEPS = 25, 75  # control steps standing before the jump and after its last phase
CFG = EnvConfig()  # the training actuators, action scale and substeps


def targets(scene, a: np.ndarray) -> np.ndarray:
    """Joint targets of one phase: a = (front thigh, front calf, rear thigh, rear calf), clipped to [-1, 1]."""
    a = np.clip(a, -1.0, 1.0)
    full = np.zeros(12)
    full[list(LEGS["front"])] = np.tile(a[:2], 2)
    full[list(LEGS["rear"])] = np.tile(a[2:], 2)
    return scene.default_qpos + CFG.action_scale * full


def plan(params: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """params (5 * phases,): 4 actions per phase, then each phase's control steps (1 to 25)."""
    phases = params.size // 5
    steps = np.clip(np.round(params[phases * 4:]), 1, 25).astype(int)
    return list(zip(params[:phases * 4].reshape(phases, 4), steps, strict=True))


def start(scene, data) -> None:
    """The home pose at rest, the front feet EDGE_GAP before the first gap."""
    mujoco.mj_resetDataKeyframe(scene.model, data, 0)
    mujoco.mj_forward(scene.model, data)
    front = max(data.body(f).xpos[0] for f in FEET[:2]) - data.qpos[0]
    data.qpos[0] = scene.obstacles[0, 0] - EDGE_GAP - front
    mujoco.mj_forward(scene.model, data)


def schedule(scene, params: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """(joint targets, control steps): stand, the jump's phases, then the default pose to land."""
    jump_phases = [(targets(scene, a), n) for a, n in plan(params)]
    return [(scene.default_qpos, SETTLE_STEPS), *jump_phases, (scene.default_qpos, LAND_STEPS)]


def simulate(scene, data, params: np.ndarray, set_targets, physics_step) -> dict:
    """Run the jump's schedule from the state in `data` (see `start`): `set_targets(q)` per phase,
    `physics_step()` per substep (it leaves the new state in `data`); returns what happened."""
    trunk = False
    for target, n in schedule(scene, params):
        set_targets(target)
        for _ in range(n * CFG.substeps):
            physics_step()
            trunk |= _trunk_touches_terrain(data, scene.trunk_geoms, scene.terrain_geoms)
    return outcome(scene, data, trunk)


def jump(scene, data, params: np.ndarray) -> dict:
    """One open-loop jump in C MuJoCo from the edge of the first gap."""
    start(scene, data)

    def set_targets(target):
        data.ctrl[:12] = target

    return simulate(scene, data, params, set_targets, lambda: mujoco.mj_step(scene.model, data))


def outcome(scene, data, trunk: bool) -> dict:
    """Cleared: every foot beyond the gap and on the track (its top is z = 0), no trunk contact, upright."""
    mujoco.mj_forward(scene.model, data)
    feet = [data.body(f).xpos for f in FEET]
    gap_end = float(scene.obstacles[0, 1])
    upright = bool(abs(data.qpos[3]) > 0.9)  # w of the base quaternion: tilted less than about 50 degrees
    cleared = bool(min(f[0] for f in feet) > gap_end and all(f[2] > -0.05 for f in feet) and not trunk and upright)
    return {"cleared": cleared, "base_x": float(data.qpos[0]), "base_z": float(data.qpos[2]),
            "feet_x": [float(f[0]) for f in feet], "trunk_contact": bool(trunk), "upright": upright,
            "gap_end": gap_end}


def score(result: dict) -> float:
    """How far behind the gap the rearmost foot stands, minus 1 for a crash."""
    return min(result["feet_x"]) - result["gap_end"] - (0.0 if result["cleared"] else 1.0)


def search(phases: int, generations: int, population: int, seed: int) -> tuple[np.ndarray, dict]:
    scene, data = make_world(load_course("leap"))
    rng = np.random.default_rng(seed)
    mean = np.concatenate([np.zeros(phases * 4), [10.0] + [5.0] * (phases - 1)])
    std = np.concatenate([np.full(phases * 4, 0.8), [5.0] + [3.0] * (phases - 1)])
    elite_count = max(2, population // 8)
    best, best_score = mean, -np.inf
    for _ in range(generations):
        pop = mean + std * rng.standard_normal((population, mean.size))
        scores = np.array([score(jump(scene, data, p)) for p in pop])
        order = np.argsort(scores)
        if scores[order[-1]] > best_score:
            best, best_score = pop[order[-1]], scores[order[-1]]
        elite = pop[order[-elite_count:]]
        mean, std = elite.mean(0), elite.std(0) + 0.02
    return best, jump(scene, data, best)


def replay_in_warp(params: np.ndarray) -> dict:
    """The same jump in MuJoCo Warp on the CPU device, one world."""
    import mujoco_warp as mjw
    import warp as wp

    scene, data = make_world(load_course("leap"))
    start(scene, data)
    with wp.ScopedDevice("cpu"):
        m = mjw.put_model(scene.model)
        d = mjw.put_data(scene.model, data, nconmax=scene.course.nconmax, njmax=scene.course.njmax)

        def set_targets(target):
            ctrl = d.ctrl.numpy()
            ctrl[0, :12] = target
            d.ctrl.assign(ctrl)

        def physics_step():
            mjw.step(m, d)
            mjw.get_data_into(data, scene.model, d)

        return simulate(scene, data, params, set_targets, physics_step)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phases", type=int, default=5, help="phases of joint targets after standing")
    parser.add_argument("--generations", type=int, default=40)
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--warp", action="store_true", help="replay the best jump in MuJoCo Warp too")
    args = parser.parse_args()
    params, result = search(args.phases, args.generations, args.population, args.seed)
    report = {"mujoco": result, "params": np.round(params, 3).tolist()}
    if args.warp:
        report["mujoco_warp"] = replay_in_warp(params)
    print(json.dumps(report))


if __name__ == "__main__":
    main()
