"""`sdax report`: a markdown page of evaluated runs, mean ± std over seeds per group, beside the paper's Table 1.

Per run: its eval JSON of the latest evaluated iteration (`eval_*.json`; on a tie the one with the most episodes,
then the newest file), every evaluated iteration for the table over training (the evaluations during training
included), and metrics.jsonl for iterations, env steps and training time (the sum of the iterations' rollout and
update times: start-up, compilation and checkpoint writes are not in it; a run without metrics.jsonl is left out of
the training cost). For each run the report also gives the first evaluated iteration at which its skills reach
`TARGET_PCT` under each success definition, with the training time up to it (issue 5's target: 90 % within 15
minutes on one GPU). Runs are grouped by course, method and diversity-weight setting (`sdax.plot.group_label`); the
Table 1 rows take each seed's latest evaluation, wherever its run stopped, and a second table each seed's evaluation
at the paper's iterations (`at_iteration`). The std over seeds is the population std (numpy's default, as
`evaluate-skills` uses over repeats). Runs without an eval JSON are listed as not evaluated.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import numpy as np

from sdax.files import write_text_atomic
from sdax.plot import PAPER_TABLE1, group_label, read_config, read_evals, read_metrics, run_plot

TARGET_PCT = 90.0
"""Successful skills (%) that count as reaching the target: the paper's 90.6 % at 5k, as issue 5 rounds it."""
SUCCESS_KEYS = {"any": "success_any_obstacle_pct", "all": "success_all_obstacles_pct"}


def _iteration_seconds(metric: dict) -> float:
    return (metric.get("charts/rollout_time_s") or 0.0) + (metric.get("charts/update_time_s") or 0.0)


def first_reached(evals: dict[int, dict], metrics: list[dict], key: str) -> dict | None:
    """The first evaluated iteration whose mean `key` (a success percentage) is at least `TARGET_PCT`, with the
    training time up to it and the run's wall clock there: None when no evaluation reaches it. The seconds are
    None when metrics.jsonl does not hold every iteration up to it (a folder kept without its metrics), so a gap
    is never counted as 0 s; the wall clock is None where the run did not log it (runs before 2026-12-22, and
    their continuations)."""
    for iteration in sorted(evals):
        if evals[iteration][key]["mean"] >= TARGET_PCT:
            upto = [m for m in metrics if int(m["iteration"]) <= iteration]
            complete = [int(m["iteration"]) for m in upto] == list(range(1, iteration + 1))
            wall = upto[-1].get("charts/wall_time_s") if complete and upto else None  # iteration 0: none
            return {"iteration": iteration, "seconds": sum(_iteration_seconds(m) for m in upto) if complete else None,
                    "wall_seconds": wall}
    return None


def run_summary(run_dir: str | Path) -> dict:
    """What the report needs of one run folder (eval is None when it was not evaluated)."""
    run_dir = Path(run_dir)
    config = read_config(run_dir)
    metrics = read_metrics(run_dir)
    evals = read_evals(run_dir)  # the latest evaluated iteration is the Table 1 row
    last = metrics[-1] if metrics else {}
    seconds = sum(_iteration_seconds(m) for m in metrics)
    return {
        "run": run_dir, "course": config.get("course", "?"), "group": group_label(config) if config else "?",
        "seed": config.get("seed"), "is_run": bool(config), "iterations": int(last.get("iteration", 0)),
        "has_metrics": bool(metrics), "env_steps": float(last.get("charts/env_steps") or 0.0), "train_seconds": seconds,
        "eval": evals[max(evals)] if evals else None, "evals": evals,
        "reached": {name: first_reached(evals, metrics, key) for name, key in SUCCESS_KEYS.items()},
    }


TABLE1_SLACK = 100
"""A seed counts for a paper iteration with its evaluation there or, where its run stopped short of it (a time
limit), with its latest evaluation at most this many iterations before it (4918 counts for 5000)."""


def at_iteration(evals: dict[int, dict], iteration: int) -> dict | None:
    """The evaluation at `iteration`, else the latest one in the `TABLE1_SLACK` iterations before it; else None."""
    before = [it for it in evals if iteration - TABLE1_SLACK <= it <= iteration]
    return evals[max(before)] if before else None


def _pm(values, digits: int = 1) -> str:
    values = np.asarray(values, dtype=np.float64)
    return f"{values.mean():.{digits}f} ± {values.std():.{digits}f}"


def _success_cells(ev: list[dict]) -> list[str]:
    """Mean ± std over seeds of the all-obstacles and the any-obstacle success (%) of evaluations `ev`."""
    return [_pm([e["success_all_obstacles_pct"]["mean"] for e in ev]),
            _pm([e["success_any_obstacle_pct"]["mean"] for e in ev])]


def _iterations_cell(ev: list[dict]) -> str:
    """'5000', or '4918–5000' where the evaluations `ev` are at different iterations."""
    its = sorted({int(e["iteration"]) for e in ev})
    return str(its[0]) if len(its) == 1 else f"{its[0]}–{its[-1]}"


DURATION_UNITS = ((120, 1, "s"), (7200, 60, "min"), (float("inf"), 3600, "h"))
"""(below this many seconds, seconds per unit, unit): a duration is told in the first unit it is below."""


def _duration(seconds: float, like: float | None = None) -> str:
    """'42.0 s', '14.2 min' or '2.50 h', in the unit that suits `like` (default: `seconds` itself)."""
    _, per, unit = next(u for u in DURATION_UNITS if (seconds if like is None else like) < u[0])
    return f"{seconds / per:.{2 if unit == 'h' else 1}f} {unit}"


def _durations(values) -> str:
    """Mean ± std of durations, both in the mean's unit."""
    values = np.asarray(values, dtype=np.float64)
    return f"{_duration(values.mean())} ± {_duration(values.std(), like=values.mean())}"


def _steps(values) -> str:
    values = np.asarray(values, dtype=np.float64)
    return f"{values.mean():.3g} ± {values.std():.2g}"


def _unique(values) -> str:
    return ", ".join(dict.fromkeys(str(v) for v in values))


def _spread_cell(spreads: list) -> str:
    """Mean ± std of the skill spreads over the seeds that have one (evaluations before it was measured have none)."""
    known = [x for x in spreads if x is not None]
    if not known:
        return "—"
    return _pm(known, 2) + ("" if len(known) == len(spreads) else f" ({len(known)} of {len(spreads)} seeds)")


def _reached_cell(summary: dict, name: str) -> str:
    """'3000 (14.2 min)' for the first evaluated iteration at the target, or where the evaluations stop."""
    hit = summary["reached"][name]
    if hit is None:
        return f"not by {max(summary['evals'])}"
    seconds = "training time unknown" if hit["seconds"] is None else _duration(hit["seconds"])
    wall = "" if hit.get("wall_seconds") is None else f", {_duration(hit['wall_seconds'])} wall clock"
    return f"{hit['iteration']} ({seconds}{wall})"


def _reached_summary(runs: list[dict], name: str) -> str:
    """'7 of 8 seeds, median 12.6 min, slowest 13.8 min (5 timed)' for one group and success definition."""
    hits = [s["reached"][name] for s in runs if s["reached"][name] is not None]
    cell = f"{len(hits)} of {len(runs)} seeds"
    seconds = [h["seconds"] for h in hits if h["seconds"] is not None]
    if seconds:
        cell += f", median {_duration(float(np.median(seconds)))}, slowest {_duration(max(seconds))}"
        cell += "" if len(seconds) == len(hits) else f" ({len(seconds)} timed)"
    return cell


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


PAPER_GROUP = group_label({"method": "metra", "diversity_weight": {"mode": "learned"}})  # "metra, learned λ"
"""The group whose numbers Table 1 reports (SDAX-METRA with the learned weight); no other row gets them."""


def _paper_cell(course: str, group: str, first: int, last: int | None = None) -> str:
    """Table 1's number for the paper's group at a paper iteration in first..last (naming it for a range)."""
    last = first if last is None else last
    hits = [it for it in PAPER_TABLE1.get(course, {}) if first <= it <= last] if group == PAPER_GROUP else []
    if len(hits) != 1:
        return "—"
    mean, std = PAPER_TABLE1[course][hits[0]]
    return f"{mean:.1f} ± {std:.1f}" + ("" if first == last else f" at {hits[0]}")


def render_markdown(summaries: list[dict], plot_name: str | None = "curves.png") -> str:
    """The report page for run summaries (see `run_summary`)."""
    lines = ["# Results", "",
             f"Generated by `sdax report` on {datetime.now():%Y-%m-%d %H:%M} from {len(summaries)} run folders. "
             "Mean ± std over seeds (population std); each seed's number is its `evaluate-skills` mean over "
             "repeats. *all*: the skill passes every obstacle; *any*: it passes at least one (what the "
             "authors' analysis script counts).", ""]
    evaluated = [s for s in summaries if s["eval"] is not None]
    for course in sorted({s["course"] for s in summaries if s["is_run"]}):
        in_course = [s for s in evaluated if s["course"] == course]
        lines += [f"## {course}", ""]
        if in_course:
            by_group: dict[str, list[dict]] = {}
            for s in in_course:
                by_group.setdefault(s["group"], []).append(s)
            rows = []
            for group, runs in sorted(by_group.items()):
                ev = [s["eval"] for s in runs]  # each seed's latest evaluation, wherever its run stopped
                n = ev[0].get("num_obstacles", "?")
                protocol = _unique(f"{e['skills']}×{e['repeats']}, {e['protocol']['episode_s']:g} s" for e in ev)
                its = sorted({int(e["iteration"]) for e in ev})
                spreads = [e.get("skill_spread", {}).get("final_x", {}).get("mean") for e in ev]  # older: none
                rows.append([group, _iterations_cell(ev), str(len(runs)), *_success_cells(ev),
                             f"{_pm([e['obstacles_passed']['mean'] for e in ev], 2)} / {n}",
                             _paper_cell(course, group, its[0], its[-1]), protocol,
                             _spread_cell(spreads)])
            lines += ["### Ratio of successful skills (%), paper Table 1", "",
                      "Each seed's latest evaluation; the iteration column gives the range where the seeds stopped "
                      "at different iterations. Skill spread: how far apart the skills end (the std over skills of "
                      "their final x, over the seeds whose evaluation has it), near 0 when every skill does the "
                      "same.", ""]
            lines += _table(["group", "iteration", "seeds", "all obstacles (%)", "any obstacle (%)",
                             "obstacles passed", "paper, SDAX-METRA (%)", "skills × repeats, episode",
                             "skill spread (m)"], rows)
            lines.append("")

            rows = []
            for group, runs in sorted(by_group.items()):
                for iteration in PAPER_TABLE1.get(course, {}):
                    ev = [e for s in runs if (e := at_iteration(s["evals"], iteration)) is not None]
                    if not ev:
                        continue
                    rows.append([group, str(iteration), f"{len(ev)} of {len(runs)}", *_success_cells(ev),
                                 _paper_cell(course, group, iteration), _iterations_cell(ev),
                                 _unique(f"{e['skills']}×{e['repeats']}" for e in ev)])
            if rows:
                lines += ["### At the paper's iterations", "",
                          "Table 1's columns: each seed's evaluation at the paper's iteration or, where its run "
                          f"stopped short of it, its latest one in the {TABLE1_SLACK} iterations before; seeds "
                          "whose runs have neither are left out (the seeds column says how many of the group "
                          "count).", ""]
                lines += _table(["group", "iteration", "seeds", "all obstacles (%)", "any obstacle (%)",
                                 "paper, SDAX-METRA (%)", "evaluated at", "skills × repeats"], rows)
                lines.append("")

            rows = []
            for group, runs in sorted(by_group.items()):
                for iteration in sorted({it for s in runs for it in s["evals"]}):
                    ev = [s["evals"][iteration] for s in runs if iteration in s["evals"]]
                    rows.append([group, str(iteration), str(len(ev)), *_success_cells(ev),
                                 _paper_cell(course, group, iteration),
                                 _unique(f"{e['skills']}×{e['repeats']}" for e in ev)])
            lines += ["### Over training: every evaluated iteration", ""]
            lines += _table(["group", "iteration", "seeds", "all obstacles (%)", "any obstacle (%)",
                             "paper, SDAX-METRA (%)", "skills × repeats"], rows)
            lines.append("")

            # a run folder without metrics.jsonl (kept from elsewhere) has no cost to count, not a cost of 0
            costed = {group: [s for s in runs if s["has_metrics"]] for group, runs in sorted(by_group.items())}
            rows = [[group, str(len(runs)), _pm([s["iterations"] for s in runs], 0),
                     _steps([s["env_steps"] for s in runs]), _durations([s["train_seconds"] for s in runs]),
                     _unique(s["seed"] for s in runs)]
                    for group, runs in costed.items() if runs]
            lines += ["### Training cost", ""]
            lines += _table(["group", "seeds", "iterations", "env steps", "training time", "seed values"], rows)
            lines.append("")

            rows = [[group, str(s["seed"]), f"`{s['run'].name}`", str(len(s["evals"])),
                     _reached_cell(s, "any"), _reached_cell(s, "all")]
                    for group, runs in sorted(by_group.items()) for s in runs]
            lines += [f"### Reaching {TARGET_PCT:g} % successful skills", "",
                      f"Each run's first evaluated iteration with at least {TARGET_PCT:g} % successful skills, with "
                      "its training time up to there (rollouts and updates as the run measured them, alone or "
                      "sharing its GPU; start-up, compilation and evaluations not counted) and, where the run "
                      "logged it, its wall clock (start-up, compilation, checkpoints and the evaluations during "
                      "training included). The evaluations come every `eval_every` iterations, so the iteration "
                      "is at most that much late.", ""]
            lines += _table(["group", "seed", "run", "evaluations", f"any obstacle ≥ {TARGET_PCT:g} %",
                             f"all obstacles ≥ {TARGET_PCT:g} %"], rows)
            lines.append("")
            rows = [[group, str(len(runs)), *(_reached_summary(runs, name) for name in SUCCESS_KEYS)]
                    for group, runs in sorted(by_group.items())]
            lines += ["Over the seeds of each group: how many reach it, and the training time they took (median "
                      "and slowest, over the seeds whose time is known).", ""]
            lines += _table(["group", "seeds", f"any obstacle ≥ {TARGET_PCT:g} %",
                             f"all obstacles ≥ {TARGET_PCT:g} %"], rows)
            lines.append("")
        paper = PAPER_TABLE1.get(course)
        if paper:
            lines += ["### Paper, Table 1 (SDAX-METRA, 100 skills × 10 repeats)", ""]
            lines += _table([f"{it // 1000}k iterations" for it in paper],
                            [[f"{m:.1f} ± {sd:.1f}" for m, sd in paper.values()]])
            lines.append("")
    missing = [s for s in summaries if s["eval"] is None]
    if missing:
        lines += ["## Not evaluated", "",
                  "No `eval_*.json` in these folders; run `sdax evaluate-skills RUN` on them.", ""]
        for s in missing:
            what = (f"not evaluated ({s['course']}, {s['group']}, seed {s['seed']}, {s['iterations']} iterations)"
                    if s["is_run"] else "not evaluated: not a run folder (no config.json)")
            lines.append(f"- `{s['run']}`: {what}")
        lines.append("")
    if plot_name:
        lines += ["## Training curves", "", f"![obstacles passed and diversity weight vs iteration]({plot_name})",
                  ""]
    return "\n".join(lines)


def run_report(run_dirs, out: str | Path = "docs/results.md") -> Path:
    """Write the markdown report and, next to it, curves.png (see `sdax.plot.run_plot`); returns the .md path."""
    out = Path(out)
    runs = [Path(r) for r in run_dirs]
    summaries = sorted((run_summary(r) for r in runs), key=lambda s: (s["course"], s["group"], str(s["run"])))
    out.parent.mkdir(parents=True, exist_ok=True)
    plot = run_plot([s["run"] for s in summaries if s["is_run"]], out.parent / "curves.png")
    return write_text_atomic(out, render_markdown(summaries, plot.name))
