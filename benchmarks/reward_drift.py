"""How far each reward version moves r̂, on the transitions an off-policy run's agent learned from.

    python benchmarks/reward_drift.py runs/hopper-pebble/Hopper-v5/labels350-pebble-seg25-s3 \\
        runs/hopper-pebble/Hopper-v5/labels700-pebble-seg25-s3

An agent whose replay buffer is relabelled with every reward version (PEBBLE) must re-learn its
values each time r̂ moves. This scores a sample of the run's final replay buffer (its newest
checkpoint) with every saved reward version (``models/reward-v*.pt``) and prints, per version
after the first: the Pearson correlation of r̂ with the previous version's (its shape), the mean
absolute change of the normalised r̂ per step (shape and offset), and the correlation with the
final version's. Two runs that end apart while their r̂ ranks behaviours alike
(``cross_reward.py``) can be told apart here by how much their rewards moved on the way.
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np

from common import machine, write_result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="learned-reward SAC run directories")
    parser.add_argument("--sample", type=int, default=20_000, help="transitions scored per run")
    parser.add_argument("--seed", type=int, default=0, help="which transitions")
    parser.add_argument("--out", type=Path, default=None, help="write the table as JSON here")
    args = parser.parse_args()
    if args.sample < 2:
        raise SystemExit(f"error: --sample must be at least 2, got {args.sample}")

    import torch

    from rlhp.core.errors import RlhpError
    from rlhp.loop.checkpoints import Checkpoints
    from rlhp.loop.consumers import buffered_steps
    from rlhp.readers.api import find_checkpoint, load_reward_model

    torch.set_num_threads(1)
    result: dict = {"runs": {}, "sample": args.sample, "machine": machine()}
    for run_dir in args.runs:
        try:
            buffer_path = find_checkpoint(run_dir) / Checkpoints.REPLAY
            versions = sorted((run_dir / "models").glob("reward-v*.pt"))
            if len(versions) < 2:
                raise SystemExit(f"error: {run_dir} has fewer than 2 saved reward versions")
            model = load_reward_model(run_dir, versions[0])
        except RlhpError as exc:
            raise SystemExit(f"error: {exc}") from None
        if not buffer_path.exists():
            raise SystemExit(f"error: {run_dir} has no replay buffer (not an off-policy run)")
        with buffer_path.open("rb") as f:
            buffer = pickle.load(f)
        all_obs, all_actions = buffered_steps(buffer)
        stored = len(all_obs)
        idx = np.random.default_rng(args.seed).choice(stored, min(args.sample, stored), False)
        obs, actions = all_obs[idx], all_actions[idx]
        scores = []
        for path in versions:
            model.load(path)
            scores.append(model.predict(obs, actions).astype(np.float64))
        rows = [
            {
                "version": k + 1,
                "corr_previous": float(np.corrcoef(scores[k - 1], scores[k])[0, 1]),
                "mean_abs_change": float(np.mean(np.abs(scores[k] - scores[k - 1]))),
                "corr_final": float(np.corrcoef(scores[k], scores[-1])[0, 1]),
            }
            for k in range(1, len(scores))
        ]
        result["runs"][str(run_dir)] = rows
        corr = [r["corr_previous"] for r in rows]
        change = [r["mean_abs_change"] for r in rows]
        print(
            f"{run_dir}: {len(versions)} versions; r̂ against the previous version: correlation "
            f"{min(corr):.2f}–{max(corr):.2f} (median {np.median(corr):.2f}), mean |Δr̂| "
            f"{np.mean(change):.2f} (largest {max(change):.2f}); version 1 against the final: "
            f"{np.corrcoef(scores[0], scores[-1])[0, 1]:.2f}"
        )
    write_result(args.out, result)


if __name__ == "__main__":
    main()
