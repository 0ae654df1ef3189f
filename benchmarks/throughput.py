"""Pipeline speed: learned-reward runs against the same agent on the true reward, in one go.

Runs, one after the other on the same machine and seed:

1. ``true``  — the agent on the true reward (no reward model, no queries);
2. ``async`` — the full method, three processes (3-member ensemble, disagreement selection and
   reward fitting running beside the policy);
3. ``sync``  — the full method in one process (unless ``--no-sync``);

then, with ``--repeats N``, ``true`` and ``async`` again N − 1 times, alternating, so that a slow
spell of a shared machine falls on both. The ratio is of the mean env steps/s.

Env steps/s is the summary's ``env_steps_per_second``: env steps over the time from the start
to the policy's last step, evaluations left out (for ``async`` the last labels and fit after the
last step are not in it). The ratio of whole wall times is printed beside it.

While each run goes, the resident memory of the run's processes (main and workers) is sampled.
Prints and writes to ``--out/throughput.json``:

* the throughput ratio ``async env steps/s ÷ true env steps/s`` (goal ≥ 0.9 on HalfCheetah-v5);
* the wall-clock time at which ``async`` and ``sync`` first reach ``--target`` true return;
* memory at the first and last tenth of each run (flat means no growth from segments).

    python benchmarks/throughput.py --env HalfCheetah-v5 --steps 200000 --labels 700 --target 1500
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from common import machine, train


def run(kind: str, args: list[str], run_dir: Path) -> dict:
    if run_dir.exists():
        raise SystemExit(f"{run_dir} exists; choose another --out")
    extra = {"true": ["--reward", "true"], "sync": ["--sync"]}.get(kind, [])
    result = train([*args, *extra], run_dir, sample_seconds=1.0)
    with open(run_dir / "evaluations.csv", newline="") as fh:
        curve = [
            (float(r["wall_seconds"]), float(r["true_return_mean"])) for r in csv.DictReader(fh)
        ]
    first, last = result.rss_tenths()
    return {
        "summary": result.summary,
        "curve": curve,
        "rss_first_tenth_mb": first,
        "rss_last_tenth_mb": last,
        "rss_peak_mb": max((m for _, m in result.rss), default=None),
    }


def time_to(curve: list[tuple[float, float]], target: float) -> float | None:
    return next((wall for wall, ret in curve if ret >= target), None)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--labels", type=int, default=700)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--target", type=float, default=1500.0, help="true return to time")
    p.add_argument("--eval-every", type=int, default=10_000)
    p.add_argument("--no-sync", action="store_true", help="skip the --sync run")
    p.add_argument("--repeats", type=int, default=1, help="runs of true and async each")
    p.add_argument("--out", default="runs/throughput")
    a = p.parse_args()

    out = Path(a.out) / a.env
    common = [
        "--env", a.env, "--steps", str(a.steps), "--labels", str(a.labels),
        "--seed", str(a.seed), "--eval-every", str(a.eval_every),
    ]  # fmt: skip
    order = ["true", "async"] + ([] if a.no_sync else ["sync"])
    order += ["true", "async"] * (a.repeats - 1)
    results: dict[str, list[dict]] = {}
    for kind in order:
        i = len(results.get(kind, []))
        run_dir = out / (f"{kind}-s{a.seed}" + (f"-r{i}" if i else ""))
        r = run(kind, common, run_dir)
        results.setdefault(kind, []).append(r)
        s = r["summary"]
        print(
            f"{run_dir.name}: {s['env_steps_per_second']} env steps/s, "
            f"wall {s['wall_seconds']} s, true return {s['true_return']:.1f}",
            flush=True,
        )

    def mean(kind: str, key: str) -> float:
        return sum(r["summary"][key] for r in results[kind]) / len(results[kind])

    true_sps, true_wall = mean("true", "env_steps_per_second"), mean("true", "wall_seconds")
    report = {
        "command": " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "throughput_ratio_async_over_true": mean("async", "env_steps_per_second") / true_sps,
        "wall_ratio_true_over_async": true_wall / mean("async", "wall_seconds"),
        "target_return": a.target,
        "runs": {
            kind: [
                {
                    "env_steps_per_second": r["summary"]["env_steps_per_second"],
                    "wall_seconds": r["summary"]["wall_seconds"],
                    "policy_seconds": r["summary"].get("policy_seconds"),
                    "eval_seconds": r["summary"]["eval_seconds"],
                    "true_return": r["summary"]["true_return"],
                    "seconds_to_target": time_to(r["curve"], a.target),
                    "rss_first_tenth_mb": r["rss_first_tenth_mb"],
                    "rss_last_tenth_mb": r["rss_last_tenth_mb"],
                    "rss_peak_mb": r["rss_peak_mb"],
                }
                for r in rs
            ]
            for kind, rs in results.items()
        },
    }
    if "sync" in results:
        report["throughput_ratio_sync_over_true"] = mean("sync", "env_steps_per_second") / true_sps
    out.mkdir(parents=True, exist_ok=True)
    (out / "throughput.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
