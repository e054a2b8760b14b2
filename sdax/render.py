"""`sdax render`: a headless video of several skills of a trained run on its course (the one it is evaluated on),
tiles side by side; `sdax trace`: the same episodes as a CSV of the robot's state per control step.

The batched env runs one evaluation episode per skill (one world each, the authors' evaluation protocol,
deterministic mean action) and records every world's qpos per control step; C MuJoCo's `mujoco.Renderer`
then draws each recorded state on the course scene with a camera that follows that robot. Headless GL:
MUJOCO_GL defaults to egl (Mesa's software EGL works without a GPU); osmesa is the fallback to ask for.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco picks its GL backend at import

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

CONTROL_FPS = 50  # control dt 0.02 s
_BACKENDS = ("egl", "osmesa", "glfw")


class RenderError(RuntimeError):
    """Rendering cannot run here (the message says which setting or package to change)."""


def _ensure_gl_backend() -> str:
    """Make mujoco.Renderer use the backend MUJOCO_GL names, even if mujoco was imported before it was set."""
    from mujoco.rendering.classic import gl_context

    backend = os.environ.get("MUJOCO_GL", "egl").lower().strip() or "egl"
    if backend not in _BACKENDS:
        raise RenderError(f"MUJOCO_GL={backend!r}: use egl (default) or osmesa for headless rendering")
    if getattr(gl_context, "_MUJOCO_GL", backend) != backend:
        try:  # mujoco read MUJOCO_GL at its import, before this module set it: choose the backend now
            if backend == "egl":
                from mujoco.egl import GLContext
            elif backend == "osmesa":
                from mujoco.osmesa import GLContext
            else:
                from mujoco.glfw import GLContext
        except (ImportError, OSError, AttributeError) as exc:
            raise RenderError(f"MUJOCO_GL={backend}: cannot load the GL library ({exc})") from None
        gl_context.GLContext = GLContext
        gl_context._MUJOCO_GL = backend
    return backend


def default_skills(count: int, skill_dim: int, seed: int = 0) -> torch.Tensor:
    """Skills to show (count, skill_dim): a spread of N(0, 1) quantiles for 1-D skills, else N(0, I) draws."""
    if skill_dim == 1:
        q = (torch.arange(count, dtype=torch.float64) + 0.5) / count
        return (math.sqrt(2.0) * torch.erfinv(2 * q - 1)).float()[:, None]
    gen = torch.Generator().manual_seed(seed)
    return torch.randn(count, skill_dim, generator=gen)


def record_episodes(env, actor, normalizer, skills: torch.Tensor) -> dict:
    """One episode per world with its skill (N, k); returns per-step qpos (T+1, N, nq), progress and whether each
    world had ended, and `timeout` (N,): the episode ran to its time limit rather than being terminated.

    A world whose episode ended keeps its last state (the env resets it at once; that reset is not shown).
    Stops early once every world has ended.
    """
    import warp as wp

    qpos_view = wp.to_torch(env.d.qpos)  # (N, nq), zero-copy
    obs = env.reset()
    env.set_skill(skills)
    finished = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
    timeout = torch.zeros_like(finished)
    passed = torch.zeros(env.num_envs, device=env.device)
    frames_qpos = [qpos_view.detach().cpu().numpy().copy()]
    frames_passed = [passed.cpu().numpy().copy()]
    frames_done = [finished.cpu().numpy().copy()]
    with torch.no_grad():
        for _ in range(env.max_episode_steps):
            out = env.step(actor(normalizer(obs)))
            passed = torch.where(finished, passed, out.obstacles_passed)
            timeout |= out.timeout & ~finished
            finished |= out.done
            qpos = qpos_view.detach().cpu().numpy().copy()
            held = finished.cpu().numpy()
            qpos[held] = frames_qpos[-1][held]  # ended worlds: the state before their reset
            frames_qpos.append(qpos)
            frames_passed.append(passed.cpu().numpy().copy())
            frames_done.append(held.copy())
            obs = out.obs
            if bool(finished.all()):
                break
    return {"qpos": np.stack(frames_qpos), "passed": np.stack(frames_passed), "done": np.stack(frames_done),
            "timeout": timeout.cpu().numpy()}


def _simulate(run_dir: Path, skills: int, checkpoint: str | None, seconds: float | None, device: str, seed: int):
    """One evaluation episode per skill of a run on the course it is evaluated on (`default_skills`); returns
    (env, skills (S, k), `record_episodes`' record, checkpoint state, checkpoint path)."""
    from sdax.evaluate import EvalConfig, evaluation_env, load_policy
    from sdax.train import load_run_config

    if skills <= 0:
        raise RenderError(f"--skills must be > 0, got {skills}")
    if seconds is not None and seconds <= 0:
        raise RenderError(f"--seconds must be > 0, got {seconds}")
    tcfg = load_run_config(run_dir)
    ecfg = EvalConfig(skills=skills, device=device, seed=seed, episode_length_s=seconds)
    env = evaluation_env(tcfg.course, ecfg, tcfg.skill.skill_dim)
    _, learner, state, ckpt = load_policy(run_dir, checkpoint, env)
    z = default_skills(skills, env.skill_dim, seed)
    rec = record_episodes(env, learner.actor, learner.normalizer, z.to(env.device))
    return env, z, rec, state, ckpt


def _roll_pitch(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad) of MuJoCo quaternions (..., 4) in w, x, y, z order (intrinsic z-y-x angles)."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def run_trace(run_dir: str | Path, skills: int = 4, out: str | Path = "trace.csv", checkpoint: str | None = None,
              seconds: float | None = None, device: str = "cpu", seed: int = 0) -> dict:
    """One evaluation episode per skill, as `sdax render` runs them, written as a CSV of one row per control
    step and skill: time, skill, base position, forward speed, roll, pitch, obstacles passed, done (the episode
    is over: terminated or at its time limit; the state is then held), and the 12 joint angles. A relative `out`
    is taken inside `run_dir`. Returns a per-skill summary."""
    from sdax.env import JOINT_NAMES
    from sdax.files import write_text_atomic

    run_dir = Path(run_dir)
    out = Path(out)
    out = out if out.is_absolute() else run_dir / out
    env, z, rec, state, ckpt = _simulate(run_dir, skills, checkpoint, seconds, device, seed)
    qpos, passed, done = rec["qpos"], rec["passed"], rec["done"]  # (T+1, S, nq), (T+1, S), (T+1, S)
    dt = 1.0 / CONTROL_FPS
    vx = np.diff(qpos[..., 0], axis=0, prepend=qpos[:1, :, 0]) / dt  # backward difference, 0 at t = 0
    roll, pitch = _roll_pitch(qpos[..., 3:7])
    header = ["t", "skill", *(f"z{j}" for j in range(z.shape[1])), "x", "y", "height", "vx", "roll", "pitch",
              "obstacles_passed", "done", *JOINT_NAMES]
    lines = [",".join(header)]
    for t in range(len(qpos)):
        for i in range(skills):
            row = [t * dt, i, *z[i].tolist(), *qpos[t, i, :3], vx[t, i], roll[t, i], pitch[t, i], passed[t, i],
                   int(done[t, i]), *qpos[t, i, 7:19]]
            lines.append(",".join(f"{v:.5g}" if isinstance(v, float) else str(v) for v in map(_plain, row)))
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, "\n".join(lines) + "\n")
    ended = done.any(axis=0) & ~rec["timeout"]  # terminated, not run to the time limit
    last = np.where(done.any(axis=0), done.argmax(axis=0), len(qpos) - 1)  # the step each episode ended at
    return {
        "trace": str(out), "run": str(run_dir), "checkpoint": str(ckpt), "iteration": int(state.get("iteration", 0)),
        "course": env.course.name, "num_obstacles": env.course.num_obstacles, "control_steps": len(qpos) - 1,
        "skills": [{"skill": z[i].tolist(), "obstacles_passed": float(passed[-1, i]), "final_x": float(qpos[-1, i, 0]),
                    "peak_height": float(qpos[: last[i] + 1, i, 2].max()), "ended": bool(ended[i]),
                    "seconds": float(last[i] * dt)} for i in range(skills)],
    }


def _plain(value):
    """numpy scalars as Python floats, so that the CSV writes every number alike."""
    return float(value) if isinstance(value, np.floating | float) else value


def _label(tile: np.ndarray, lines: list[str]) -> np.ndarray:
    """Draw text lines on the top-left of a tile (H, W, 3) uint8."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(tile)
    draw = ImageDraw.Draw(img)
    y = 2
    for line in lines:
        draw.text((4, y), line, fill=(255, 255, 255))
        y += 12
    return np.asarray(img)


def _grid(count: int) -> tuple[int, int]:
    cols = math.ceil(math.sqrt(count))
    return math.ceil(count / cols), cols


def run_render(run_dir: str | Path, skills: int = 4, out: str | Path = "skills.mp4", checkpoint: str | None = None,
               seconds: float | None = None, width: int = 320, height: int = 240, device: str = "cpu",
               fps: int = 25, seed: int = 0, labels: bool = True) -> dict:
    """Render one evaluation episode per skill of a run as one video of tiles; returns a summary dict.

    `out`: a relative path is taken inside `run_dir`. `seconds`: episode length (default: the course's).
    `width`, `height`: pixels of one tile (rounded up to even). `fps`: 50 (every control step) or a divisor
    of it (25 shows every second step).
    """
    import imageio.v2 as imageio
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    run_dir = Path(run_dir)
    if fps <= 0 or CONTROL_FPS % fps:
        raise RenderError(f"--fps must divide the control rate {CONTROL_FPS}, got {fps}")
    width, height = width + width % 2, height + height % 2
    out = Path(out)
    out = out if out.is_absolute() else run_dir / out
    backend = _ensure_gl_backend()

    # SIMULATE ---------------------------------------------------------------------------------------------
    start = time.perf_counter()
    env, z, rec, state, ckpt = _simulate(run_dir, skills, checkpoint, seconds, device, seed)
    stride = CONTROL_FPS // fps
    steps = np.arange(0, len(rec["qpos"]), stride)

    # RENDER -----------------------------------------------------------------------------------------------
    model = env.scene.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 - the GL stack's errors have no common type
        hint = "try MUJOCO_GL=osmesa (needs libosmesa6)" if backend == "egl" else "try MUJOCO_GL=egl"
        raise RenderError(f"cannot open a {backend} GL context: {str(exc).splitlines()[0]}; {hint}") from None
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.azimuth, camera.elevation = 2.2, 90.0, -15.0  # from the robot's right side
    rows, cols = _grid(skills)
    course = env.course
    tmp = out.with_name(out.name + ".tmp.mp4")
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=2, quality=7,
                                ffmpeg_log_level="error")
    columns = (TextColumn("render"), BarColumn(), TextColumn("{task.completed}/{task.total} frames"),
               TimeRemainingColumn())
    try:
        with Progress(*columns, transient=True) as progress:
            task = progress.add_task("render", total=len(steps))
            for t in steps:
                canvas = np.zeros((rows * height, cols * width, 3), dtype=np.uint8)
                for i in range(skills):
                    data.qpos[:] = rec["qpos"][t, i]
                    mujoco.mj_kinematics(model, data)
                    mujoco.mj_camlight(model, data)
                    camera.lookat[:] = (data.qpos[0], data.qpos[1], 0.3)
                    renderer.update_scene(data, camera)
                    tile = renderer.render()
                    if labels:
                        state_text = "ended" if rec["done"][t, i] else f"x {data.qpos[0]:.1f} m"
                        tile = _label(tile, [f"z = {np.array2string(z[i].numpy(), precision=2)}",
                                             f"{rec['passed'][t, i]:.0f}/{course.num_obstacles} passed, "
                                             f"{state_text}"])
                    r, c = divmod(i, cols)
                    canvas[r * height:(r + 1) * height, c * width:(c + 1) * width] = tile
                writer.append_data(canvas)
                progress.advance(task)
    finally:
        writer.close()
        renderer.close()
    tmp.replace(out)
    final_passed = rec["passed"][-1]
    return {
        "video": str(out), "run": str(run_dir), "checkpoint": str(ckpt), "iteration": int(state.get("iteration", 0)),
        "course": course.name, "skills": z.tolist(), "obstacles_passed": final_passed.tolist(),
        "frames": len(steps), "fps": fps, "control_steps": len(rec["qpos"]) - 1,
        "tile": [width, height], "grid": [rows, cols], "size": [cols * width, rows * height],
        "gl_backend": backend, "seconds": time.perf_counter() - start, "device": str(env.device),
    }
