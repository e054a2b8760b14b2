"""`run_export` on a tiny real run: parity of ONNX and TorchScript with the training modules, metadata,
fixed vs input skill, verification, errors that leave existing files alone; the C MuJoCo runner (sdax.mjc)."""

import json
import os
import shutil

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from sdax import export, mjc
from sdax.checkpoint import CheckpointError
from sdax.cli import app
from sdax.config import ConfigError
from sdax.course import DEFAULT_JOINT_POS, load_course
from sdax.env import JOINT_NAMES, make_env, observation_layout
from sdax.evaluate import load_policy

Z = 0.7


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    result = CliRunner().invoke(app, ["train", "leap", "--device", "cpu", "--num-envs", "4", "--iterations", "1",
                                      "--out", str(out), "--name", "tiny", "--set", "ppo.horizon=8"])
    assert result.exit_code == 0, result.output
    return out / "tiny"


@pytest.fixture(scope="module")
def reference(tiny_run):
    """The training modules themselves (loaded through a real Warp env): actor(normalizer(obs))."""
    env = make_env("leap", 1, "cpu", 0)
    _, learner, _, _ = load_policy(tiny_run, None, env)

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return learner.actor(learner.normalizer(torch.from_numpy(obs.astype(np.float32)))).numpy()

    return act, learner.normalizer


def _observations(normalizer, n=300, seed=0):
    """Observations at the scale of the training statistics (mean + 2 std N(0, 1)), skill slice included."""
    rng = np.random.default_rng(seed)
    mean, std = normalizer.mean.numpy(), normalizer.var.sqrt().numpy() + 0.1
    return (mean + 2 * std * rng.normal(size=(n, mean.shape[0]))).astype(np.float32)


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
@pytest.mark.parametrize("skill", ["input", str(Z)])
def test_exported_file_matches_the_training_modules(tiny_run, reference, tmp_path, fmt, skill):
    act, normalizer = reference
    result = export.run_export(tiny_run, fmt, skill, out=tmp_path / f"policy.{fmt}")
    run = export.load_exported(result["path"], fmt)
    obs = _observations(normalizer)
    if skill == "input":
        got = run(obs)
    else:
        obs[:, 64] = Z  # what the file bakes in
        got = run(obs[:, :64])
    expected = act(obs)
    diff = np.abs(got - expected).max()
    assert got.shape == (300, 12)
    assert diff <= 1e-5, diff
    assert expected.std(0).min() > 1e-3  # the actions vary with the observation: the check is not vacuous
    print(f"parity {fmt} skill={skill}: max abs diff {diff:.3g}")


def test_metadata(tiny_run, tmp_path):
    out = tmp_path / "fixed.onnx"
    export.run_export(tiny_run, "onnx", str(Z), out=out)
    meta = json.loads((tmp_path / "fixed.onnx.json").read_text())
    assert meta["joint_names"] == list(JOINT_NAMES) and meta["joint_names"][0] == "FR_hip"
    np.testing.assert_array_equal(meta["default_joint_pos"], DEFAULT_JOINT_POS)
    assert (meta["kp"], meta["kd"], meta["torque_limit"], meta["action_scale"]) == (50.0, 1.0, 25.0, 0.5)
    assert meta["control_dt"] == pytest.approx(0.02) and meta["substeps"] == 4
    expected_layout = [{"name": n, "start": a, "end": b} for n, a, b in observation_layout(1) if n != "skill"]
    assert meta["observation_layout"] == expected_layout and meta["input"]["shape"] == ["batch", 64]
    assert meta["observe_base_x"] is False  # leap observes the base x as 0 (leap_x observes it)
    assert meta["skill"] == {"mode": "fixed", "skill_dim": 1, "z": [Z], "source": "value", "slice": None}
    assert meta["course"] == "leap" and meta["iteration"] == 1
    assert meta["checkpoint"].endswith("ckpt_000001.pt")
    assert meta["sdax_version"] == __import__("sdax").__version__
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fixed.onnx", "fixed.onnx.json"]  # no .tmp left

    export.run_export(tiny_run, "torchscript", "input", out=tmp_path / "input.pt")
    meta = json.loads((tmp_path / "input.pt.json").read_text())
    assert meta["observation_layout"][-1] == {"name": "skill", "start": 64, "end": 65}
    assert meta["input"]["shape"] == ["batch", 65] and meta["skill"]["mode"] == "input"
    assert meta["skill"]["slice"] == [64, 65] and meta["format"] == "torchscript"


def test_default_output_path(tiny_run):
    result = export.run_export(tiny_run, "onnx", "input")
    assert result["path"] == str(tiny_run / "export" / "policy_000001_skill_input.onnx")
    assert os.path.isfile(result["path"]) and os.path.isfile(result["metadata_path"])


def test_fixed_skill_equals_input_skill(tiny_run, reference, tmp_path):
    fixed = export.load_exported(export.run_export(tiny_run, "onnx", str(Z), out=tmp_path / "f.onnx")["path"], "onnx")
    other = export.load_exported(export.run_export(tiny_run, "onnx", "-2.0", out=tmp_path / "o.onnx")["path"], "onnx")
    free = export.load_exported(export.run_export(tiny_run, "onnx", "input", out=tmp_path / "i.onnx")["path"], "onnx")
    obs = _observations(reference[1])[:, :64]
    with_z = np.concatenate([obs, np.full((len(obs), 1), Z, np.float32)], axis=1)
    np.testing.assert_allclose(fixed(obs), free(with_z), atol=1e-6, rtol=0)
    assert np.abs(other(obs) - fixed(obs)).max() > 1e-4  # z is really baked in: another z acts differently


def test_best_skill_from_newest_evaluation(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    old, new = run / "eval_000001.json", run / "eval_000002.json"
    old.write_text(json.dumps({"best_skill": {"obstacles_passed": 1.0, "skill": [-0.5]}}))
    new.write_text(json.dumps({"best_skill": {"obstacles_passed": 2.0, "skill": [1.25]}}))
    os.utime(old, (2e9, 2e9))  # the newest file wins, whatever its name
    os.utime(new, (1e9, 1e9))
    result = export.run_export(run, "onnx", "best", out=tmp_path / "best.onnx")
    assert result["skill"]["z"] == [-0.5] and result["skill"]["source"] == str(old)


def test_verify_reports_both_simulators(tiny_run, tmp_path):
    result = export.run_export(tiny_run, "onnx", str(Z), out=tmp_path / "v.onnx", verify=True, episode_length_s=0.2)
    v = result["verify"]
    assert v["max_abs_diff"] <= 1e-5 and v["samples"] > 512  # random + the closed-loop observations
    assert v["mujoco"]["steps"] == 10 and v["mujoco"]["cause"] == "timeout" and v["warp"]["cause"] == "timeout"
    assert v["mujoco"]["obstacles_passed"] == 0 and v["warp"]["obstacles_passed"] == 0
    # same spawn, same PD servos, same actions: after 0.2 s the two simulators still agree on x
    assert abs(v["mujoco"]["final_x"] - v["warp"]["final_x"]) < 1e-2
    assert json.loads((tmp_path / "v.onnx.json").read_text())["verify"] == v
    print(f"verify: parity {v['max_abs_diff']:.3g}, C MuJoCo x {v['mujoco']['final_x']:.4f}, "
          f"Warp x {v['warp']['final_x']:.4f}")


def test_failed_verification_leaves_existing_files(tiny_run, tmp_path, monkeypatch):
    out = tmp_path / "p.onnx"
    export.run_export(tiny_run, "onnx", str(Z), out=out)
    before = out.read_bytes(), (tmp_path / "p.onnx.json").read_text()
    monkeypatch.setattr(export, "PARITY_TOLERANCE", -1.0)  # no file can pass
    with pytest.raises(export.ExportError, match="differs from the torch policy"):
        export.run_export(tiny_run, "onnx", "-1.0", out=out, verify=True, episode_length_s=0.04)
    assert (out.read_bytes(), (tmp_path / "p.onnx.json").read_text()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.onnx", "p.onnx.json"]


def _broken_runs(tiny_run, root):
    """Run folders that are wrong in one way each."""
    no_ckpt = root / "no_ckpt"
    (no_ckpt / "checkpoints").mkdir(parents=True)
    shutil.copy(tiny_run / "config.json", no_ckpt / "config.json")
    half = root / "half"
    (half / "checkpoints").mkdir(parents=True)
    half.joinpath("config.json").write_text((tiny_run / "config.json").read_text()[:40])
    truncated = root / "truncated"
    shutil.copytree(tiny_run, truncated)
    ckpt = truncated / "checkpoints" / "ckpt_000001.pt"
    ckpt.write_bytes(ckpt.read_bytes()[:1000])
    empty = root / "empty"
    empty.mkdir()
    return {"no_ckpt": no_ckpt, "half": half, "truncated": truncated, "empty": empty, "missing": root / "nope"}


@pytest.mark.parametrize("case, kwargs, error, message", [
    ("tiny", {"fmt": "tflite", "skill": "input"}, ConfigError, "unknown export format 'tflite'"),
    ("tiny", {"skill": "fast"}, ConfigError, "--skill must be 'best', 'input'"),
    ("tiny", {"skill": "1,2"}, ConfigError, "needs 1 finite number"),
    ("tiny", {"skill": "nan"}, ConfigError, "needs 1 finite number"),
    ("tiny", {"skill": "best"}, ConfigError, "no eval_*.json"),
    ("tiny", {"skill": "input", "checkpoint": "/nonexistent/ckpt.pt"}, CheckpointError, "no checkpoint at"),
    ("no_ckpt", {"skill": "input"}, CheckpointError, "no checkpoint (ckpt_*.pt)"),
    ("half", {"skill": "input"}, ConfigError, "half-written"),
    ("truncated", {"skill": "input"}, CheckpointError, "cannot read checkpoint"),
    ("empty", {"skill": "input"}, CheckpointError, "no config.json"),
    ("missing", {"skill": "input"}, CheckpointError, "no such run folder"),
])
def test_bad_input_is_one_line_and_writes_nothing(tiny_run, tmp_path, case, kwargs, error, message):
    runs = {"tiny": tiny_run, **_broken_runs(tiny_run, tmp_path / "runs")}
    out = tmp_path / "out" / "policy.onnx"
    out.parent.mkdir()
    out.write_bytes(b"previous export")
    with pytest.raises(error) as info:
        export.run_export(runs[case], out=out, **kwargs)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert out.read_bytes() == b"previous export" and sorted(p.name for p in out.parent.iterdir()) == ["policy.onnx"]


# ---------------------------------------------------------------------------------------------
# sdax.mjc
# ---------------------------------------------------------------------------------------------

def test_mjc_actuators_match_the_warp_env():
    env = make_env("leap", 1, "cpu", 0)
    scene, _ = mjc.make_world("leap")
    a, b = env.scene.model, scene.model
    for name in ("actuator_gainprm", "actuator_biasprm", "actuator_forcerange", "actuator_forcelimited"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert b.opt.timestep == a.opt.timestep == 0.005
    assert (b.actuator_gainprm[:, 0] == 50).all() and (b.actuator_forcerange[:, 1] == 25).all()


def test_mjc_zero_policy_stands_and_times_out():
    course = load_course("leap")
    seen = []

    def zeros(obs):
        seen.append(obs)
        return np.zeros(12)

    result = mjc.run_policy_episode(zeros, course, [Z], max_steps=25)
    assert result == {"obstacles_passed": 0, "final_x": pytest.approx(course.eval_spawn_x, abs=0.05), "steps": 25,
                      "cause": "timeout"}
    obs = np.stack(seen)
    assert obs.shape == (25, 65)
    np.testing.assert_allclose(obs[0, :3], [0.0, 0.0, course.spawn_z])  # leap observes the base x as 0
    assert (obs[:, 64] == Z).all() and (obs[:, 15] == 2 * course.eval_command_vx).all()
    assert obs[:, 2].min() > 0.2  # the trunk stays up
    assert obs[0, 54] == pytest.approx(course.block_length + course.obstacle_offset - course.eval_spawn_x)


def test_mjc_trunk_contact_ends_the_episode():
    # thighs swung far back (target = default + 0.5 * 4 rad): the legs fold and the trunk hits the ground
    result = mjc.run_policy_episode(lambda obs: np.tile([0.0, 4.0, 0.0], 4), "leap", [0.0], max_steps=200)
    assert result["cause"] == "trunk_contact" and result["steps"] < 200


def test_mjc_counts_obstacles_from_the_final_x(monkeypatch):
    course = load_course("leap")
    spawn = mjc.reset

    def spawn_past_the_last_gap(scene, data):
        spawn(scene, data)
        data.qpos[0] = 7.0  # block 3 (6..8 m), behind the third gap: floor(7 / 2) - 1 = 2

    monkeypatch.setattr(mjc, "reset", spawn_past_the_last_gap)
    result = mjc.run_policy_episode(lambda obs: np.zeros(12), course, [0.0], max_steps=10)
    assert result["obstacles_passed"] == 2 and result["final_x"] == pytest.approx(7.0, abs=0.05)
