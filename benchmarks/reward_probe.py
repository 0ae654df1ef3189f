"""What a run's reward model learned: r̂ against the parts of the true reward, per step and per
segment, on the run's most recent segments.

A reward model is fitted to preferences between segments, so only its sums over segments are
held to anything; its held-out accuracy says how well it orders them. This probe splits the
reward the synthetic teacher judged into its positive part (a game's score) and its negative
part (the end penalty of a lost game, on Atari and MinAtar) and asks which of them r̂'s segment
sums follow, and whether r̂ puts its credit on the step that earned it.

    python benchmarks/reward_probe.py runs/minatar/SpaceInvaders-s0 [more run dirs]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def probe(run_dir: str, n_segments: int) -> dict:
    import rlhp
    from rlhp.store import Store

    run = rlhp.load(run_dir)
    if run.reward_model is None:
        raise SystemExit(f"{run_dir} trained on the true reward: nothing to probe")
    with Store(run_dir, create=False) as store:
        segments = store.recent_segments(n_segments)
    length = len(segments[0].true_rewards)
    obs = np.concatenate([s.obs for s in segments])
    actions = np.concatenate([s.actions for s in segments])
    r = np.concatenate([s.true_rewards for s in segments]).astype(np.float64)
    r_hat = run.reward_model.predict(obs, actions).astype(np.float64)

    def corr(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else float("nan")

    positive, negative = np.clip(r, 0, None), np.clip(r, None, 0)
    sums = r_hat.reshape(-1, length).sum(1)
    z = (r_hat - r_hat.mean()) / (r_hat.std() or 1.0)
    return {
        "run": run_dir,
        "segments": len(segments),
        "per_step": corr(r_hat, r),
        "per_segment": corr(sums, r.reshape(-1, length).sum(1)),
        "per_segment_positive": corr(sums, positive.reshape(-1, length).sum(1)),
        "per_segment_negative": corr(sums, negative.reshape(-1, length).sum(1)),
        # r̂ in standard deviations from its mean on the steps that scored and those penalised.
        "z_scoring_steps": float(z[positive > 0].mean()) if (positive > 0).any() else None,
        "z_penalised_steps": float(z[negative < 0].mean()) if (negative < 0).any() else None,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="run directories (learned reward)")
    p.add_argument("--segments", type=int, default=600, help="most recent segments to use")
    a = p.parse_args(argv)
    rows = [probe(r, a.segments) for r in a.runs]
    print(
        "| run | per step | per segment | segment vs score | segment vs penalty | z scoring | z penalised |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for row in rows:
        cells = [
            row[k]
            for k in (
                "per_step",
                "per_segment",
                "per_segment_positive",
                "per_segment_negative",
                "z_scoring_steps",
                "z_penalised_steps",
            )
        ]
        text = " | ".join("—" if c is None or c != c else f"{c:.2f}" for c in cells)
        print(f"| {row['run']} | {text} |")
    json.dump(rows, sys.stderr)
    sys.stderr.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
