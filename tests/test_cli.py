"""Through the real entry point: train -> evaluate-skills on what it wrote; bad input gives one line, exit 2."""

import json
import shutil

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from sdax import evaluate
from sdax.cli import app
from sdax.course import COURSE_DIR

runner = CliRunner()


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    result = runner.invoke(app, ["train", "leap", "--device", "cpu", "--num-envs", "4", "--iterations", "1",
                                 "--out", str(out), "--name", "tiny", "--set", "ppo.horizon=8"])
    assert result.exit_code == 0, result.output
    return out / "tiny"


def test_train_writes_a_run_folder(tiny_run):
    assert (tiny_run / "config.json").is_file()
    assert list((tiny_run / "checkpoints").glob("ckpt_*.pt"))
    lines = (tiny_run / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 1
    metrics = json.loads(lines[0])
    assert "diversity/weight" in metrics and any(k.startswith("reward/") for k in metrics)


def test_evaluate_skills_smoke(tiny_run, tmp_path):
    """Smoke test: the command runs on a real run folder and writes the Table 1 JSON."""
    out = tmp_path / "eval.json"
    result = runner.invoke(app, ["eval", str(tiny_run), "--skills", "2", "--repeats", "2", "--device", "cpu",
                                 "--episode-length", "0.2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["skills"] == 2 and data["repeats"] == 2
    assert set(data["success_all_obstacles_pct"]) == {"mean", "std"}
    # an untrained policy standing for 0.2 s passes nothing and every episode ends by timeout
    assert data["obstacles_passed"]["mean"] == 0.0
    assert data["episode_end_causes"] == {"timeout": 4}
    assert data["episodes_by_obstacles_passed"] == {"0": 4, "1": 0, "2": 0, "3": 0}
    assert "episodes by obstacles passed: 0: 4, 1: 0, 2: 0, 3: 0" in result.output


def test_success_ratio_definitions(tiny_run, monkeypatch, tmp_path):
    """Scripted outcomes: the two definitions, majority over episodes, mean +- std over repeats."""
    outcomes = iter([
        np.array([3, 3, 1, 1, 0, 0, 2, 3], dtype=float),   # repeat 0: 4 skills x 2 episodes
        np.array([3, 3, 3, 3, 0, 1, 0, 0], dtype=float),   # repeat 1
    ])

    def scripted(env, actor, normalizer, skills):
        passed = next(outcomes)
        return {"passed": passed, "final_x": passed * 2, "cause": np.full(8, 64), "task_return": passed}

    monkeypatch.setattr(evaluate, "run_episodes", scripted)
    ecfg = evaluate.EvalConfig(skills=4, repeats=2, episodes_per_skill=2, device="cpu", episode_length_s=0.1)
    result = evaluate.run_evaluate(tiny_run, ecfg, tmp_path / "e.json")
    # repeat 0: skills (3,3) (1,1) (0,0) (2,3): all-3 in >1/2 episodes: 1 of 4; >=1: 3 of 4 ((2,3) counts)
    # repeat 1: skills (3,3) (3,3) (0,1) (0,0): all: 2 of 4; any: 2 of 4 ((0,1) is not a majority)
    assert result["success_all_obstacles_pct"] == pytest.approx({"mean": 37.5, "std": 12.5})
    assert result["success_any_obstacle_pct"] == pytest.approx({"mean": 62.5, "std": 12.5})
    assert result["obstacles_passed"]["mean"] == pytest.approx((13 / 8 + 13 / 8) / 2)
    assert result["best_skill"]["obstacles_passed"] == 3.0
    assert result["episode_end_causes"] == {"timeout": 16}
    # where the 16 episodes stop: 5 pass none, 3 one obstacle, 1 two, 7 all three
    assert result["episodes_by_obstacles_passed"] == {"0": 5, "1": 3, "2": 1, "3": 7}
    # the skills' means: repeat 0 (3, 1, 0, 2.5), repeat 1 (3, 3, 0.5, 0); final x is twice the count
    spread = [np.std([3, 1, 0, 2.5]), np.std([3, 3, 0.5, 0])]
    assert result["skill_spread"]["obstacles_passed"] == pytest.approx({"mean": np.mean(spread), "std": np.std(spread)})
    assert result["skill_spread"]["final_x"]["mean"] == pytest.approx(2 * np.mean(spread))


@pytest.mark.parametrize("args, message", [
    (["train", "lava"], "unknown course"),
    (["train", "leap", "--method", "bogus"], "bogus"),
    (["train", "leap", "--diversity-weight", "-1"], "--diversity-weight"),
    (["train", "leap", "--diversity-weight", "lots"], "--diversity-weight"),
    (["train", "leap", "--iterations", "0", "--device", "cpu"], "iterations"),
    (["train", "leap", "--set", "ppo.nonsense=1"], "nonsense"),
    (["train", "leap", "--method", "div-only", "--device", "cpu", "--num-envs", "4"], "observes as 0"),
    (["eval", "/nonexistent/run"], "no such run folder"),
    (["report", "/nonexistent/run", "--out", "/nonexistent/results.md"], "no such run folder"),
    (["plot", "/nonexistent/run", "--out", "/nonexistent/curves.png"], "no such run folder"),
    (["course", "show", "lava"], "unknown course"),
])
def test_bad_input_is_one_line_exit_2(args, message):
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert "Traceback" not in result.output


def test_eval_rejects_zero_skills(tiny_run):
    result = runner.invoke(app, ["eval", str(tiny_run), "--skills", "0", "--device", "cpu"])
    assert result.exit_code == 2 and "--skills must be > 0" in result.output


def test_eval_of_folder_without_checkpoint(tmp_path, tiny_run):
    broken = tmp_path / "broken"
    (broken / "checkpoints").mkdir(parents=True)
    (broken / "config.json").write_text((tiny_run / "config.json").read_text())
    result = runner.invoke(app, ["eval", str(broken), "--device", "cpu", "--skills", "1", "--repeats", "1"])
    assert result.exit_code == 2 and "no checkpoint" in result.output


@pytest.mark.parametrize("command", [["eval", "--skills", "1", "--device", "cpu"], ["train", "--device", "cpu"],
                                     ["finetune", "--domain-rand", "--device", "cpu"], ["report"], ["plot"],
                                     ["export"], ["render"]])
def test_a_cut_short_config_is_one_line_exit_2(tiny_run, tmp_path, command):
    """A config.json cut short (a run folder copied or written halfway) is a one-line error in every command."""
    broken = tmp_path / "broken"
    shutil.copytree(tiny_run, broken)
    (broken / "config.json").write_text('{"course": ')
    args = [command[0], *(["--resume"] if command[0] == "train" else []), str(broken), *command[1:]]
    if command[0] in ("report", "plot"):
        args += ["--out", str(tmp_path / ("results.md" if command[0] == "report" else "curves.png"))]
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert "config.json is unreadable (half-written run folder?)" in result.output
    assert "Traceback" not in result.output


def test_eval_of_a_run_that_does_not_observe_x_gives_the_real_final_x(tmp_path):
    """leap observes the base x as 0; the evaluation's final x is still where the robot is (spawn x 0.6)."""
    result = runner.invoke(app, ["train", "leap", "--device", "cpu", "--num-envs", "4", "--iterations", "1",
                                 "--out", str(tmp_path), "--name", "nox", "--set", "ppo.horizon=8"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["eval", str(tmp_path / "nox"), "--skills", "2", "--repeats", "1", "--device", "cpu",
                                 "--episode-length", "0.1"])
    assert result.exit_code == 0, result.output
    data = json.loads(next((tmp_path / "nox").glob("eval_*.json")).read_text())
    assert data["course"] == "leap" and abs(data["final_x"]["mean"] - 0.6) < 0.1
    # run_info.json records how the policy saw x; a run recorded with x observed, on a course file that now observes
    # it as 0 (leap before and after 2026-12-23), is refused with one line instead of evaluated on an unseen input
    info_path = tmp_path / "nox" / "run_info.json"
    info = json.loads(info_path.read_text())
    assert info["env"]["observe_base_x"] is False
    info["env"]["observe_base_x"] = True
    info_path.write_text(json.dumps(info))
    for args in (["eval", str(tmp_path / "nox"), "--device", "cpu"], ["train", "--resume", str(tmp_path / "nox")]):
        result = runner.invoke(app, args)
        assert result.exit_code != 0 and "with the base x observed" in result.output, result.output
        assert "observe_base_x = false" in result.output and "Traceback" not in result.output


def test_plot_of_folders_without_a_run_writes_nothing(tmp_path):
    out = tmp_path / "curves.png"
    result = runner.invoke(app, ["plot", str(tmp_path), "--out", str(out)])
    assert result.exit_code == 2 and "no run folder" in result.output
    assert not out.exists()


def test_course_show_writes_scene(tmp_path):
    out = tmp_path / "scene.xml"
    result = runner.invoke(app, ["course", "show", "crawl", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "crawl" in result.output and out.read_text().startswith("<mujoco")
    assert "base x observed as 0" not in result.output


def test_course_show_says_where_the_base_x_is_observed_as_0():
    leap, leap_x = (runner.invoke(app, ["course", "show", name]) for name in ("leap", "leap_x"))
    assert leap.exit_code == leap_x.exit_code == 0, leap.output + leap_x.output
    assert "base x observed as 0" in leap.output and "base x observed as 0" not in leap_x.output


def test_bench_json_smoke():
    """Smoke test of `sdax bench` on the CPU (speed itself is measured on the GPU machine)."""
    result = runner.invoke(app, ["bench", "leap", "--num-envs", "2", "--steps", "3", "--device", "cpu", "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output[result.output.index("["):])
    assert rows[0]["num_envs"] == 2 and rows[0]["peak_contacts_per_world"] > 0


def test_finetune_starts_from_the_parent(tiny_run):
    result = runner.invoke(app, ["finetune", str(tiny_run), "--domain-rand", "--obs-noise", "--iterations", "1",
                                 "--device", "cpu", "--name", "tiny-ft", "--set", "ppo.learning_rate=1e-12"])
    assert result.exit_code == 0, result.output
    child = tiny_run.parent / "tiny-ft"
    cfg = json.loads((child / "config.json").read_text())
    assert cfg["domain_rand"] and cfg["obs_noise"] and cfg["init_from"].startswith(str(tiny_run))
    import torch

    parent = torch.load(sorted((tiny_run / "checkpoints").glob("*.pt"))[-1], weights_only=False)
    mine = torch.load(sorted((child / "checkpoints").glob("*.pt"))[-1], weights_only=False)
    for key, value in parent["actor"].items():  # learning rate ~0: the actor is still the parent's
        assert torch.allclose(value, mine["actor"][key], atol=1e-7), key
    assert runner.invoke(app, ["finetune", str(tiny_run), "--device", "cpu"]).exit_code == 2


def test_finetune_with_a_fixed_weight_uses_that_weight(tiny_run):
    """`--set diversity_weight.mode=fixed --set diversity_weight.value=W` holds W, not the parent's learned value."""
    result = runner.invoke(app, ["finetune", str(tiny_run), "--obs-noise", "--iterations", "1", "--device", "cpu",
                                 "--name", "tiny-ft-fixed", "--set", "diversity_weight.mode=fixed",
                                 "--set", "diversity_weight.value=0.18"])
    assert result.exit_code == 0, result.output
    metrics = [json.loads(line) for line in (tiny_run.parent / "tiny-ft-fixed" / "metrics.jsonl").read_text()
               .splitlines()]
    assert metrics[-1]["diversity/weight"] == pytest.approx(0.18)


def test_sigkill_mid_run_leaves_a_loadable_checkpoint(tmp_path):
    """A run killed with SIGKILL keeps its last complete checkpoint, and `--resume` continues from it."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from sdax.checkpoint import latest_checkpoint, load_checkpoint

    run = tmp_path / "killed"
    cmd = [sys.executable, "-m", "sdax", "train", "leap", "--device", "cpu", "--num-envs", "4", "--iterations",
           "500", "--out", str(tmp_path), "--name", "killed", "--set", "ppo.horizon=8", "--set", "checkpoint_every=1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and len(list((run / "checkpoints").glob("ckpt_*.pt"))) < 2:
            time.sleep(0.2)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    latest = latest_checkpoint(run / "checkpoints")
    state = load_checkpoint(latest)
    done = state["iteration"]
    assert done >= 2
    result = runner.invoke(app, ["train", "--resume", str(run), "--iterations", str(done + 1),
                                 "--diversity-weight", "auto"])  # repeating the run's own weight is allowed
    assert result.exit_code == 0, result.output
    assert load_checkpoint(latest_checkpoint(run / "checkpoints"))["iteration"] == done + 1


def test_resume_refuses_another_course_and_leaves_the_folder(tiny_run):
    before = {p: p.stat().st_mtime_ns for p in tiny_run.rglob("*") if p.is_file()}
    for args in (["train", "climb", "--resume", str(tiny_run)],
                 ["train", "--resume", str(tiny_run), "--num-envs", "8"],
                 ["train", "--resume", str(tiny_run), "--method", "diayn"],
                 ["train", "--resume", str(tiny_run), "--diversity-weight", "0.1"]):
        result = runner.invoke(app, args)
        assert result.exit_code == 2, result.output
        assert "cannot resume" in result.output and "\n" not in result.output.strip()
    after = {p: p.stat().st_mtime_ns for p in tiny_run.rglob("*") if p.is_file()}
    assert before == after


def test_training_evaluates_the_live_policy_and_leaves_training_as_it_was(tmp_path):
    """`eval_every` writes the Table 1 JSON of the live policy, equal to `sdax eval` on the checkpoint of that
    iteration, and its own env leaves the training episodes and random streams as they were."""
    from sdax.checkpoint import latest_checkpoint, load_checkpoint
    from sdax.config import apply_overrides, preset
    from sdax.evaluate import EvalConfig, run_evaluate
    from sdax.train import run_train

    def train(name, eval_every):
        cfg = preset("metra", num_envs=4, iterations=2, out_dir=str(tmp_path), device="cpu", checkpoint_every=1,
                     seed=2, run_name=name)
        return run_train(apply_overrides(cfg, ["ppo.horizon=8", f"eval_every={eval_every}", "eval_skills=2",
                                                  "eval_episode_s=0.3"]))

    with_eval, without = train("with", 1), train("without", 0)
    assert sorted(p.name for p in with_eval.glob("eval_*.json")) == ["eval_000001.json", "eval_000002.json"]
    assert not list(without.glob("eval_*.json"))
    a, b = (load_checkpoint(latest_checkpoint(r / "checkpoints")) for r in (with_eval, without))
    assert all(torch.equal(a["actor"][k], b["actor"][k]) for k in a["actor"])
    assert a["diversity_weight"]["value"].item() == b["diversity_weight"]["value"].item()
    metrics = [json.loads(line) for line in (with_eval / "metrics.jsonl").read_text().splitlines()]
    assert all("eval/success_any_pct" in m and "eval/obstacles_passed" in m for m in metrics)

    during = json.loads((with_eval / "eval_000001.json").read_text())
    after = run_evaluate(with_eval, EvalConfig(skills=2, repeats=1, device="cpu", episode_length_s=0.3,
                                               checkpoint=str(with_eval / "checkpoints" / "ckpt_000001.pt")),
                         out_json=tmp_path / "after.json")
    assert during["during_training"] and during["iteration"] == after["iteration"] == 1
    for key in ("success_all_obstacles_pct", "success_any_obstacle_pct", "obstacles_passed", "final_x",
                "episode_end_causes", "episodes_by_obstacles_passed", "best_skill", "skill_spread"):
        assert during[key] == after[key], key


def test_robustness_evaluations_are_named_apart_and_left_out_of_table1(tiny_run):
    """`--obs-noise --domain-rand` evaluates under the paper's noise and randomization into its own JSON, which
    the report and the plot (Table 1, the authors' protocol) leave out."""
    from sdax.plot import read_evals

    before = read_evals(tiny_run)
    result = runner.invoke(app, ["eval", str(tiny_run), "--skills", "2", "--repeats", "1", "--device", "cpu",
                                 "--episode-length", "0.2", "--obs-noise", "--domain-rand"])
    assert result.exit_code == 0, result.output
    assert "with obs_noise and domain_rand" in result.output
    data = json.loads((tiny_run / "eval_000001_noise_dr.json").read_text())
    assert data["protocol"]["obs_noise"] and data["protocol"]["domain_rand"]
    assert read_evals(tiny_run).keys() == before.keys()
    assert all(not e["protocol"].get("obs_noise") for e in read_evals(tiny_run).values())


def test_evaluation_on_another_course_is_named_apart_and_left_out_of_table1(tiny_run, tmp_path):
    """`--course FILE` evaluates the run's policy on another course (here four gaps instead of three) into its own
    JSON, counted against that course's obstacles, and the report and the plot leave it out."""
    from sdax.plot import read_evals

    four = tmp_path / "leap4.toml"
    four.write_text((COURSE_DIR / "leap.toml").read_text().replace("count = 3", "count = 4"))
    before = read_evals(tiny_run)
    result = runner.invoke(app, ["eval", str(tiny_run), "--skills", "2", "--repeats", "1", "--device", "cpu",
                                 "--episode-length", "0.2", "--course", str(four)])
    assert result.exit_code == 0, result.output
    assert f"on {four}" in result.output
    data = json.loads((tiny_run / "eval_000001_on-leap4.json").read_text())
    assert data["num_obstacles"] == 4 and data["protocol"]["other_course"] == str(four)
    assert data["episodes_by_obstacles_passed"] == {"0": 2, "1": 0, "2": 0, "3": 0, "4": 0}
    assert read_evals(tiny_run).keys() == before.keys()
    assert all(not e["protocol"].get("other_course") for e in read_evals(tiny_run).values())

    missing = runner.invoke(app, ["eval", str(tiny_run), "--device", "cpu", "--course", "nowhere"])
    assert missing.exit_code != 0 and "unknown course 'nowhere'" in missing.output


def test_a_training_terrain_is_evaluated_on_its_evaluation_course(tmp_path):
    """A run trained on leap_spaced (the authors' terrain, a gap every 4 m) is evaluated on the paper's leap track
    (leap_x), during training and by `sdax eval`, as Table 1 (not as another course)."""
    from sdax.plot import read_evals

    result = runner.invoke(app, ["train", "leap_spaced", "--device", "cpu", "--num-envs", "4", "--iterations", "1",
                                 "--out", str(tmp_path), "--name", "spaced", "--set", "ppo.horizon=8",
                                 "--set", "eval_every=1", "--set", "eval_skills=2", "--set", "eval_episode_s=0.2"])
    assert result.exit_code == 0, result.output
    run = tmp_path / "spaced"
    during = json.loads((run / "eval_000001.json").read_text())
    assert during["course"] == "leap_x" and during["num_obstacles"] == 3
    out = tmp_path / "after.json"
    result = runner.invoke(app, ["eval", str(run), "--skills", "2", "--repeats", "1", "--device", "cpu",
                                 "--episode-length", "0.2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    after = json.loads(out.read_text())
    assert after["course"] == "leap_x" and after["num_obstacles"] == 3 and not after["protocol"]["other_course"]
    assert list(read_evals(run)) == [1]
