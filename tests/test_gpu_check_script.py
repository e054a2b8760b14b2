"""scripts/gpu_check.sh refuses a budget it cannot train in, with one line and a non-zero exit."""

import os
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def gpu_check(tmp_path: Path, budget: str) -> subprocess.CompletedProcess:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    fake = bin_dir / "nvidia-smi"  # the script prints the card first; this machine has none
    fake.write_text("#!/bin/sh\necho 'Fake GPU, 1 MiB, 0'\n")
    fake.chmod(0o755)
    env = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "BENCH": "0", "TESTS": "0", "SPEEDS": "none"}
    env.pop("WARP_CACHE_PATH", None)
    return subprocess.run(["bash", str(ROOT / "scripts" / "gpu_check.sh"), str(tmp_path / "out"), budget,
                           "some-run"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)


def test_a_budget_too_short_to_train_is_an_error_naming_the_least_budget(tmp_path):
    done = gpu_check(tmp_path, "110")
    assert done.returncode == 3
    assert "no time left to train" in done.stderr
    assert re.search(r"a budget of at least 15\d s", done.stderr)  # 150 s plus the seconds already used
    assert not (tmp_path / "runs").exists()  # nothing was started


def test_a_budget_that_is_not_whole_seconds_is_refused(tmp_path):
    done = gpu_check(tmp_path, "5min")
    assert done.returncode == 2 and "BUDGET_S must be whole seconds, got '5min'" in done.stderr
