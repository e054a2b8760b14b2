"""Run logging: TensorBoard scalars, metrics.jsonl (one flushed JSON object per iteration), a status line.

Keys are namespaced: charts/ (speed, progress), losses/, reward/, skills/, diversity/.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from rich.console import Console


def _format_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--"
    seconds = int(seconds)
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"


class RunLogger:
    """Writes every iteration's metrics to TensorBoard and metrics.jsonl; prints one status line."""

    def __init__(self, run_dir: str | Path, total_iterations: int, tensorboard: bool = True,
                 console: Console | None = None):
        self.run_dir = Path(run_dir)
        self.total_iterations = total_iterations
        self.console = console or Console()
        self.jsonl = open(self.run_dir / "metrics.jsonl", "a", encoding="utf-8")  # noqa: SIM115
        self.writer = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter  # slow import, only when used
            except ImportError:  # tensorboard not installed: metrics.jsonl still has everything
                self.console.print("tensorboard is not installed; writing metrics.jsonl only")
            else:
                self.writer = SummaryWriter(log_dir=str(self.run_dir))

    def log(self, iteration: int, metrics: dict[str, float], print_status: bool = True) -> None:
        """Record `metrics` of the iteration that just completed (`iteration` counted from 1)."""
        record = {"iteration": iteration}
        for key, value in metrics.items():
            value = float(value)
            record[key] = value if math.isfinite(value) else None
            if self.writer is not None and math.isfinite(value):
                self.writer.add_scalar(key, value, iteration)
        self.jsonl.write(json.dumps(record) + "\n")
        self.jsonl.flush()
        if print_status:
            self.console.print(self.status_line(iteration, metrics), highlight=False, soft_wrap=True)

    def status_line(self, iteration: int, m: dict[str, float]) -> str:
        """One line: iteration, steps/s, obstacles, task and diversity returns, weight, ETA, timings."""

        def show(key: str, fmt: str) -> str:
            value = m.get(key)
            return "--" if value is None or not math.isfinite(value) else format(value, fmt)

        iteration_time = m.get("charts/rollout_time_s", 0.0) + m.get("charts/update_time_s", 0.0)
        eta = (self.total_iterations - iteration) * iteration_time
        width = len(str(self.total_iterations))
        return (
            f"[bold]it {iteration:>{width}}/{self.total_iterations}[/bold]"
            f"  {show('charts/steps_per_s', ',.0f')} steps/s"
            f"  obstacles {show('charts/obstacles_passed', '.2f')}"
            f"  task {show('reward/task_return', '.2f')}"
            f"  div {show('reward/diversity_return', '.3f')}"
            f"  diversity_weight {show('diversity/weight', '.3f')}"
            f"  ETA {_format_duration(eta)}"
            f"  [dim]rollout {show('charts/rollout_time_s', '.2f')}s"
            f" update {show('charts/update_time_s', '.2f')}s[/dim]"
        )

    def close(self) -> None:
        self.jsonl.close()
        if self.writer is not None:
            self.writer.close()
