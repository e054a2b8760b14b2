"""`sdax bench`: physics-only vs full-environment throughput of one scene, side by side."""

from __future__ import annotations

import time

import torch
import warp as wp

from sdax.course import load_course
from sdax.env import EnvConfig, ParkourEnv, mjw


def device_memory_used() -> int:
    """Bytes in use on the current CUDA device (every process and allocator, Warp's too); 0 without CUDA."""
    if not torch.cuda.is_available():
        return 0
    free, total = torch.cuda.mem_get_info()
    return total - free


def _physics_only(env: ParkourEnv, steps: int) -> float:
    """Seconds for `steps` bare mjw.step calls on the env's model and data (graph-captured on CUDA)."""
    m, d = env.m, env.d
    with wp.ScopedDevice(env.wp_device):
        if env.device.type == "cuda":
            stream = env.wp_stream
            with wp.ScopedStream(stream):
                mjw.step(m, d)
                with wp.ScopedCapture(stream=stream) as cap:
                    mjw.step(m, d)
                wp.synchronize_device(env.wp_device)
                start = time.perf_counter()
                for _ in range(steps):
                    wp.capture_launch(cap.graph, stream=stream)
                wp.synchronize_device(env.wp_device)
                return time.perf_counter() - start
        mjw.step(m, d)
        start = time.perf_counter()
        for _ in range(steps):
            mjw.step(m, d)
        wp.synchronize_device(env.wp_device)
        return time.perf_counter() - start


def run_bench(course_name: str, num_envs: list[int], steps: int, device: str, seed: int = 0) -> list[dict]:
    """One row per world count: physics steps/s, control steps/s, ratio, peak contacts/constraints, memory."""
    course = load_course(course_name)
    rows = []
    for n in num_envs:
        torch.cuda.empty_cache() if torch.cuda.is_available() else None
        base_mem = device_memory_used()
        env = ParkourEnv(course, EnvConfig(num_envs=n, device=device, seed=seed))
        gen = torch.Generator(device=env.device).manual_seed(seed)
        actions = torch.empty(n, env.num_actions, device=env.device)
        # warm-up (compiles and captures the step), then timed random-action control steps
        for _ in range(3):
            env.step(actions.normal_(generator=gen))
        sync = torch.cuda.synchronize if env.device.type == "cuda" else (lambda: None)
        sync()
        start = time.perf_counter()
        for _ in range(steps):
            env.step(actions.normal_(generator=gen))
        sync()
        env_s = time.perf_counter() - start
        env.check_errors()
        peaks = env.peaks()
        phys_s = _physics_only(env, steps * env.cfg.substeps)
        mem = device_memory_used() - base_mem
        control = n * steps / env_s
        rows.append({
            "course": course.name, "num_envs": n, "device": str(env.device),
            "physics_only_steps_per_s": n * steps * env.cfg.substeps / phys_s,
            "env_physics_steps_per_s": n * steps * env.cfg.substeps / env_s,
            "env_control_steps_per_s": control,
            "env_vs_physics": (n * steps * env.cfg.substeps / env_s) / (n * steps * env.cfg.substeps / phys_s),
            "peak_contacts_per_world": peaks["contacts_per_world"],
            "peak_constraints_per_world": peaks["constraints_per_world"],
            "nconmax": env.nconmax, "njmax": env.njmax,
            "device_memory_mb": mem / 2**20,
            "nonfinite_resets": env.nonfinite_resets(),
        })
        del env
    return rows
