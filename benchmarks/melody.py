"""The melody task: how close a policy taught by taste judgements comes to RL on the taste score.

For each seed, two runs of ``rlhp train --env rlhp/Melody-v0`` with the preset's budgets: one on
the learned reward (the judgements of ``--teacher``, by default the taste oracle) and one on the
true reward (the taste rules' score itself). The learned policy's final true return is
normalised between the random policy's (0) and the true-reward run's (1) on the same evaluation
episodes. The reward model's accuracy on held-out answers (the validation third of each fit) is
read from the store for every published version, against the labels it was fitted on.

    python benchmarks/melody.py --seeds 0 1 2 --out benchmarks/results/melody

Two runs go side by side (the machine's two cores).
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from common import machine, write_result


def run(run_dir: Path, seed: int, reward: str, teacher: str, extra: list[str]) -> dict:
    summary = run_dir / "summary.json"
    if not summary.exists():
        argv = [sys.executable, "-m", "rlhp.cli", "train", "--env", "rlhp/Melody-v0",
                "--seed", str(seed), "--reward", reward, "--teacher", teacher,
                "--run-dir", str(run_dir), "--no-progress", *extra]  # fmt: skip
        if run_dir.exists():
            argv.append("--resume")
        done = subprocess.run(argv, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"{run_dir}: {done.stderr[-2000:]}")
    return json.loads(summary.read_text())


def accuracy_by_labels(run_dir: Path) -> list[tuple[int, float]]:
    conn = sqlite3.connect(f"file:{run_dir / 'rlhp.sqlite'}?mode=ro", uri=True)
    try:
        rows = conn.execute("SELECT n_labels, metrics FROM models ORDER BY version").fetchall()
    finally:
        conn.close()
    out = []
    for n, metrics in rows:
        acc = json.loads(metrics).get("val_accuracy")
        if acc is not None:
            out.append((int(n), round(float(acc), 3)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--teacher", default="oracle")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/melody"))
    ap.add_argument("extra", nargs="*", help="more rlhp train options (after --)")
    args = ap.parse_args()
    runs = args.out / "runs"
    jobs = []
    for seed in args.seeds:
        jobs.append((runs / f"learned-{args.teacher}-s{seed}", seed, "learned", args.teacher))
        jobs.append((runs / f"true-s{seed}", seed, "true", "oracle"))
    started = time.time()
    with ThreadPoolExecutor(2) as pool:
        summaries = list(pool.map(lambda j: run(*j, args.extra), jobs))
    rows = []
    for seed in args.seeds:
        learned = summaries[jobs.index(next(j for j in jobs if j[1] == seed and j[2] == "learned"))]
        true = summaries[jobs.index(next(j for j in jobs if j[1] == seed and j[2] == "true"))]
        lo, hi = learned["random_return"], true["true_return"]
        rows.append({
            "seed": seed,
            "learned_return": round(learned["true_return"], 2),
            "true_reward_return": round(hi, 2),
            "random_return": round(lo, 2),
            "normalised": round((learned["true_return"] - lo) / (hi - lo), 3),
            "labels": learned["labels_used"],
            "env_steps": learned["env_steps"],
            "learned_minutes": round(learned["wall_seconds"] / 60, 1),
            "reward_val_accuracy_by_labels": accuracy_by_labels(
                runs / f"learned-{args.teacher}-s{seed}"
            ),
        })  # fmt: skip
        print(rows[-1], flush=True)
    result = {
        "benchmark": "melody",
        "command": "python " + " ".join(sys.argv),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "teacher": args.teacher,
        "seeds": rows,
        "min_normalised": min(r["normalised"] for r in rows),
        "wall_minutes": round((time.time() - started) / 60, 1),
    }
    write_result(args.out / f"melody-{args.teacher}.json", result)


if __name__ == "__main__":
    main()
