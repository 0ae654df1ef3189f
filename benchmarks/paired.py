"""Two settings of the same task compared seed by seed: the paired change in final true return.

    H=benchmarks/results/hopper-pebble/Hopper-v5
    python benchmarks/paired.py --a $H/labels350-pebble-seg25-s* --b $H/labels700-pebble-seg25-s*

Each run directory's ``summary.json`` gives its seed and final true return. Runs are paired by
seed; a seed that only one side has is left out and named. Prints each seed's two returns and
their difference (b − a), then the mean and standard deviation of the differences, how many seeds
went up, a two-sided paired t-test and a Wilcoxon signed-rank test. With few seeds the two tests
say how easily chance alone gives such a change, not how large the change is.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
from scipy import stats

from common import machine, write_result


def final_returns(runs: list[Path]) -> dict[int, float]:
    """Seed → final true return of each finished run; exits with a one-line error on a bad one."""
    found: dict[int, float] = {}
    for run in runs:
        path = run / "summary.json"
        try:
            summary = json.loads(path.read_text())
        except FileNotFoundError:
            sys.exit(f"error: {run} has no summary.json (not a finished run)")
        except json.JSONDecodeError as exc:
            sys.exit(f"error: {path} is not JSON ({exc})")
        seed, score = summary.get("seed"), summary.get("true_return")
        if not isinstance(seed, int) or not isinstance(score, (int, float)):
            sys.exit(f"error: {path} has no seed or no true_return")
        if seed in found:
            sys.exit(f"error: seed {seed} appears twice on one side (again in {run})")
        found[seed] = float(score)
    return found


def side_name(runs: list[Path]) -> str:
    """The run directories' shared name without the seed, e.g. ``labels350-pebble-seg25``."""
    names = {re.sub(r"-s\d+$", "", run.name) for run in runs}
    return names.pop() if len(names) == 1 else " / ".join(sorted(names))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--a", nargs="+", type=Path, required=True, help="run directories, side a")
    parser.add_argument("--b", nargs="+", type=Path, required=True, help="run directories, side b")
    parser.add_argument("--out", type=Path, default=None, help="write the result as JSON here")
    args = parser.parse_args()

    a, b = final_returns(args.a), final_returns(args.b)
    seeds = sorted(set(a) & set(b))
    alone = sorted(set(a) ^ set(b))
    if len(seeds) < 2:
        sys.exit(f"error: {len(seeds)} seed(s) on both sides; a paired comparison needs 2 or more")
    name_a, name_b = side_name(args.a), side_name(args.b)
    diff = np.array([b[s] - a[s] for s in seeds])

    print(f"a: {name_a}\nb: {name_b}")
    print(f"{'seed':>4} {'a':>10} {'b':>10} {'b - a':>10}")
    for s, d in zip(seeds, diff, strict=True):
        print(f"{s:>4} {a[s]:>10,.1f} {b[s]:>10,.1f} {d:>+10,.1f}")
    t_p = float(stats.ttest_rel([b[s] for s in seeds], [a[s] for s in seeds]).pvalue)
    # All differences zero leaves the signed-rank test undefined.
    w_p = float(stats.wilcoxon(diff).pvalue) if np.any(diff != 0) else math.nan
    up = int((diff > 0).sum())
    print(
        f"{len(seeds)} seeds: b - a = {diff.mean():+,.1f} ± {diff.std(ddof=1):,.1f} (mean ± std), "
        f"{up} of {len(seeds)} up; paired t p = {t_p:.2f}, Wilcoxon p = {w_p:.2f}"
    )
    if alone:
        print(f"left out (on one side only): seeds {', '.join(map(str, alone))}")
    write_result(
        args.out,
        {
            "a": {"name": name_a, "returns": {str(s): a[s] for s in seeds}},
            "b": {"name": name_b, "returns": {str(s): b[s] for s in seeds}},
            "seeds": seeds,
            "left_out": alone,
            "mean_change": float(diff.mean()),
            "std_change": float(diff.std(ddof=1)),
            "seeds_up": up,
            "paired_t_p": t_p,
            "wilcoxon_p": w_p,
            "machine": machine(),
        },
    )


if __name__ == "__main__":
    main()
