"""Text files that are never left half-written: written beside the target, then renamed over it."""

from __future__ import annotations

import os
from pathlib import Path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write `text` to `path` through `<path>.tmp` in the same folder and os.replace, so that a reader, or a run
    killed mid-write, finds the old file or the new one, never a part of it; no .tmp is left behind."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
