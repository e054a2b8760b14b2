"""Mean training throughput of run folders from their metrics.jsonl, skipping the first iterations (compile,
capture): `python scripts/train_speed.py RUN... [--skip N] [--number]`. One line per run."""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--skip", type=int, default=5, help="leading iterations left out (default 5)")
    parser.add_argument("--number", action="store_true", help="print only the env steps/s, as an integer")
    args = parser.parse_args()
    for run in args.runs:
        rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
        rows = rows[args.skip:]
        if not rows:
            print(f"{run}: fewer than {args.skip + 1} iterations")
            continue

        speed, rollout, update = (statistics.mean(r[k] for r in rows) for k in (
            "charts/steps_per_s", "charts/rollout_time_s", "charts/update_time_s"))
        memory = max(r.get("charts/device_memory_mb", 0.0) for r in rows)
        if args.number:
            print(round(speed))
            continue
        prefix = "charts/time_"  # device time of each phase (s)
        phases = "  ".join(f"{key[len(prefix):-2]} {statistics.mean(r[key] for r in rows):.3f}"
                           for key in rows[0] if key.startswith(prefix))
        print(f"{run}: iterations {rows[0]['iteration']}-{rows[-1]['iteration']}  {speed:,.0f} env steps/s  "
              f"rollout {rollout:.3f} s  update {update:.3f} s  peak device memory {memory:,.0f} MB"
              + (f"  phases (s): {phases}" if phases else ""))


if __name__ == "__main__":
    main()
