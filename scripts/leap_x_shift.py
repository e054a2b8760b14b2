"""Does a leap_x policy take off where the track tells it to, or where it took off before? The observation holds the
base x from the track start (the paper's "base position"), so a policy can tie its take-off to x ~ 2 m, where the
first gap is, and then run into the second one at x ~ 4 m, whose obstacle features read the same.

    python scripts/leap_x_shift.py RUN [--skills 100] [--shift 2.0] [--start 0.5] [--device cpu]

Evaluates the run as `sdax evaluate-skills` does (one repeat, its skills and seed) three times: as it is; with the
observed base x moved back by SHIFT metres for every gap whose far edge lies at least START metres behind the base,
so that the run-up to each later gap reads, in x, as the run-up to the first one (SHIFT defaults to the course's
block length, the distance from one gap to the next); and with the base x observed as 0 all along (as
courses/leap.toml observes it). Nothing else in the observation changes, and the simulation does not. Prints
one JSON line per evaluation: which x the policy saw, both success ratios, obstacles passed and the episodes by
obstacles passed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from sdax.course import OBSTACLE_IDS
from sdax.env import observation_layout
from sdax.evaluate import EvalConfig, evaluate_policy, evaluation_env, load_policy
from sdax.train import load_run_config


def shifted_x(x: torch.Tensor, edges: torch.Tensor, shift: float, start: float) -> torch.Tensor:
    """x (N,) moved back by `shift` for each far edge in `edges` (G,) at least `start` behind it."""
    behind = (x[:, None] >= edges[None, :] + start).sum(1)
    return x - shift * behind


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--skills", type=int, default=100)
    parser.add_argument("--shift", type=float, default=None, help="metres per gap behind (default: block length)")
    parser.add_argument("--start", type=float, default=0.5, help="metres past a gap's far edge where it applies")
    parser.add_argument("--episode-length", type=float, default=None, help="seconds (default: the course's)")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()

    tcfg = load_run_config(args.run)
    ecfg = EvalConfig(skills=args.skills, repeats=1, device=args.device, episode_length_s=args.episode_length)
    env = evaluation_env(tcfg.course, ecfg, tcfg.skill.skill_dim)
    _, learner, state, _ = load_policy(args.run, None, env)
    obstacles = env.scene.obstacles.reshape(-1, 5)
    edges = torch.as_tensor(obstacles[obstacles[:, 2] == OBSTACLE_IDS["leap"], 1], device=env.device)
    shift = env.course.block_length if args.shift is None else args.shift
    x_index = next(start for name, start, _ in observation_layout(env.skill_dim) if name == "base_position")

    views = {"as it is": lambda x: x,
             f"moved back {shift:g} m per gap": lambda x: shifted_x(x, edges, shift, args.start),
             "0": torch.zeros_like}
    for name, view in views.items():
        def seen(obs: torch.Tensor, view=view) -> torch.Tensor:
            obs = obs.clone()
            obs[:, x_index] = view(obs[:, x_index])
            return learner.normalizer(obs)

        result = evaluate_policy(env, learner.actor, seen, ecfg)
        print(json.dumps({"run": str(args.run), "iteration": int(state.get("iteration", 0)), "x": name,
                          "shift": shift, "start": args.start, "skills": args.skills,
                          "every_gap_pct": result["success_all_obstacles_pct"]["mean"],
                          "any_gap_pct": result["success_any_obstacle_pct"]["mean"],
                          "obstacles_passed": result["obstacles_passed"]["mean"],
                          "episodes_by_obstacles_passed": result["episodes_by_obstacles_passed"],
                          "seconds": round(result["seconds"], 1)}), flush=True)


if __name__ == "__main__":
    main()
