"""scripts/leap_jump_check.py: the leap's first gap can be cleared with the training actuators at all."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from sdax.course import load_course
from sdax.mjc import make_world

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("leap_jump_check", ROOT / "scripts" / "leap_jump_check.py")
check = importlib.util.module_from_spec(spec)
spec.loader.exec_module(check)

# found by `python scripts/leap_jump_check.py --phases 5 --generations 40` (seed 0), 2026-12-15
REFERENCE_JUMP = np.array([0.167, 0.846, -1.063, -1.176, 1.582, 0.69, 1.224, 1.259, 2.652, 0.022, -0.064, -1.455,
                           0.215, -0.674, -0.242, 1.356, -0.469, -0.441, 0.071, 0.809,
                           16.843, 12.64, 2.372, 5.094, 4.901])


def test_reference_jump_clears_the_gap_in_both_simulators():
    scene, data = make_world(load_course("leap"))
    result = check.jump(scene, data, REFERENCE_JUMP)
    assert result["cleared"], result
    assert min(result["feet_x"]) > result["gap_end"] and not result["trunk_contact"]
    warp = check.replay_in_warp(REFERENCE_JUMP)
    assert warp["cleared"], warp
    np.testing.assert_allclose(warp["feet_x"], result["feet_x"], atol=0.01)


def test_standing_still_or_weaker_actuators_do_not_clear():
    scene, data = make_world(load_course("leap"))
    standing = np.concatenate([np.zeros(20), [5.0] * 5])
    result = check.jump(scene, data, standing)
    assert not result["cleared"] and max(result["feet_x"]) < result["gap_end"]
    # the same jump with half the torque limit falls short: the check depends on the actuators
    model = scene.model
    model.actuator_forcerange[:] = model.actuator_forcerange / 2
    assert not check.jump(scene, data, REFERENCE_JUMP)["cleared"]


def test_cli_prints_one_json_line():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "leap_jump_check.py"), "--generations", "1",
                          "--population", "4", "--phases", "2"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(report) == {"mujoco", "params"} and len(report["params"]) == 10
