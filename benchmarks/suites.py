"""The env suites' measurements: learned ÷ true reward at the same steps, success rates, and the
speed of a DeepMind Control task.

Scoring a sweep's finished runs (``rlhp sweep benchmarks/specs/suites.yaml`` or
``metaworld.yaml``): each run's final checkpoint is evaluated again on ``--episodes`` fresh
episodes with ``rlhp evaluate``'s code (the env's own success test where it has one: Meta-World's
``success``, Fetch's ``is_success``), and each learned-reward run is set against the true-reward
runs of the same env and steps, as ``(learned − random) / (true − random)`` (returns of Fetch
are negative, so the plain ratio would read upside down):

    python benchmarks/suites.py score runs/suites --out benchmarks/results/suites/suites.json

DeepMind Control through Shimmy, a short run to show it trains, and its env steps/s:

    python benchmarks/suites.py dmc --env dm_control/walker-walk-v0 --steps 5000 \\
        --out benchmarks/results/suites/dmc.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from common import machine, train, write_result
from rlhp.readers.inspection import evaluate_run


def _runs(root: Path) -> list[Path]:
    return sorted(p.parent for p in root.rglob("summary.json") if (p.parent / "cell.json").exists())


def score(root: Path, episodes: int) -> dict[str, Any]:
    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for run in _runs(root):
        cell = json.loads((run / "cell.json").read_text())
        summary = json.loads((run / "summary.json").read_text())
        result = evaluate_run(run, episodes=episodes, seed=10_000_000)
        row = {
            "run": str(run),
            "variant": cell["variant"],
            "seed": summary["seed"],
            "reward": summary["reward"],
            "labels": summary["labels_used"],
            "env_steps": summary["env_steps"],
            "wall_seconds": summary["wall_seconds"],
            "random_return": summary["random_return"],
            "true_return": result["true_return"],
            "success_rate": result.get("success_rate"),
            "reward_val_accuracy": summary.get("reward_val_accuracy"),
        }
        rows[cell["env_id"]].append(row)
        print(f"{cell['env_id']:>32} {row['variant']:>14} s{row['seed']}: return "
              f"{row['true_return']:9.3f}  success {row['success_rate']}", flush=True)  # fmt: skip
    out: dict[str, Any] = {}
    for env, runs in rows.items():
        true = [r for r in runs if r["reward"] == "true"]
        learned = [r for r in runs if r["reward"] == "learned"]
        random = float(np.mean([r["random_return"] for r in runs]))
        base = float(np.mean([r["true_return"] for r in true])) if true else None
        for r in learned:
            if base is not None and base != random:
                r["normalised"] = (r["true_return"] - random) / (base - random)
        by_variant: dict[str, Any] = {}
        for name in sorted({r["variant"] for r in runs}):
            mine = [r for r in runs if r["variant"] == name]
            entry = {
                "seeds": len(mine),
                "true_return": [round(r["true_return"], 4) for r in mine],
                "success_rate": [r["success_rate"] for r in mine],
            }
            if "normalised" in mine[0]:
                entry["normalised"] = [round(r["normalised"], 3) for r in mine]
            by_variant[name] = entry
        out[env] = {"random_return": random, "true_mean": base, "variants": by_variant,
                    "runs": runs}  # fmt: skip
    return out


def dmc(env_id: str, steps: int, run_dir: Path, algo: str) -> dict[str, Any]:
    import gymnasium as gym

    from rlhp.envs.presets import get_preset

    env = get_preset(env_id).make_env()
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(2000):
        env.step(env.action_space.sample())
    env_only = 2000 / (time.perf_counter() - start)
    assert isinstance(env.observation_space, gym.spaces.Dict)
    args = ["--env", env_id, "--steps", str(steps), "--labels", str(max(20, steps // 100)),
            "--algo", algo, "--sync", "--eval-every", str(steps // 2)]  # fmt: skip
    result = train(args, run_dir)
    s = result.summary
    return {
        "env": env_id,
        "observation_space": str(env.observation_space),
        "algo": algo,
        "env_steps_per_second_env_alone": round(env_only, 1),
        "env_steps": s["env_steps"],
        "labels_used": s["labels_used"],
        "run_env_steps_per_second": s["env_steps_per_second"],
        "true_return": s["true_return"],
        "random_return": s["random_return"],
        "wall_seconds": s["wall_seconds"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("score", help="score a sweep's finished runs")
    p.add_argument("root", type=Path)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--out", type=Path)
    d = sub.add_parser("dmc", help="a short DeepMind Control run and its speed")
    d.add_argument("--env", default="dm_control/walker-walk-v0")
    d.add_argument("--steps", type=int, default=5000)
    d.add_argument("--algo", default="sac")
    d.add_argument("--run-dir", type=Path, default=Path("runs/dmc"))
    d.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.what == "score":
        result = {
            "machine": machine(),
            "command": " ".join(sys.argv),
            **score(args.root, args.episodes),
        }
    else:
        result = {"machine": machine(), "command": " ".join(sys.argv),
                  **dmc(args.env, args.steps, args.run_dir, args.algo)}  # fmt: skip
        print(json.dumps({k: v for k, v in result.items() if k != "machine"}, indent=1))
    write_result(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
