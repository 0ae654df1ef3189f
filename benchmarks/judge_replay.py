"""Replay an example judge (rlhp.examples.teachers) on the pairs a run's teacher labelled.

The judge sees the pairs again in the order they were labelled, so its stages rise as they did
in the run, and for each block of labels this prints what the clips looked like to it: how many
pairs it judged in each of its stages (the first stage first), how often it said "equal", the
mean probability that its noisy answer picked the better clip, and the clips' median view (the backflip judge's turn in the air, height, lean and falls; the
one-leg judge's front-leg and body shares and speed). It is how a shortcut the rule pays for
shows itself before the policy is watched::

    python benchmarks/judge_replay.py runs/flip --judge backflip
    python benchmarks/judge_replay.py runs/one-leg --judge one_leg --block 200
"""

from __future__ import annotations

import argparse

import numpy as np

from rlhp.core.errors import RlhpError
from rlhp.examples.teachers import BackflipJudge, OneLegJudge, view
from rlhp.store import Store

JUDGES = {"backflip": (BackflipJudge, "Hopper-v5"), "one_leg": (OneLegJudge, "HalfCheetah-v5")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir")
    parser.add_argument("--judge", choices=sorted(JUDGES), required=True)
    parser.add_argument("--block", type=int, default=100, help="labels per row (default 100)")
    args = parser.parse_args()
    cls, env_id = JUDGES[args.judge]
    judge = cls(env_id)
    rows = []
    try:
        store = Store(args.run_dir, create=False)
    except RlhpError as exc:
        raise SystemExit(f"judge_replay: {exc}") from None
    with store:
        for label in store.labels():
            if len(label.segment_ids) != 2:
                continue
            left, right = store.get_segments(label.segment_ids)
            a, b = view(left, env_id), view(right, env_id)
            stage, p_left = judge.assess(a, b)
            better = None if p_left is None else max(p_left, 1 - p_left)
            rows.append((left.env_step, stage, better, a, b))
    if not rows:
        raise SystemExit(f"{args.run_dir}: no labelled pairs")
    n_stages = 3 if args.judge == "backflip" else 2
    print("labels     env steps          pairs per stage  equal  p(better)  clips (median)")
    for lo in range(0, len(rows), args.block):
        block = rows[lo : lo + args.block]
        steps = [r[0] for r in block]
        stages = np.bincount([r[1] for r in block], minlength=n_stages).tolist()
        equal = np.mean([r[2] is None for r in block])
        right = np.mean([r[2] for r in block if r[2] is not None] or [float("nan")])
        clips = [c for r in block for c in r[3:]]
        if args.judge == "backflip":
            seen = (
                f"turn {np.median([c.air_turn for c in clips]):.0f}° "
                f"(max {max(c.air_turn for c in clips):.0f}°), "
                f"height {np.median([c.height for c in clips]):.2f} m, "
                f"lean {np.median([c.air_lean for c in clips]):.0f}°, "
                f"fell {np.mean([c.fell for c in clips]):.0%}, "
                f"landed {np.mean([c.landed for c in clips]):.0%}"
            )
        else:
            seen = (
                f"front leg {np.median([c.front_share for c in clips]):.0%}, "
                f"back leg {np.median([c.back_share for c in clips]):.0%}, "
                f"other leg {np.median([c.other_share for c in clips]):.0%}, "
                f"body {np.median([c.body_share for c in clips]):.0%}, "
                f"speed {np.median([c.speed for c in clips]):.2f} m/s"
            )
        print(
            f"{lo:>4}-{lo + len(block):<5} {min(steps):>8}-{max(steps):<8} {str(stages):<16} "
            f"{equal:>5.0%}  {right:>9.2f}  {seen}"
        )


if __name__ == "__main__":
    main()
