"""scripts/leap_x_shift.py: evaluate-skills with the observed base x as it is, moved back per gap behind, and 0."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import torch
from typer.testing import CliRunner

from sdax.cli import app

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("leap_x_shift", ROOT / "scripts" / "leap_x_shift.py")
script = importlib.util.module_from_spec(spec)
spec.loader.exec_module(script)


def test_shifted_x_moves_back_one_shift_per_gap_far_enough_behind():
    edges = torch.tensor([2.505, 4.505, 6.505])
    x = torch.tensor([1.0, 2.6, 3.005, 3.1, 5.2, 7.2])
    # 2.6 is within 0.5 m of the first far edge; 3.005 is exactly 0.5 m past it; 5.2, 0.825 m before the third
    # gap (6.025), reads as 0.825 m before the first (2.025); 7.2 is past all three
    expected = torch.tensor([1.0, 2.6, 1.005, 1.1, 1.2, 1.2])
    torch.testing.assert_close(script.shifted_x(x, edges, 2.0, 0.5), expected)
    torch.testing.assert_close(script.shifted_x(x, edges, 0.0, 0.5), x)


def test_script_evaluates_unshifted_and_shifted(tmp_path):
    run = tmp_path / "tiny"
    result = CliRunner().invoke(app, ["train", "leap", "--device", "cpu", "--num-envs", "4", "--iterations", "1",
                                      "--out", str(tmp_path), "--name", "tiny", "--set", "ppo.horizon=8"])
    assert result.exit_code == 0, result.output
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "leap_x_shift.py"), str(run), "--skills", "2",
                          "--episode-length", "0.1"], capture_output=True, text=True, check=True).stdout
    lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert [line["x"] for line in lines] == ["as it is", "moved back 2 m per gap", "0"]  # leap's block: 2 m
    for line in lines:
        assert line["skills"] == 2 and line["iteration"] == 1 and line["start"] == 0.5 and line["shift"] == 2.0
        assert sum(line["episodes_by_obstacles_passed"].values()) == 2
