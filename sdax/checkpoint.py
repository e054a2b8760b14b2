"""Checkpoints: one torch file holding everything needed to continue a run exactly, written atomically."""

from __future__ import annotations

import os
import pickle
import random
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

FORMAT_VERSION = 1
REQUIRED_KEYS = ("format_version", "iteration", "config", "actor", "task_critic", "div_critic", "normalizer",
                 "ppo", "skill_method", "diversity_weight", "rng")
_NAME = re.compile(r"^ckpt_(\d+)\.pt$")


class CheckpointError(Exception):
    """A checkpoint that is missing, unreadable or from an incompatible run; the message is one line."""


def checkpoint_path(folder: str | Path, iteration: int) -> Path:
    """folder/ckpt_<iteration, 6 digits>.pt (iteration = number of completed iterations)."""
    return Path(folder) / f"ckpt_{iteration:06d}.pt"


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write `state` to `path` atomically: `<path>.tmp` in the same folder, fsync, os.replace."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save(state, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    # fsync the folder so the rename itself survives a power cut
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
    return path


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint written by `save_checkpoint`; raise CheckpointError (one line) if unusable."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location=map_location, weights_only=False)
    except (RuntimeError, EOFError, OSError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError) as e:
        first_line = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"cannot read checkpoint {path}: {first_line}") from None
    if not isinstance(state, dict):
        raise CheckpointError(f"{path} is not an sdax checkpoint (got {type(state).__name__})")
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(f"{path} is not an sdax checkpoint: missing {', '.join(missing)}")
    if state["format_version"] != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has checkpoint format {state['format_version']}, this sdax reads format {FORMAT_VERSION}"
        )
    return state


def latest_checkpoint(folder: str | Path) -> Path:
    """The checkpoint with the highest iteration in `folder` (leftover *.tmp files are ignored)."""
    folder = Path(folder)
    found = sorted((int(m.group(1)), p) for p in folder.glob("ckpt_*.pt") if (m := _NAME.match(p.name)))
    if not found:
        raise CheckpointError(f"no checkpoint (ckpt_*.pt) in {folder}")
    return found[-1][1]


def capture_rng_state(device: torch.device | str) -> dict[str, Any]:
    """torch CPU, torch CUDA (when `device` is cuda), numpy and python RNG states."""
    device = torch.device(device)
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if device.type == "cuda":
        state["cuda"] = torch.cuda.get_rng_state(device)
    return state


def restore_rng_state(state: dict[str, Any], device: torch.device | str) -> None:
    """Inverse of `capture_rng_state`."""
    device = torch.device(device)
    torch.set_rng_state(state["torch"].cpu())
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if device.type == "cuda" and "cuda" in state:
        torch.cuda.set_rng_state(state["cuda"].cpu(), device)
