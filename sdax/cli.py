"""The `sdax` command line. Commands parse, build a frozen config, and call one run_* function; known
errors become one line on stderr and exit code 2."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Skill Discovery As eXploration: agile quadruped parkour on MuJoCo Warp.")
course_app = typer.Typer(no_args_is_help=True, help="Inspect parkour courses.")
app.add_typer(course_app, name="course")
console = Console(soft_wrap=True)
err = Console(stderr=True)


def _fail(message: str, code: int = 2):
    err.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def _require_folders(runs: list[Path]):
    """Every path named must be a folder: a typo is an error, not an empty row or plot."""
    for run in runs:
        if not run.is_dir():
            _fail(f"{run}: no such run folder")


def _known_errors():
    from sdax.checkpoint import CheckpointError
    from sdax.config import ConfigError
    from sdax.course import CourseError
    from sdax.env import EnvError
    from sdax.render import RenderError

    return (ConfigError, CourseError, EnvError, CheckpointError, RenderError)


class _Guard:
    """Turn the project's own errors into one line and exit 2."""

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if exc is not None and isinstance(exc, _known_errors()):
            _fail(str(exc).splitlines()[0] if str(exc) else kind.__name__)
        return False


class Method(str, Enum):
    metra = "metra"
    diayn = "diayn"
    rnd = "rnd"
    task_only = "task-only"
    div_only = "div-only"


class Device(str, Enum):
    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"


def _parse_weight(text: str) -> float | None:
    if text == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        _fail(f"--diversity-weight must be 'auto' or a number >= 0, got '{text}'")
    if not math.isfinite(value) or value < 0:
        _fail(f"--diversity-weight must be 'auto' or a finite number >= 0, got '{text}'")
    return value


@app.command()
def train(
    course: Annotated[str | None, typer.Argument(help="Course name (see `sdax course list`) or a .toml file "
                                                       "(default: leap).")] = None,
    method: Annotated[Method | None, typer.Option(help="Skill method preset (default: metra).")] = None,
    diversity_weight: Annotated[str | None, typer.Option(help="'auto' (learned, Eq. 3) or a fixed weight "
                                                              "(default: auto).")] = None,
    num_envs: Annotated[int | None, typer.Option(help="Parallel worlds (default 4096).")] = None,
    iterations: Annotated[int | None, typer.Option(help="PPO iterations.")] = None,
    seed: Annotated[int | None, typer.Option(help="Random seed.")] = None,
    device: Annotated[Device, typer.Option(help="Where to simulate and learn.")] = Device.auto,
    out: Annotated[Path, typer.Option(help="Folder that receives the run folder.")] = Path("runs"),
    name: Annotated[str | None, typer.Option(help="Run folder name.")] = None,
    resume: Annotated[Path | None, typer.Option(help="Continue the run in this folder.")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="Override a config field: key=value.")] = None,
):
    """Train a skill-conditioned policy on a course (SDAX-METRA with a learned weight by default)."""
    with _Guard():
        from sdax.config import apply_overrides, preset
        from sdax.course import load_course
        from sdax.train import load_run_config, run_train

        weight = _parse_weight(diversity_weight or "auto")
        if resume is not None:
            if not resume.is_dir():
                _fail(f"--resume {resume}: no such run folder")
            cfg = load_run_config(resume)
            given = {"course": course, "method": method.value if method else None, "num_envs": num_envs,
                     "seed": seed}
            for key, value in given.items():  # what a resume cannot change, it refuses, naming the value
                if value is not None and value != getattr(cfg, key):
                    _fail(f"cannot resume {resume}: it was trained with {key} {getattr(cfg, key)!r}, not {value!r}")
            trained_weight = cfg.diversity_weight.value if cfg.diversity_weight.mode == "fixed" else None
            if diversity_weight is not None and weight != trained_weight:  # repeating the run's own weight is fine
                _fail(f"cannot resume {resume}: it was trained with --diversity-weight "
                      f"{'auto' if trained_weight is None else trained_weight}, not {diversity_weight}")
            if iterations is not None:
                cfg = replace(cfg, iterations=iterations)
            if device != Device.auto:
                cfg = replace(cfg, device=device.value)
            cfg = apply_overrides(cfg, set_ or []).validate()
            run_train(cfg, resume_dir=resume)
            return
        course = course or "leap"
        load_course(course)
        fields = {"course": course, "device": device.value, "out_dir": str(out), "run_name": name}
        for key, value in (("num_envs", num_envs), ("iterations", iterations), ("seed", seed)):
            if value is not None:
                fields[key] = value
        cfg = preset((method or Method.metra).value, **fields)
        if weight is not None:
            cfg = replace(cfg, diversity_weight=replace(cfg.diversity_weight, mode="fixed", value=weight))
        cfg = apply_overrides(cfg, set_ or []).validate()
        run_train(cfg)


@app.command()
def finetune(
    run: Annotated[Path, typer.Argument(help="Run folder to continue from (its latest checkpoint).")],
    domain_rand: Annotated[bool, typer.Option(help="Randomize mass, friction, motor strength and spawn.")] = False,
    obs_noise: Annotated[bool, typer.Option(help="Add the paper's observation noise.")] = False,
    iterations: Annotated[int, typer.Option(help="Iterations of the new run.")] = 5000,
    checkpoint: Annotated[Path | None, typer.Option(help="Checkpoint file (default: the latest).")] = None,
    name: Annotated[str | None, typer.Option(help="Run folder name (default: RUN-finetune).")] = None,
    device: Annotated[Device, typer.Option(help="Device.")] = Device.auto,
    set_: Annotated[list[str] | None, typer.Option("--set", help="Override a config field: key=value.")] = None,
):
    """Continue training a run with domain randomization and/or observation noise, as a new run folder."""
    with _Guard():
        from sdax.checkpoint import latest_checkpoint
        from sdax.config import apply_overrides
        from sdax.train import load_run_config, run_train

        _require_folders([run])
        if not (domain_rand or obs_noise):
            _fail("finetune needs --domain-rand and/or --obs-noise")
        parent = load_run_config(run)
        ckpt = checkpoint or latest_checkpoint(run / "checkpoints")
        if not Path(ckpt).is_file():
            _fail(f"--checkpoint {ckpt}: no such file")
        cfg = replace(parent, iterations=iterations, domain_rand=domain_rand or parent.domain_rand,
                      obs_noise=obs_noise or parent.obs_noise, init_from=str(ckpt), out_dir=str(run.parent),
                      run_name=name or f"{run.name}-finetune", device=device.value)
        cfg = apply_overrides(cfg, set_ or []).validate()
        run_train(cfg)


def _print_eval(result: dict) -> None:
    def pm(d):
        return f"{d['mean']:.1f} ± {d['std']:.1f}"

    title = (f"{result['course']}: ratio of successful skills (%), {result['skills']} skills x "
             f"{result['repeats']} repeats, iteration {result['iteration']}")
    extra = [name for name in ("obs_noise", "domain_rand") if result["protocol"].get(name)]
    if extra:
        title += f", with {' and '.join(extra)}"
    if result["protocol"]["other_course"]:
        title += f", on {result['protocol']['other_course']}"
    table = Table(title=title)
    table.add_column("passes every obstacle", justify="center")
    table.add_column("passes >= 1 obstacle (authors' count)", justify="center")
    table.add_column("obstacles passed", justify="center")
    op = result["obstacles_passed"]
    table.add_row(pm(result["success_all_obstacles_pct"]), pm(result["success_any_obstacle_pct"]),
                  f"{op['mean']:.2f} ± {op['std']:.2f} / {result['num_obstacles']}")
    console.print(table)
    causes = ", ".join(f"{k} {v}" for k, v in sorted(result["episode_end_causes"].items())) or "none"
    best = result["best_skill"]
    console.print(f"episode ends: {causes}")
    by_passed = ", ".join(f"{k}: {v}" for k, v in result["episodes_by_obstacles_passed"].items())
    console.print(f"episodes by obstacles passed: {by_passed}")
    console.print(f"best skill z = {best.get('skill')} ({best['obstacles_passed']:.2f} obstacles)", markup=False)
    spread = result["skill_spread"]
    console.print(f"skills differ by (std over skills): final x {spread['final_x']['mean']:.3f} m, obstacles passed "
                  f"{spread['obstacles_passed']['mean']:.2f}")
    console.print(f"wrote {result['json']} ({result['seconds']:.0f} s on {result['device']})")


@app.command("evaluate-skills")
def evaluate_skills(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    skills: Annotated[int, typer.Option(help="Skills z ~ N(0, I) per repeat.")] = 100,
    repeats: Annotated[int, typer.Option(help="Repeats for the mean ± std.")] = 10,
    episodes_per_skill: Annotated[int, typer.Option(help="Episodes per skill.")] = 1,
    checkpoint: Annotated[Path | None, typer.Option(help="Checkpoint file (default: the latest).")] = None,
    device: Annotated[Device, typer.Option(help="Device.")] = Device.auto,
    seed: Annotated[int, typer.Option(help="Seed of the sampled skills.")] = 0,
    episode_length: Annotated[float | None, typer.Option(help="Episode length in s (default: course).")] = None,
    out: Annotated[Path | None, typer.Option(help="JSON file (default: RUN/eval_<iteration>.json).")] = None,
    obs_noise: Annotated[bool, typer.Option(help="Robustness: the paper's observation noise (JSON name *_noise).")]
    = False,
    domain_rand: Annotated[bool, typer.Option(help="Robustness: the paper's dynamics randomization (*_dr).")] = False,
    course: Annotated[str | None, typer.Option(help="Generalization: another course, name or TOML (*_on-NAME).")]
    = None,
):
    """Ratio of successful skills (paper, Table 1) under the authors' evaluation protocol."""
    with _Guard():
        from sdax.evaluate import EvalConfig, run_evaluate

        _require_folders([run])
        ecfg = EvalConfig(skills=skills, repeats=repeats, episodes_per_skill=episodes_per_skill,
                          checkpoint=str(checkpoint) if checkpoint else None, device=device.value, seed=seed,
                          episode_length_s=episode_length, obs_noise=obs_noise, domain_rand=domain_rand,
                          course=course)
        _print_eval(run_evaluate(run, ecfg, out))


app.command("eval", help="Alias of evaluate-skills.")(evaluate_skills)


class Format(str, Enum):
    onnx = "onnx"
    torchscript = "torchscript"


@app.command()
def export(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    format: Annotated[Format, typer.Option("--format", help="File format.")] = Format.onnx,
    skill: Annotated[str, typer.Option(help="'best' (from the newest eval), 'input', or z values 'a,b'.")] = "best",
    out: Annotated[Path | None, typer.Option(help="Policy file (default: RUN/export/...).")] = None,
    checkpoint: Annotated[Path | None, typer.Option(help="Checkpoint file (default: the latest).")] = None,
    verify: Annotated[bool, typer.Option(help="Check parity with torch and run closed loop in C MuJoCo.")] = False,
    episode_length: Annotated[float | None, typer.Option(help="Verification episode length in s.")] = None,
    device: Annotated[Device, typer.Option(help="Device of the MuJoCo Warp verification.")] = Device.cpu,
):
    """A deployable policy (normalizer folded in, mean action) plus FILE.json metadata."""
    with _Guard():
        from sdax.export import run_export

        _require_folders([run])
        result = run_export(run, fmt=format.value, skill=skill, out=out, checkpoint=str(checkpoint) if checkpoint
                            else None, verify=verify, episode_length_s=episode_length, device=device.value)
        console.print(f"wrote {result['path']} and {result['metadata_path']}")
        if verify:
            v = result["verify"]
            console.print(f"parity: max |exported - torch| = {v['max_abs_diff']:.2e} over {v['samples']} observations")
            console.print(f"closed loop, z = {v['skill']}: C MuJoCo {v['mujoco']['obstacles_passed']:g} obstacles "
                          f"(x {v['mujoco']['final_x']:.2f} m), MuJoCo Warp {v['warp']['obstacles_passed']:g} "
                          f"obstacles (x {v['warp']['final_x']:.2f} m)", markup=False)


@app.command()
def render(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    skills: Annotated[int, typer.Option(help="Skills shown side by side.")] = 4,
    out: Annotated[Path, typer.Option(help="Video file.")] = Path("skills.mp4"),
    checkpoint: Annotated[Path | None, typer.Option(help="Checkpoint file (default: the latest).")] = None,
    seconds: Annotated[float | None, typer.Option(help="Episode length in s (default: course).")] = None,
    width: Annotated[int, typer.Option(help="Width of one tile in pixels.")] = 320,
    height: Annotated[int, typer.Option(help="Height of one tile in pixels.")] = 240,
    fps: Annotated[int, typer.Option(help="Frames per second (divides 50).")] = 25,
    device: Annotated[Device, typer.Option(help="Device of the simulation.")] = Device.cpu,
):
    """A headless video of several skills on the course, side by side."""
    with _Guard():
        from sdax.render import run_render

        _require_folders([run])
        result = run_render(run, skills=skills, out=out.resolve(), checkpoint=str(checkpoint) if checkpoint else None,
                            seconds=seconds, width=width, height=height, device=device.value, fps=fps)
        console.print(f"wrote {result['video']} ({result['frames']} frames, obstacles passed "
                      f"{result['obstacles_passed']})")


@app.command()
def trace(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    skills: Annotated[int, typer.Option(help="Skills, one episode each (the skills `render` shows).")] = 4,
    out: Annotated[Path, typer.Option(help="CSV file (relative: inside the run folder).")] = Path("trace.csv"),
    checkpoint: Annotated[Path | None, typer.Option(help="Checkpoint file (default: the latest).")] = None,
    seconds: Annotated[float | None, typer.Option(help="Episode length in s (default: course).")] = None,
    device: Annotated[Device, typer.Option(help="Device of the simulation.")] = Device.cpu,
):
    """Where and how each skill's evaluation episode goes: a CSV of the base's state and joint angles per control
    step, and a table of how far each skill got."""
    with _Guard():
        from sdax.render import run_trace

        _require_folders([run])
        result = run_trace(run, skills=skills, out=out, checkpoint=str(checkpoint) if checkpoint else None,
                           seconds=seconds, device=device.value)
        table = Table(title=f"{result['course']}, iteration {result['iteration']}, one episode per skill")
        for column in ("skill z", "obstacles passed", "final x (m)", "peak height (m)", "ended at (s)"):
            table.add_column(column, justify="right")
        for s in result["skills"]:
            table.add_row(", ".join(f"{v:.2f}" for v in s["skill"]),
                          f"{s['obstacles_passed']:.0f} / {result['num_obstacles']}", f"{s['final_x']:.2f}",
                          f"{s['peak_height']:.2f}", f"{s['seconds']:.2f}" if s["ended"] else "timeout")
        console.print(table)
        console.print(f"wrote {result['trace']} ({result['control_steps']} control steps)")


@app.command()
def plot(
    runs: Annotated[list[Path], typer.Argument(help="Run folders (seeds of a method are grouped).")],
    out: Annotated[Path, typer.Option(help="PNG file.")] = Path("curves.png"),
):
    """Obstacles passed and the diversity weight vs iteration, with a band over seeds."""
    with _Guard():
        from sdax.plot import run_plot

        _require_folders(runs)
        if not any((run / "config.json").is_file() for run in runs):
            _fail("no run folder (one with config.json) among the folders given")
        console.print(f"wrote {run_plot(runs, out)}")


@app.command()
def report(
    runs: Annotated[list[Path], typer.Argument(help="Run folders (evaluate them first).")],
    out: Annotated[Path, typer.Option(help="Markdown file (curves.png is written beside it).")] = Path(
        "docs/results.md"),
):
    """Mean ± std tables over seeds of evaluated runs, beside the paper's Table 1, plus the curves."""
    with _Guard():
        from sdax.report import run_report

        _require_folders(runs)
        console.print(f"wrote {run_report(runs, out)}")


@course_app.command("list")
def course_list():
    """List the built-in courses."""
    from sdax.course import available_courses, load_course

    with _Guard():
        table = Table("course", "description")
        for name in available_courses():
            table.add_row(name, load_course(name).description)
        console.print(table)


@course_app.command("show")
def course_show(
    name: Annotated[str, typer.Argument(help="Course name or .toml file.")],
    out: Annotated[Path | None, typer.Option(help="Write the compiled scene as MJCF here.")] = None,
):
    """Print a course summary; --out writes the compiled scene (robot + course) as MJCF."""
    with _Guard():
        from sdax.course import build_scene, describe, load_course
        from sdax.files import write_text_atomic

        course = load_course(name)
        scene = build_scene(course)
        table = Table(title=f"course {course.name}", show_header=False)
        for key, value in describe(course, scene):
            table.add_row(key, value)
        console.print(table)
        if out is not None:
            write_text_atomic(out, scene.spec.to_xml())
            console.print(f"wrote {out}")


@app.command()
def bench(
    course: Annotated[str, typer.Argument(help="Course name.")] = "leap",
    num_envs: Annotated[str, typer.Option(help="World counts, comma separated.")] = "1024,4096,16384",
    steps: Annotated[int, typer.Option(help="Timed control steps per world count.")] = 200,
    device: Annotated[Device, typer.Option(help="Device.")] = Device.auto,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON rows instead of a table.")] = False,
):
    """Physics-only vs full-environment throughput, peak contacts/constraints and device memory."""
    with _Guard():
        from sdax.bench import run_bench

        try:
            counts = [int(v) for v in num_envs.split(",") if v.strip()]
        except ValueError:
            _fail(f"--num-envs must be integers separated by commas, got '{num_envs}'")
        if not counts or min(counts) <= 0 or steps <= 0:
            _fail("--num-envs and --steps must be positive")
        rows = run_bench(course, counts, steps, device.value)
        if as_json:
            print(json.dumps(rows, indent=1))
            return
        table = Table(title=f"sdax bench {course} ({rows[0]['device']}, {steps} control steps)")
        for col in ("worlds", "physics-only steps/s", "env physics steps/s", "env control steps/s", "env/physics",
                    "peak contacts/world", "peak constraints/world", "memory MB"):
            table.add_column(col, justify="right")
        for r in rows:
            table.add_row(str(r["num_envs"]), f"{r['physics_only_steps_per_s']:,.0f}",
                          f"{r['env_physics_steps_per_s']:,.0f}", f"{r['env_control_steps_per_s']:,.0f}",
                          f"{r['env_vs_physics']:.0%}", f"{r['peak_contacts_per_world']} / {r['nconmax']}",
                          f"{r['peak_constraints_per_world']} / {r['njmax']}", f"{r['device_memory_mb']:.0f}")
        console.print(table)


def main():
    app(prog_name="sdax")


if __name__ == "__main__":
    sys.exit(main())
