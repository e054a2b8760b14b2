"""`sdax plot`: the paper's training figures for our runs, seeds grouped by method and diversity-weight setting.

Left: obstacles passed per training episode vs iteration (paper, Fig. "training curves"), mean over seeds with
a min-max band where every seed has data, and each seed as a thin line over its whole run. Middle: successful
skills (%, passes at least one obstacle) of the runs' evaluations (`eval_*.json`, those during training
included), mean over the seeds evaluated at each iteration, beside the paper's Table 1. Right: the diversity
weight lambda vs iteration (paper, Fig. "lambda").
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from sdax.config import read_config_json

OBSTACLES_KEY = "charts/obstacles_passed"
WEIGHT_KEY = "diversity/weight"

PAPER_TABLE1 = {
    "leap": {3000: (43.1, 4.3), 5000: (90.6, 2.6), 10000: (97.1, 2.3)},
    "climb": {7000: (31.0, 3.1), 10000: (58.1, 5.3), 20000: (65.1, 4.2)},
    "crawl": {5000: (20.1, 4.1), 10000: (54.7, 4.7), 15000: (59.9, 5.8)},
}
"""Paper, Table 1: course -> iteration -> (mean, std) % of successful skills z ~ N(0, I) of SDAX-METRA
(100 skills, 10 repeats)."""
PAPER_TABLE1["leap_x"] = PAPER_TABLE1["leap"]  # the same track and task, the base x observed


def read_metrics(run_dir: str | Path) -> list[dict]:
    """metrics.jsonl of a run, one record per iteration; a resumed run's re-run iterations keep the last."""
    path = Path(run_dir) / "metrics.jsonl"
    records: dict[int, dict] = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:  # a line cut short by a kill
                continue
            records[int(record["iteration"])] = record
    return [records[k] for k in sorted(records)]


def read_evals(run_dir: str | Path) -> dict[int, dict]:
    """The run's eval JSONs by evaluated iteration (where one iteration has several, the one with the most episodes,
    then the newest file: git does not keep modification times, so the size decides first): those
    `sdax evaluate-skills` wrote and those of the evaluations during training (`eval_every`). Evaluations with
    observation noise or domain randomization are robustness checks, and those on another course than the run's
    generalization checks: not Table 1, and left out."""
    checks = ("obs_noise", "domain_rand", "other_course")  # protocol flags of the evaluations left out
    found = []
    for path in Path(run_dir).glob("eval_*.json"):
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        protocol = data.get("protocol", {})
        if "success_all_obstacles_pct" in data and not any(protocol.get(name) for name in checks):
            episodes = data.get("skills", 0) * data.get("repeats", 1) * data.get("episodes_per_skill", 1)
            found.append((int(data.get("iteration", 0)), episodes, path.stat().st_mtime, str(path), data))
    return {iteration: {**data, "json": path} for iteration, _, _, path, data in sorted(found, key=lambda f: f[:4])}


def read_config(run_dir: str | Path) -> dict:
    """config.json of a run as a plain dict ({} when missing; ConfigError when unreadable)."""
    path = Path(run_dir) / "config.json"
    return read_config_json(path) if path.is_file() else {}


def group_label(config: dict) -> str:
    """Method and diversity-weight setting of a run, e.g. 'metra, learned λ' or 'metra, λ = 0.1', with
    ', fine-tuned' for a run that started from another run's checkpoint (`sdax finetune`): a second phase is not
    pooled with runs trained from scratch, nor given the paper's Table 1 numbers."""
    method = config.get("method", "?")
    weight = config.get("diversity_weight", {})
    finetuned = ", fine-tuned" if config.get("init_from") else ""
    if method in ("task-only", "rnd", "div-only"):  # presets whose weight is part of the method
        return method + finetuned
    if weight.get("mode") == "fixed":
        return f"{method}, λ = {weight.get('value'):g}{finetuned}"
    return f"{method}, learned λ{finetuned}"


def group_runs(run_dirs) -> dict[tuple[str, str], list[Path]]:
    """(course, group label) -> run folders, in a stable order."""
    groups: dict[tuple[str, str], list[Path]] = {}
    for run in sorted(Path(r) for r in run_dirs):
        config = read_config(run)
        groups.setdefault((config.get("course", "?"), group_label(config)), []).append(run)
    return groups


def curve(records: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    """(iterations, values) of one metric, NaN where the metric was not finite (no episode ended)."""
    it = np.array([r["iteration"] for r in records], dtype=np.int64)
    values = np.array([np.nan if r.get(key) is None else float(r[key]) for r in records], dtype=np.float64)
    return it, values


def seed_band(curves: list[tuple[np.ndarray, np.ndarray]], smooth: int = 1):
    """Mean, min and max over seeds on the iterations every seed reached; `smooth`: running-mean window."""
    length = min(len(it) for it, _ in curves)
    values = np.stack([v[:length] for _, v in curves])  # (seeds, iterations)
    if smooth > 1:
        values = np.stack([_running_mean(v, smooth) for v in values])
    it = curves[0][0][:length]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an iteration where no seed ended an episode: NaN
        return it, np.nanmean(values, 0), np.nanmin(values, 0), np.nanmax(values, 0)


def eval_curve(runs) -> tuple[list[int], list[float]]:
    """(iterations, mean successful skills % over seeds, passes >= 1 obstacle) on the iterations that every
    evaluated run of `runs` has, so that a mean never mixes seeds stopped at different iterations."""
    evals = [e for e in (read_evals(run) for run in runs) if e]
    its = sorted(set.intersection(*(set(e) for e in evals))) if evals else []
    return its, [float(np.mean([e[k]["success_any_obstacle_pct"]["mean"] for e in evals])) for k in its]


def _running_mean(values: np.ndarray, window: int) -> np.ndarray:
    out = np.full_like(values, np.nan)
    for i in range(len(values)):
        chunk = values[max(0, i - window + 1):i + 1]
        chunk = chunk[np.isfinite(chunk)]
        if len(chunk):
            out[i] = chunk.mean()
    return out


def run_plot(run_dirs, out: str | Path = "curves.png", smooth: int | None = None, dpi: int = 100) -> Path:
    """Three panels (obstacles passed, evaluated success, diversity weight) vs iteration, one line per group;
    returns the PNG path.

    `smooth`: running-mean window over iterations (default: about 1 % of the longest run).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    groups = group_runs(run_dirs)
    fig, (ax_obs, ax_eval, ax_w) = plt.subplots(1, 3, figsize=(16, 4.5), dpi=dpi)
    longest = 1
    loaded = {}
    for key, runs in groups.items():
        metrics = [m for m in (read_metrics(r) for r in runs) if m]
        if metrics:
            loaded[key] = metrics
            longest = max(longest, max(len(m) for m in metrics))
    window = smooth if smooth is not None else max(1, longest // 100)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, ((course, label), metrics) in enumerate(loaded.items()):
        color = colors[i % len(colors)]
        name = f"{course}: {label} ({len(metrics)} seed{'s' if len(metrics) > 1 else ''})"
        for ax, key in ((ax_obs, OBSTACLES_KEY), (ax_w, WEIGHT_KEY)):
            it, mean, low, high = seed_band([curve(m, key) for m in metrics], window)
            if not np.isfinite(mean).any():
                continue
            ax.plot(it, mean, color=color, label=name, linewidth=1.5)
            if len(metrics) > 1:
                ax.fill_between(it, low, high, color=color, alpha=0.2, linewidth=0)
                for m in metrics:  # each seed thin over its whole run, past where the shortest seed stopped
                    seed_it, values = curve(m, key)
                    ax.plot(seed_it, _running_mean(values, window), color=color, alpha=0.35, linewidth=0.6)
    for i, ((course, label), runs) in enumerate(groups.items()):
        color = colors[i % len(colors)]
        its, means = eval_curve(runs)
        if its:
            ax_eval.plot(its, means, marker="o", color=color, label=f"{course}: {label}", linewidth=1.5)
        for run in runs:  # each seed's own evaluations, those at iterations the other seeds lack included
            evals = read_evals(run)
            ax_eval.scatter(list(evals), [e["success_any_obstacle_pct"]["mean"] for e in evals.values()],
                            s=12, color=color, alpha=0.4, linewidths=0)
    tables: dict[tuple, list[str]] = {}  # each paper table once: leap and leap_x share one
    for course in sorted({course for course, _ in groups} & set(PAPER_TABLE1)):
        tables.setdefault(tuple(PAPER_TABLE1[course].items()), []).append(course)
    for table, courses in tables.items():
        paper = dict(table)
        ax_eval.errorbar(list(paper), [m for m, _ in paper.values()], yerr=[sd for _, sd in paper.values()],
                         fmt="x", color="black", capsize=3, label=f"{', '.join(courses)}: paper, SDAX-METRA")
    ax_obs.set(xlabel="iteration", ylabel="obstacles passed per episode",
               title="Training curves (mean, min-max; thin: each seed)")
    ax_eval.set(xlabel="iteration", ylabel="successful skills (%)", ylim=(-3, 103),
                title="Evaluations (passes ≥ 1 obstacle; line: mean over seeds, dots: seeds)")
    ax_w.set(xlabel="iteration", ylabel="diversity weight λ", title="Diversity weight λ")
    weights = np.concatenate([curve(m, WEIGHT_KEY)[1] for ms in loaded.values() for m in ms] or [np.zeros(0)])
    positive = weights[np.isfinite(weights) & (weights > 0)]
    if len(positive) and positive.max() > 100 * positive.min():  # fixed weights 0.01 ... 10 side by side
        ax_w.set_yscale("symlog", linthresh=float(positive.min()))
    for ax in (ax_obs, ax_eval, ax_w):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no metrics", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(out)
    return out

