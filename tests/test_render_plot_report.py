"""render, plot, report on tiny real runs (train -> eval through the CLI), and the experiment scripts' --dry-run."""

import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from sdax.cli import app
from sdax.plot import PAPER_TABLE1, eval_curve, group_label, read_evals, run_plot, seed_band
from sdax.report import _durations, _spread_cell, first_reached, run_report

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]
NAME = "tiny"
SEEDS = (1, 2)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two evaluated seeds of a 2-iteration leap run, plus a copy of one that is not evaluated."""
    out = tmp_path_factory.mktemp("runs")
    dirs = []
    for seed in SEEDS:
        name = f"{NAME}_s{seed}"
        result = runner.invoke(app, ["train", "leap", "--device", "cpu", "--num-envs", "4", "--iterations", "2",
                                     "--out", str(out), "--name", name, "--set", "ppo.horizon=8",
                                     "--seed", str(seed)])
        assert result.exit_code == 0, result.output
        dirs.append(out / name)
    unevaluated = out / f"{NAME}_unevaluated"
    shutil.copytree(dirs[1], unevaluated)
    for run in dirs:
        result = runner.invoke(app, ["eval", str(run), "--skills", "2", "--repeats", "2", "--device", "cpu",
                                     "--episode-length", "0.2"])
        assert result.exit_code == 0, result.output
    return {"evaluated": dirs, "unevaluated": unevaluated, "out": out}


# ----------------------------------------------------------------------------------------------------------
# render


def test_render_video_frames_and_content(runs, tmp_path):
    from sdax.render import run_render

    out = tmp_path / "video" / "skills.mp4"
    result = run_render(runs["evaluated"][0], skills=2, out=out, seconds=0.2, width=96, height=72, fps=25)
    # 0.2 s = 10 control steps -> 11 states (the reset one included); 25 fps shows every second one
    assert result["control_steps"] == 10
    assert result["frames"] == 6
    assert out.is_file() and not list(out.parent.glob("*.tmp*"))
    frames = [f for f in imageio.get_reader(out)]
    assert len(frames) == 6
    assert frames[0].shape == (72, 2 * 96, 3)  # two tiles side by side
    video = np.stack(frames).astype(np.float64)
    assert video.var() > 0
    body = video[:, 30:]  # below the two label lines
    assert np.abs(body[0] - body[-1]).mean() > 0.1, "the robot does not move in 0.2 s of simulation"
    left, right = video[:, :26, :96], video[:, :26, 96:]
    assert np.abs(left - right).mean() > 0.1, "the two tiles' labels (different skills) look the same"


def test_render_relative_out_lands_in_the_run_folder(runs):
    from sdax.render import RenderError, run_render

    run = runs["evaluated"][0]
    with pytest.raises(RenderError, match="fps"):
        run_render(run, out="x.mp4", fps=30)
    assert not (run / "x.mp4").exists()
    result = run_render(run, skills=1, out="x.mp4", seconds=0.04, width=32, height=32, fps=50)
    assert Path(result["video"]) == run / "x.mp4" and (run / "x.mp4").is_file()
    assert result["frames"] == 3  # 2 control steps + the reset state, every one at 50 fps


# ----------------------------------------------------------------------------------------------------------
# plot


def test_roll_pitch_of_known_rotations():
    from sdax.render import _roll_pitch

    quats = np.array([[1.0, 0, 0, 0], [np.cos(0.15), 0, np.sin(0.15), 0], [np.cos(0.1), np.sin(0.1), 0, 0]])
    roll, pitch = _roll_pitch(quats)  # identity; 0.3 rad about y (nose down); 0.2 rad about x
    np.testing.assert_allclose(roll, [0.0, 0.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(pitch, [0.0, 0.3, 0.0], atol=1e-12)


def test_trace_through_the_cli_writes_one_row_per_step_and_skill(runs, tmp_path):
    out = tmp_path / "trace.csv"
    result = runner.invoke(app, ["trace", str(runs["evaluated"][0]), "--skills", "2", "--seconds", "0.2",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "final x" in result.output and "timeout" in result.output  # 0.2 s: both run to the time limit
    lines = out.read_text().splitlines()
    header = lines[0].split(",")
    assert header[:11] == ["t", "skill", "z0", "x", "y", "height", "vx", "roll", "pitch", "obstacles_passed",
                           "done"] and len(header) == 11 + 12
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert rows.shape == (2 * 11, 23)  # 10 control steps of 0.02 s and the start, two skills
    x, vx = rows[rows[:, 1] == 0][:, 3], rows[rows[:, 1] == 0][:, 6]
    np.testing.assert_allclose(vx[1:], np.diff(x) / 0.02, rtol=1e-3, atol=1e-3)  # 5 digits written
    assert rows[0, 3] == pytest.approx(0.6) and rows[0, 5] == pytest.approx(0.32)  # the evaluation's spawn
    assert set(rows[:, 1].tolist()) == {0.0, 1.0}
    assert rows[:, 10].tolist() == [0.0] * 20 + [1.0] * 2  # both episodes over at the time limit, not before


def test_plot_png_size(runs, tmp_path):
    out = run_plot(runs["evaluated"], tmp_path / "curves.png", dpi=50)
    image = imageio.imread(out)
    assert image.shape[:2] == (225, 800)  # figsize 16 x 4.5 in at 50 dpi
    assert image[..., :3].std() > 0
    assert not list(tmp_path.glob("*.tmp*"))


def test_plot_draws_each_seed_past_the_shortest(tmp_path, monkeypatch):
    import matplotlib.axes

    for name, length in (("s1", 30), ("s2", 80)):  # two seeds of one group, stopped at different iterations
        folder = tmp_path / name
        folder.mkdir()
        (folder / "config.json").write_text(json.dumps({"course": "leap", "method": "metra"}))
        lines = [json.dumps({"iteration": i, "charts/obstacles_passed": i / 40, "diversity/weight": 10 / i})
                 for i in range(1, length + 1)]
        (folder / "metrics.jsonl").write_text("\n".join(lines) + "\n")
    reach = {}
    original = matplotlib.axes.Axes.plot

    def plot(ax, x, *args, **kwargs):
        reach[id(ax)] = max(reach.get(id(ax), 0), int(np.max(x)))
        return original(ax, x, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "plot", plot)
    run_plot([tmp_path / "s1", tmp_path / "s2"], tmp_path / "curves.png", dpi=30)
    assert len(reach) == 2 and set(reach.values()) == {80}  # both training panels reach the longer seed's end


def test_plot_draws_a_paper_table_once_for_the_courses_that_share_it(tmp_path, monkeypatch):
    import matplotlib.axes

    for course in ("leap", "leap_x", "climb"):
        folder = tmp_path / course
        folder.mkdir()
        (folder / "config.json").write_text(json.dumps({"course": course, "method": "metra"}))
        (folder / "metrics.jsonl").write_text(json.dumps({"iteration": 1, "charts/obstacles_passed": 0.0}) + "\n")
    labels = []
    monkeypatch.setattr(matplotlib.axes.Axes, "errorbar", lambda ax, *a, **kw: labels.append(kw["label"]))
    run_plot([tmp_path / c for c in ("leap", "leap_x", "climb")], tmp_path / "curves.png", dpi=30)
    assert sorted(labels) == ["climb: paper, SDAX-METRA", "leap, leap_x: paper, SDAX-METRA"]


def test_eval_curve_means_the_seeds_on_the_iterations_they_all_have(tmp_path):
    def run(name, results):
        folder = tmp_path / name
        folder.mkdir()
        for iteration, pct in results.items():
            data = {"iteration": iteration, "success_all_obstacles_pct": {"mean": 0.0, "std": 0.0},
                    "success_any_obstacle_pct": {"mean": pct, "std": 0.0}}
            (folder / f"eval_{iteration:06d}.json").write_text(json.dumps(data))
        return folder

    runs = [run("s1", {500: 10.0, 1000: 50.0}), run("s2", {500: 30.0}), run("s3", {})]
    (runs[0] / "eval_000777.json").write_text("{cut short")  # unreadable files are left out
    assert eval_curve(runs) == ([500], [20.0])  # 1000: only s1 has it; s3 has no evaluation
    assert eval_curve(runs[:1]) == ([500, 1000], [10.0, 50.0])
    assert eval_curve([runs[2]]) == ([], [])


def test_read_evals_takes_the_largest_evaluation_of_an_iteration_then_the_newest(tmp_path):
    """Two evaluations of one iteration: the one with more episodes counts, whatever the files' times (a git
    checkout gives every file the same time); between equal sizes, the newer file."""
    def write(name, repeats, pct, mtime):
        data = {"iteration": 500, "skills": 100, "repeats": repeats, "success_all_obstacles_pct": {"mean": pct},
                "success_any_obstacle_pct": {"mean": pct}}
        (tmp_path / name).write_text(json.dumps(data))
        os.utime(tmp_path / name, (mtime, mtime))

    write("eval_000500.json", 2, 10.0, 2e9)
    write("eval_10repeats_000500.json", 10, 20.0, 1e9)
    assert read_evals(tmp_path)[500]["success_any_obstacle_pct"]["mean"] == 20.0
    write("eval_000500.json", 10, 30.0, 3e9)
    assert read_evals(tmp_path)[500]["success_any_obstacle_pct"]["mean"] == 30.0


def test_group_label_and_seed_band():
    assert group_label({"method": "metra", "diversity_weight": {"mode": "learned", "value": 10.0}}) == \
        "metra, learned λ"
    assert group_label({"method": "metra", "diversity_weight": {"mode": "fixed", "value": 0.1}}) == "metra, λ = 0.1"
    assert group_label({"method": "task-only", "diversity_weight": {"mode": "fixed", "value": 0.0}}) == "task-only"
    parent = {"init_from": "runs/a/checkpoints/ckpt_005000.pt"}  # a fine-tuning is its own group
    assert group_label({"method": "metra", "diversity_weight": {"mode": "learned"}, **parent}) == \
        "metra, learned λ, fine-tuned"
    assert group_label({"method": "metra", "diversity_weight": {"mode": "fixed", "value": 0.05}, **parent}) == \
        "metra, λ = 0.05, fine-tuned"
    a = (np.array([1, 2, 3]), np.array([0.0, 1.0, np.nan]))
    b = (np.array([1, 2, 3, 4]), np.array([2.0, 3.0, 4.0, 5.0]))
    it, mean, low, high = seed_band([a, b])
    np.testing.assert_array_equal(it, [1, 2, 3])  # the iterations every seed reached
    np.testing.assert_allclose(mean, [1.0, 2.0, 4.0])  # NaN (no episode ended) is skipped
    np.testing.assert_allclose(low, [0.0, 1.0, 4.0])
    np.testing.assert_allclose(high, [2.0, 3.0, 4.0])


# ----------------------------------------------------------------------------------------------------------
# report


def _row(markdown: str, *cells: str) -> str:
    rows = [line for line in markdown.splitlines() if line.startswith("| ") and all(c in line for c in cells)]
    assert len(rows) == 1, f"expected one table row with {cells}, got {rows}\n{markdown}"
    return rows[0]


def test_report_tables_from_the_real_runs(runs, tmp_path):
    out = run_report([*runs["evaluated"], runs["unevaluated"]], tmp_path / "docs" / "results.md")
    md = out.read_text()
    evals = [json.loads(next(r.glob("eval_*.json")).read_text()) for r in runs["evaluated"]]
    expected = np.array([e["success_any_obstacle_pct"]["mean"] for e in evals])
    row = _row(md, "metra, learned λ", "2×2, 0.2 s")
    assert f"| {expected.mean():.1f} ± {expected.std():.1f} |" in row
    assert "| 2 | 2 |" in row  # iteration 2, two seeds (the unevaluated copy is not counted)
    cost = _row(md, "metra, learned λ", "64 ± 0")
    assert "| 2 ± 0 |" in cost  # iterations
    assert "| 64 ± 0 |" in cost  # 2 iterations x 8 steps x 4 worlds
    assert f"`{runs['unevaluated']}`: not evaluated" in md
    assert "![" in md and "(curves.png)" in md
    assert (out.parent / "curves.png").is_file()


def test_report_mean_std_over_seeds_and_paper_column(runs, tmp_path):
    """Hand-made eval JSONs at the paper's 3k checkpoint: numbers worked out by hand."""
    numbers = [(40.0, 80.0, 1.0), (60.0, 100.0, 2.0)]  # (all %, any %, obstacles passed) per seed
    dirs = []
    for i, (run, (all_pct, any_pct, passed)) in enumerate(zip(runs["evaluated"], numbers, strict=True)):
        copy = tmp_path / f"seed{i}"
        shutil.copytree(run, copy)
        data = json.loads(next(copy.glob("eval_*.json")).read_text())
        data.update(iteration=3000, success_all_obstacles_pct={"mean": all_pct, "std": 1.0},
                    success_any_obstacle_pct={"mean": any_pct, "std": 1.0},
                    obstacles_passed={"mean": passed, "std": 0.0},
                    skill_spread={"final_x": {"mean": passed / 2, "std": 0.0}, "obstacles_passed": {}})
        (copy / "eval_003000.json").write_text(json.dumps(data))  # newer iteration than eval_000002.json
        dirs.append(copy)
    md = run_report(dirs, tmp_path / "results.md").read_text()
    row = _row(md, "metra, learned λ", "| 3000 |", "/ 3 |")  # the latest-evaluation table
    paper = PAPER_TABLE1["leap"][3000]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:7] == ["metra, learned λ", "3000", "2", "50.0 ± 10.0", "90.0 ± 10.0", "1.50 ± 0.50 / 3",
                         f"{paper[0]:.1f} ± {paper[1]:.1f}"]
    assert cells[8] == "0.75 ± 0.25"  # the skills' spread in final x: 0.5 and 1.0 m
    assert "not evaluated" not in md
    # every evaluated iteration over training: the copied eval_000002.json and the hand-made 3000
    over = md[md.index("### Over training"):md.index("### Training cost")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in over.splitlines()
            if line.startswith("| metra")]
    assert [r[1] for r in rows] == ["2", "3000"] and [r[2] for r in rows] == ["2", "2"]
    assert rows[1][3:6] == ["50.0 ± 10.0", "90.0 ± 10.0", f"{paper[0]:.1f} ± {paper[1]:.1f}"]


def test_report_pools_seeds_stopped_at_different_iterations(runs, tmp_path):
    """Seeds of one group whose runs stopped at iterations 3325 and 3361: one Table 1 row over both."""
    dirs = []
    for i, (run, (iteration, any_pct)) in enumerate(zip(runs["evaluated"], [(3325, 100.0), (3361, 0.0)],
                                                        strict=True)):
        copy = tmp_path / f"seed{i}"
        shutil.copytree(run, copy)
        data = json.loads(next(copy.glob("eval_*.json")).read_text())
        data.update(iteration=iteration, success_any_obstacle_pct={"mean": any_pct, "std": 0.0})
        if i == 1:
            del data["skill_spread"]  # an evaluation from before the spread was measured
        else:
            data["skill_spread"]["final_x"]["mean"] = 0.25
        (copy / f"eval_{iteration:06d}.json").write_text(json.dumps(data))
        dirs.append(copy)
    md = run_report(dirs, tmp_path / "results.md").read_text()
    table = md[:md.index("### Over training")]
    row = _row(table, "metra, learned λ", "3325–3361")
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:3] == ["3325–3361", "2"] and cells[4] == "50.0 ± 50.0" and cells[6] == "—"
    assert cells[8] == "0.25 ± 0.00 (1 of 2 seeds)"  # one seed's evaluation has no skill spread


def test_first_reached_before_any_iteration_and_never():
    """An evaluation at iteration 0 (the untrained policy, or a JSON without an iteration) at the target: 0 s of
    training and no wall clock, not an error; no evaluation at the target: None."""
    key = "success_any_obstacle_pct"
    assert first_reached({0: {key: {"mean": 95.0}}}, [], key) == {"iteration": 0, "seconds": 0, "wall_seconds": None}
    assert first_reached({5: {key: {"mean": 89.9}}}, [{"iteration": i} for i in range(1, 6)], key) is None


def test_durations_give_the_std_in_the_means_unit():
    assert _durations([480.0, 570.0]) == "8.8 min ± 0.8 min"  # not "8.8 min ± 45.0 s"
    assert _durations([100.0, 110.0]) == "105.0 s ± 5.0 s"
    assert _durations([7200.0, 10800.0]) == "2.50 h ± 0.50 h"


def test_spread_cell_without_any_spread_is_a_dash():
    assert _spread_cell([None, None]) == "—"
    assert _spread_cell([0.1, 0.3]) == "0.20 ± 0.10"


def _copy_run(src: Path, dest: Path, config: dict, evals: dict[int, dict]) -> Path:
    """A copy of run folder `src` at `dest` with `config` merged into its config.json and, per iteration of
    `evals`, an eval JSON: src's first one with that iteration and those fields."""
    shutil.copytree(src, dest)
    cfg = json.loads((dest / "config.json").read_text())
    (dest / "config.json").write_text(json.dumps({**cfg, **config}))
    data = json.loads(next(dest.glob("eval_*.json")).read_text())
    for iteration, fields in evals.items():
        (dest / f"eval_{iteration:06d}.json").write_text(json.dumps({**data, "iteration": iteration, **fields}))
    return dest


def test_report_gives_the_paper_number_only_to_the_papers_group(runs, tmp_path):
    """Table 1's SDAX-METRA number sits on the learned-weight row, also over a range of iterations that holds a
    paper iteration (4918–5000), and never on a task-only, fixed-weight or fine-tuning row at that iteration."""
    dirs = [_copy_run(runs["evaluated"][0], tmp_path / name, config, {iteration: {}})
            for name, iteration, config in (
                ("s1", 4918, {}), ("s2", 5000, {}), ("task", 5000, {"method": "task-only"}),
                ("fixed", 5000, {"diversity_weight": {"mode": "fixed", "value": 1.0}}),
                ("ft", 5000, {"init_from": "runs/s2/checkpoints/ckpt_005000.pt"}))]
    table = run_report(dirs, tmp_path / "results.md").read_text().split("### At the paper")[0]
    paper = PAPER_TABLE1["leap"][5000]
    cells = {group: [c.strip() for c in _row(table, f"| {group} |").strip("|").split("|")]
             for group in ("metra, learned λ", "task-only", "metra, λ = 1", "metra, learned λ, fine-tuned")}
    assert cells["metra, learned λ"][1:3] == ["4918–5000", "2"]  # the fine-tuning is not one of its seeds
    assert cells["metra, learned λ"][6] == f"{paper[0]:.1f} ± {paper[1]:.1f} at 5000"
    assert cells["task-only"][1] == cells["metra, λ = 1"][1] == "5000"
    assert cells["task-only"][6] == cells["metra, λ = 1"][6] == cells["metra, learned λ, fine-tuned"][6] == "—"


def test_report_table1_at_the_papers_iterations(runs, tmp_path):
    """Seeds evaluated at 3000 and 5000, at 4918 (stopped short: counts for 5000) and at 4800 (too far: left out),
    and a task-only seed at 5000 with no paper number: the numbers worked out by hand."""
    def success(any_pct):
        return {"success_any_obstacle_pct": {"mean": any_pct, "std": 0.0},
                "success_all_obstacles_pct": {"mean": any_pct / 2, "std": 0.0}}

    dirs = [_copy_run(runs["evaluated"][0], tmp_path / name, config,
                      {it: success(pct) for it, pct in evals.items()})
            for name, config, evals in (("s1", {}, {3000: 100.0, 5000: 100.0}), ("s2", {}, {3000: 0.0, 4918: 50.0}),
                                        ("s3", {}, {4800: 100.0}), ("task", {"method": "task-only"}, {5000: 0.0}))]
    md = run_report(dirs, tmp_path / "results.md").read_text()
    table = md[md.index("### At the paper's iterations"):md.index("### Over training")]
    rows = {tuple(c[:2]): c for line in table.splitlines() if line.startswith("| ") and "---" not in line
            and (c := [x.strip() for x in line.strip("|").split("|")])[0] != "group"}
    paper = PAPER_TABLE1["leap"]
    assert rows["metra, learned λ", "3000"][2:] == ["2 of 3", "25.0 ± 25.0", "50.0 ± 50.0",
                                                    f"{paper[3000][0]:.1f} ± {paper[3000][1]:.1f}", "3000", "2×2"]
    assert rows["metra, learned λ", "5000"][2:7] == ["2 of 3", "37.5 ± 12.5", "75.0 ± 25.0",
                                                     f"{paper[5000][0]:.1f} ± {paper[5000][1]:.1f}", "4918–5000"]
    assert rows["task-only", "5000"][2:7] == ["1 of 1", "0.0 ± 0.0", "0.0 ± 0.0", "—", "5000"]
    assert set(rows) == {("metra, learned λ", "3000"), ("metra, learned λ", "5000"), ("task-only", "5000")}


def test_report_training_cost_leaves_out_a_run_without_metrics(runs, tmp_path):
    """A seed kept without metrics.jsonl counts in Table 1 but not as a run of 0 iterations in the cost."""
    dirs = [tmp_path / f"seed{i}" for i in range(2)]
    for run, copy in zip(runs["evaluated"], dirs, strict=True):
        shutil.copytree(run, copy)
    (dirs[1] / "metrics.jsonl").unlink()
    md = run_report(dirs, tmp_path / "results.md").read_text()
    assert "| 2 | 2 |" in _row(md[:md.index("### Over training")], "metra, learned λ", "/ 3 |")
    cost = md[md.index("### Training cost"):md.index("### Reaching")]
    cells = [c.strip() for c in _row(cost, "metra, learned λ").strip("|").split("|")]
    assert cells[1:4] == ["1", "2 ± 0", "64 ± 0"]  # the one run with metrics: 2 iterations x 8 steps x 4 worlds


def test_report_first_iteration_at_the_target_and_its_training_time(runs, tmp_path):
    """Evaluations at 1000 / 2000 / 3000 over metrics of 0.3 s an iteration: the first at >= 90 % and the minutes to
    it, worked out by hand, with the wall clock where the run logged it; a run whose metrics miss an iteration has
    no time to give, not a shorter one."""
    percents = {1000: (0.0, 50.0), 2000: (10.0, 95.0), 3000: (92.0, 100.0)}  # iteration -> (all %, any %)
    dirs = []
    for name, missing in (("whole", None), ("gap", 5)):
        copy = tmp_path / name
        shutil.copytree(runs["evaluated"][0], copy)
        data = json.loads(next(copy.glob("eval_*.json")).read_text())
        for path in copy.glob("eval_*.json"):
            path.unlink()
        for iteration, (all_pct, any_pct) in percents.items():
            if name == "gap":
                all_pct = 0.0  # never at 90 % under "every obstacle"
            (copy / f"eval_{iteration:06d}.json").write_text(json.dumps(
                {**data, "iteration": iteration, "success_all_obstacles_pct": {"mean": all_pct, "std": 0.0},
                 "success_any_obstacle_pct": {"mean": any_pct, "std": 0.0}}))
        metrics = [{"iteration": i, "charts/rollout_time_s": 0.2, "charts/update_time_s": 0.1}
                   for i in range(1, 3001) if i != missing]
        if name == "whole":  # a run that logged its wall clock: 0.5 s an iteration
            metrics = [{**m, "charts/wall_time_s": 0.5 * m["iteration"]} for m in metrics]
        (copy / "metrics.jsonl").write_text("".join(json.dumps(m) + "\n" for m in metrics))
        dirs.append(copy)
    md = run_report(dirs, tmp_path / "results.md").read_text()
    reached = md[md.index("### Reaching 90 %"):]
    whole = [c.strip() for c in _row(reached, "`whole`").strip("|").split("|")]
    assert whole[3:] == ["3", "2000 (10.0 min, 16.7 min wall clock)",  # 2000 x 0.3 s; 2000 x 0.5 s
                         "3000 (15.0 min, 25.0 min wall clock)"]
    gap = [c.strip() for c in _row(reached, "`gap`").strip("|").split("|")]
    assert gap[3:] == ["3", "2000 (training time unknown)", "not by 3000"]
    summary = [c.strip() for c in _row(reached, "| metra, learned λ | 2 |").strip("|").split("|")]
    assert summary[2:] == ["2 of 2 seeds, median 10.0 min, slowest 10.0 min (1 timed)",  # the gap run: no time
                           "1 of 2 seeds, median 15.0 min, slowest 15.0 min"]


# ----------------------------------------------------------------------------------------------------------
# scripts


def _script(script: str, out: Path, *args: str, **env) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(ROOT / "scripts" / script), *args], capture_output=True, text=True,
                          env={**os.environ, "OUT": str(out), "SDAX": "sdax", **env}, timeout=30)


def _dry_run(script: str, out: Path, **env) -> list[str]:
    result = _script(script, out, "--dry-run", **env)
    assert result.returncode == 0, result.stderr
    return [line for line in result.stdout.splitlines() if line.strip()]


def _train_options() -> set[str]:
    command = typer.main.get_command(app).commands["train"]
    return {opt for param in command.params for opt in param.opts if opt.startswith("--")}


def test_leap_seeds_dry_run_prints_train_eval_report(tmp_path):
    lines = _dry_run("leap_seeds.sh", tmp_path, TINY="1")
    assert len(lines) == 7
    runs = [tmp_path / "leap" / f"metra_s{s}" for s in (1, 2, 3)]
    known = _train_options()
    for seed, line in zip((1, 2, 3), lines[:3], strict=True):
        argv = shlex.split(line)
        assert argv[:3] == ["sdax", "train", "leap"]
        assert {a for a in argv if a.startswith("--")} <= known, line
        joined = " ".join(argv)
        assert f"--seed {seed}" in joined and "--num-envs 4" in joined and "--device cpu" in joined
        assert f"--out {tmp_path / 'leap'} --name metra_s{seed}" in joined
    for run, line in zip(runs, lines[3:6], strict=True):
        assert shlex.split(line)[:3] == ["sdax", "evaluate-skills", str(run)]
    report = shlex.split(lines[6])
    assert report[:2] == ["sdax", "report"] and report[2:5] == [str(r) for r in runs]
    assert report[5] == "--out" and report[6].endswith("leap_seeds/results.md")


def test_dry_run_resumes_existing_folders(tmp_path):
    done = tmp_path / "leap" / "metra_s2"
    (done / "checkpoints").mkdir(parents=True)
    (done / "checkpoints" / "ckpt_000002.pt").write_bytes(b"")
    stale = tmp_path / "leap" / "metra_s3"  # stopped before its first checkpoint
    stale.mkdir(parents=True)
    lines = _dry_run("leap_seeds.sh", tmp_path, TINY="1")
    assert shlex.split(lines[1]) == ["sdax", "train", "--resume", str(done), "--device", "cpu", "--iterations", "2"]
    mv = shlex.split(lines[2])
    assert mv[:2] == ["mv", str(stale)] and mv[2].startswith(f"{stale}.stale-")
    assert shlex.split(lines[3])[:3] == ["sdax", "train", "leap"]
    assert stale.is_dir(), "--dry-run must not move anything"


def test_task_only_and_fixed_weight_scripts(tmp_path):
    lines = _dry_run("leap_task_only.sh", tmp_path)
    trains = [shlex.split(line) for line in lines if line.startswith("sdax train")]
    assert len(trains) == 3 and all(argv[argv.index("--method") + 1] == "task-only" for argv in trains)
    assert all("--num-envs" not in argv for argv in trains)  # full size without TINY

    lines = _dry_run("leap_fixed_weights.sh", tmp_path)
    trains = [shlex.split(line) for line in lines if line.startswith("sdax train")]
    weights = [argv[argv.index("--diversity-weight") + 1] if "--diversity-weight" in argv else "learned"
               for argv in trains]
    assert weights == ["learned", "0.01", "0.1", "1", "10"]
    assert sum(line.startswith("sdax evaluate-skills") for line in lines) == 5
    assert lines[-1].startswith("sdax report")


def test_seeds_choose_the_scripts_seeds(tmp_path):
    lines = _dry_run("leap_fixed_weights.sh", tmp_path, SEEDS="2 7")
    trains = [shlex.split(line) for line in lines if line.startswith("sdax train")]
    names = [argv[argv.index("--name") + 1] for argv in trains]
    assert names == [f"metra{w}_s{s}" for s in (2, 7) for w in ("", "_w0.01", "_w0.1", "_w1", "_w10")]
    assert [argv[argv.index("--seed") + 1] for argv in trains] == ["2"] * 5 + ["7"] * 5
    assert len(shlex.split(lines[-1])) == 2 + 10 + 2  # sdax report, the ten runs, --out FILE

    result = _script("leap_task_only.sh", tmp_path, "--dry-run", SEEDS="1 two")
    assert result.returncode == 2 and "SEEDS holds 'two'" in result.stderr and not result.stdout


def test_script_rejects_unknown_argument(tmp_path):
    result = _script("leap_seeds.sh", tmp_path, "--bogus")
    assert result.returncode == 2 and "--bogus" in result.stderr
    assert not (tmp_path / "leap").exists()


def test_gpu_share_runs_side_by_side_and_brings_back_artifacts(tmp_path):
    """scripts/gpu_share.sh (the GPU machine's several-runs-per-call script) on two tiny CPU runs."""
    tiny = "--device cpu --num-envs 4 --set ppo.horizon=8 --iterations 2"
    env = {**os.environ, "PYTHON": sys.executable,
           "EVAL": "--skills 2 --repeats 1 --episode-length 0.2"}
    result = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_share.sh"), "out", "300", f"sdax={tiny}",
                             f"task={tiny} --method task-only"], cwd=tmp_path, env=env, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    for name, method in (("sdax", "metra"), ("task", "task-only")):
        assert not (tmp_path / "out" / name).exists()  # one file per run comes back
        shutil.unpack_archive(tmp_path / "out" / f"{name}.tar.gz", tmp_path / "back")
        back = tmp_path / "back" / name
        assert (back / "checkpoints" / "ckpt_000002.pt").is_file() and (back / "eval_000002.json").is_file()
        assert len((back / "metrics.jsonl").read_text().splitlines()) == 2
        assert json.loads((back / "config.json").read_text())["method"] == method
        assert f"== {name}" in result.stdout
    # what came back is a run folder that a fresh machine resumes (the take-back case)
    fresh = tmp_path / "fresh"
    (fresh / "runs").mkdir(parents=True)
    shutil.copytree(tmp_path / "back" / "sdax", fresh / "runs" / "sdax")
    resumed = subprocess.run([sys.executable, "-m", "sdax", "train", "--resume", "runs/sdax", "--iterations", "3"],
                             cwd=fresh, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert (fresh / "runs" / "sdax" / "checkpoints" / "ckpt_000003.pt").is_file()
    assert len((fresh / "runs" / "sdax" / "metrics.jsonl").read_text().splitlines()) == 3


def test_gpu_share_eval_none_only_trains(tmp_path):
    tiny = "--device cpu --num-envs 4 --set ppo.horizon=8 --iterations 1"
    result = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_share.sh"), "out", "300", f"a={tiny}"],
                            cwd=tmp_path, env={**os.environ, "PYTHON": sys.executable, "EVAL": "none", "MPS": "1"},
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "CUDA MPS" in result.stdout  # MPS=1 says whether the daemon ran; without one (no GPU) the runs still train
    shutil.unpack_archive(tmp_path / "out" / "a.tar.gz", tmp_path / "back")
    assert (tmp_path / "back" / "a" / "checkpoints" / "ckpt_000001.pt").is_file()
    assert not list((tmp_path / "back" / "a").glob("eval_*.json"))
    # a second call resumes the run with its options and EXTRA: a resume may change the speed settings
    result = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_share.sh"), "out2", "300", f"a={tiny} --iterations 2"],
                            cwd=tmp_path, env={**os.environ, "PYTHON": sys.executable, "EVAL": "none",
                                               "EXTRA": "--set tf32=true"},
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    run = tmp_path / "runs" / "a"
    assert len((run / "metrics.jsonl").read_text().splitlines()) == 2
    assert json.loads((run / "config.json").read_text())["tf32"] is True
    # a fine-tuning from runs/a starts as a new run folder, then resumes without its finetune options
    spec = "ft=finetune runs/a --obs-noise --iterations 1"
    for call, extra in (("out3", ""), ("out4", "--iterations 2")):
        result = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_share.sh"), call, "300", spec], cwd=tmp_path,
                                env={**os.environ, "PYTHON": sys.executable, "EVAL": "none", "EXTRA": extra},
                                capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, result.stdout + result.stderr
    ft = tmp_path / "runs" / "ft"
    config = json.loads((ft / "config.json").read_text())
    assert config["obs_noise"] is True and config["init_from"].endswith("a/checkpoints/ckpt_000002.pt")
    assert sorted(p.name for p in (ft / "checkpoints").iterdir()) == ["ckpt_000001.pt", "ckpt_000002.pt"]  # anew
    assert len((ft / "metrics.jsonl").read_text().splitlines()) == 2


def test_gpu_share_fails_when_a_run_fails(tmp_path):
    result = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_share.sh"), "out", "10", "a"], cwd=tmp_path,
                            env={**os.environ, "PYTHON": str(tmp_path / "missing-python")}, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 1 and "error: training a failed" in result.stdout
    assert "missing-python" in result.stdout.split("error: training a failed")[1].splitlines()[0]  # the log's reason


def test_gpu_share_resume_only_refuses_a_missing_run(tmp_path):
    (tmp_path / "runs" / "a").mkdir(parents=True)  # a folder without a checkpoint does not resume either
    result = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_share.sh"), "out", "10", "a", "b=--seed 2"],
                            cwd=tmp_path, env={**os.environ, "PYTHON": sys.executable, "RESUME": "1"},
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "RESUME=1 but runs/a has no checkpoint" in result.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs" / "b").exists()


def _keep_runs_repo(tmp_path):
    """A git checkout with scripts/keep_runs.sh and one run folder, runs/a, with checkpoints 1 and 2."""
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    (tmp_path / "scripts").mkdir()
    for script in ("keep_runs.sh", "_lib.sh"):
        shutil.copy(ROOT / "scripts" / script, tmp_path / "scripts")
    shutil.copy(ROOT / ".gitignore", tmp_path)
    run = tmp_path / "runs" / "a"
    (run / "checkpoints").mkdir(parents=True)
    for name in ("config.json", "metrics.jsonl", "eval_000002.json", "train.log"):
        (run / name).write_text(name)
    for it in (1, 2):
        (run / "checkpoints" / f"ckpt_00000{it}.pt").write_text(str(it))

    def keep_runs(*args):
        return subprocess.run(["bash", "scripts/keep_runs.sh", *args], cwd=tmp_path, capture_output=True, text=True,
                              timeout=60)
    return run, keep_runs


def test_keep_runs_keeps_the_latest_checkpoint_and_restores(tmp_path):
    """scripts/keep_runs.sh: a run folder survives into the next session's clean checkout through git."""
    run, keep_runs = _keep_runs_repo(tmp_path)

    assert keep_runs("keep", "a").returncode == 0
    kept = tmp_path / "docs" / "runs" / "a"
    assert sorted(p.name for p in kept.iterdir()) == ["checkpoints", "config.json", "eval_000002.json", "metrics.jsonl"]
    assert [p.name for p in (kept / "checkpoints").iterdir()] == ["ckpt_000002.pt"]
    ignored = subprocess.run(["git", "check-ignore", "-q", "docs/runs/a/checkpoints/ckpt_000002.pt"], cwd=tmp_path)
    assert ignored.returncode == 1  # the kept copy can be committed (runs/ itself stays ignored)
    bad = keep_runs("keep", "missing")
    assert bad.returncode == 1 and "runs/missing" in bad.stderr
    shutil.rmtree(tmp_path / "runs")  # the next session's checkout
    assert keep_runs("restore").returncode == 0
    assert (tmp_path / "runs" / "a" / "checkpoints" / "ckpt_000002.pt").read_text() == "2"
    assert "exists" in keep_runs("restore").stdout  # a run folder in runs/ is never overwritten
    assert keep_runs("pack", "out/runs.tar.xz").returncode == 0
    listed = subprocess.run(["tar", "-tJf", "out/runs.tar.xz"], cwd=tmp_path, capture_output=True, text=True)
    assert "a/checkpoints/ckpt_000002.pt" in listed.stdout.split() and "ckpt_000001" not in listed.stdout
    unsaved = keep_runs("light")  # the kept copy is not in git yet: deleting it would lose it
    assert unsaved.returncode == 1 and "git does not hold" in unsaved.stderr and kept.exists()
    subprocess.run(["git", "add", "docs"], cwd=tmp_path, check=True)
    assert keep_runs("light").returncode == 0
    assert not (tmp_path / "docs").exists()
    assert keep_runs("pack", "out/again.tar.xz").returncode == 1  # no kept run left to pack
    assert not (tmp_path / "out" / "again.tar.xz").exists()
    assert not kept.exists()
    shutil.rmtree(tmp_path / "runs")
    restored = keep_runs("restore")
    assert restored.returncode == 1 and "git checkout -- docs)" in restored.stderr
    subprocess.run(["git", "checkout", "--", "docs"], cwd=tmp_path, check=True)
    assert keep_runs("restore").returncode == 0
    assert (tmp_path / "runs" / "a" / "checkpoints" / "ckpt_000002.pt").exists()


def test_keep_runs_unpacks_what_a_gpu_call_brought_back(tmp_path):
    """keep_runs.sh unpack: NAME.tar.gz files (as gpu_share.sh brings them back) become runs/NAME and kept copies,
    but never replace a run that is further along, and never after 'light' deleted the kept runs."""
    run, keep_runs = _keep_runs_repo(tmp_path)
    back = tmp_path / "back"
    back.mkdir()

    def archive(checkpoint, metrics):  # back/a.tar.gz holding a/ with one checkpoint
        staged = tmp_path / "staged"
        shutil.rmtree(staged, ignore_errors=True)
        (staged / "a" / "checkpoints").mkdir(parents=True)
        (staged / "a" / "config.json").write_text("config")
        (staged / "a" / "metrics.jsonl").write_text(metrics)
        (staged / "a" / "checkpoints" / checkpoint).write_text(checkpoint)
        subprocess.run(["tar", "-czf", str(back / "a.tar.gz"), "-C", str(staged), "a"], check=True)

    archive("ckpt_000005.pt", "to 5")
    result = keep_runs("unpack", "back")
    assert result.returncode == 0, result.stderr
    assert (run / "metrics.jsonl").read_text() == "to 5" and [p.name for p in (run / "checkpoints").iterdir()] == [
        "ckpt_000005.pt"]
    kept = tmp_path / "docs" / "runs" / "a"
    assert [p.name for p in (kept / "checkpoints").iterdir()] == ["ckpt_000005.pt"]
    archive("ckpt_000003.pt", "started over")  # a run that started over must not replace the one further along
    behind = keep_runs("unpack", "back")
    assert behind.returncode == 1 and "behind runs/a" in behind.stderr
    assert (run / "metrics.jsonl").read_text() == "to 5" and not list((tmp_path / "runs").glob(".*"))
    shutil.rmtree(tmp_path / "runs")  # a new checkout, before restore: the kept copy is further along
    behind_kept = keep_runs("unpack", "back")
    assert behind_kept.returncode == 1 and "behind docs/runs/a" in behind_kept.stderr
    assert keep_runs("restore").returncode == 0
    nothing = keep_runs("unpack", "nowhere")
    assert nothing.returncode == 1 and "no NAME.tar.gz in nowhere" in nothing.stderr
    subprocess.run(["git", "add", "docs"], cwd=tmp_path, check=True)
    for checkpoint in ("ckpt_000007.pt", "ckpt_000008.pt"):  # the replaced kept checkpoint is a deleted file
        archive(checkpoint, f"to {checkpoint[-4]}")          # in git, not a run that 'light' deleted
        again = keep_runs("unpack", "back")
        assert again.returncode == 0, again.stderr
    assert [p.name for p in (kept / "checkpoints").iterdir()] == ["ckpt_000008.pt"]
    subprocess.run(["git", "add", "docs"], cwd=tmp_path, check=True)
    assert keep_runs("light").returncode == 0
    archive("ckpt_000009.pt", "to 9")
    lightened = keep_runs("unpack", "back")
    assert lightened.returncode == 1 and "git checkout -- docs)" in lightened.stderr
    assert (run / "metrics.jsonl").read_text() == "to 8"
