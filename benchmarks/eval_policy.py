"""Finished runs' final policies evaluated both ways: the most likely action and sampled.

    python benchmarks/eval_policy.py runs/minatar/MinAtar/Breakout-v1/true-s0 ... --episodes 30

Each run's newest checkpoint plays ``--episodes`` games on the true reward (episode ``k`` from
seed ``--seed + k``, the same seeds for every run and both policies; sampled draws seeded by
the same seed, :func:`rlhp.core.rng.seeded_draws`). Prints a table, and writes it as JSON
with ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from common import machine, write_result
from rlhp.readers.inspection import evaluate_run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="finished run directories")
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--seed", type=int, default=777_000)
    p.add_argument("--out", type=Path, default=None, help="write the table as JSON here")
    a = p.parse_args()
    rows = []
    print("| run | env steps | deterministic | sampled |")
    print("|---|---:|---:|---:|")
    for run in a.runs:
        both = {
            name: evaluate_run(run, episodes=a.episodes, seed=a.seed, deterministic=det)
            for name, det in (("deterministic", True), ("sampled", False))
        }
        row = {
            "run": str(run),
            "env_steps": both["sampled"]["env_steps"],
            **{name: r["true_return"] for name, r in both.items()},
            **{f"{name}_std": r["true_return_std"] for name, r in both.items()},
        }
        rows.append(row)
        print(
            f"| {run} | {row['env_steps']:,} | {row['deterministic']:.2f} | {row['sampled']:.2f} |",
            flush=True,
        )
    report = {
        "command": f"python benchmarks/eval_policy.py {' '.join(map(str, a.runs))} "
        f"--episodes {a.episodes} --seed {a.seed}",
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "rows": rows,
    }
    write_result(a.out, report)


if __name__ == "__main__":
    main()
