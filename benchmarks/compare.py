"""Learned reward vs true reward, side by side: normalised scores.

For each seed, runs ``rlhp train`` twice on the same task, algorithm and step budget: once from
the synthetic teacher's labels and once on the true reward. Prints, and writes as JSON, the
normalised score ``(R_learned − R_random) / (R_true − R_random)`` per seed and overall.

    python benchmarks/compare.py --env HalfCheetah-v5 --steps 1000000 --labels 700 --seeds 0 1 2

Runs go to ``--out`` (default ``runs/compare``); finished runs are reused, so an interrupted
comparison picks up where it stopped.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from common import machine, train


def normalised(learned: float, true: float, random: float) -> float:
    return (learned - random) / (true - random)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--labels", type=int, default=700)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--algo", default="ppo")
    p.add_argument("--out", default="runs/compare")
    p.add_argument("--parallel", type=int, default=1, help="runs at once")
    p.add_argument("--sync", action="store_true", help="learned-reward runs in --sync mode")
    p.add_argument("--extra", nargs=argparse.REMAINDER, default=[], help="more train options")
    a = p.parse_args()

    out = Path(a.out) / a.env
    common = ["--env", a.env, "--steps", str(a.steps), "--algo", a.algo, *a.extra]
    jobs = []
    for seed in a.seeds:
        learned = [*common, "--seed", str(seed), "--labels", str(a.labels)]
        if a.sync:
            learned.append("--sync")
        jobs.append((seed, "learned", learned, out / f"learned-{a.labels}-s{seed}"))
        jobs.append(
            (
                seed,
                "true",
                [*common, "--seed", str(seed), "--reward", "true"],
                out / f"true-s{seed}",
            )
        )
    started = time.time()
    with ThreadPoolExecutor(a.parallel) as pool:
        # Runs side by side share the machine: none keeps a CPU free of its workers.
        env = {"RLHP_PIN_CPUS": "0"} if a.parallel > 1 else None
        results = list(pool.map(lambda j: (j[0], j[1], train(j[2], j[3], env=env)), jobs))
    by_seed: dict[int, dict[str, dict]] = {}
    memory: dict[str, tuple[float | None, float | None]] = {}
    for seed, kind, result in results:
        by_seed.setdefault(seed, {})[kind] = result.summary
        memory[f"{kind}-s{seed}"] = result.rss_tenths()

    rows = []
    for seed, pair in sorted(by_seed.items()):
        le, tr = pair["learned"], pair["true"]
        rows.append(
            {
                "seed": seed,
                "learned_return": le["true_return"],
                "true_reward_return": tr["true_return"],
                "random_return": tr["random_return"],
                "normalised": normalised(le["true_return"], tr["true_return"], tr["random_return"]),
                "learned_steps_per_s": le["env_steps_per_second"],
                "true_steps_per_s": tr["env_steps_per_second"],
                "labels_used": le["labels_used"],
                "reward_val_accuracy": le["reward_val_accuracy"],
                "reward_true_correlation": le["reward_true_correlation"],
            }
        )
    mean = lambda k: sum(r[k] for r in rows) / len(rows)  # noqa: E731
    overall = normalised(mean("learned_return"), mean("true_reward_return"), mean("random_return"))
    report = {
        "command": " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]),
        "env": a.env,
        "steps": a.steps,
        "labels": a.labels,
        "algo": a.algo,
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "wall_seconds": round(time.time() - started, 1),
        "seeds": rows,
        "rss_mb_first_and_last_tenth": memory,
        "normalised_score_of_means": overall,
        "mean_of_normalised_scores": mean("normalised"),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / f"compare-{a.labels}.json").write_text(json.dumps(report, indent=2))
    print(f"{a.env}, {a.steps} steps, {a.labels} labels, {a.algo}")
    print("| seed | learned | true reward | random | normalised | labels | val acc |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['seed']} | {r['learned_return']:.1f} | {r['true_reward_return']:.1f} | "
            f"{r['random_return']:.1f} | {r['normalised']:.2f} | {r['labels_used']} | "
            f"{r['reward_val_accuracy'] or float('nan'):.2f} |"
        )
    print(f"normalised score (of the means over seeds): {overall:.2f}")


if __name__ == "__main__":
    main()
