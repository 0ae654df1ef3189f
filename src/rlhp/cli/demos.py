"""``rlhp demos``: the command line of :mod:`rlhp.feedback.demos`."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rlhp.cli.args import add_trust_argument, compute_as_a_run
from rlhp.core.durable import refuse_existing
from rlhp.core.errors import RlhpError
from rlhp.readers.demos import record_demos


def _demos_command(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise RlhpError(f"--episodes must be positive, got {args.episodes}")
    out = refuse_existing(args.out or Path(args.run_dir) / f"demos-{args.episodes}.npz")
    compute_as_a_run()
    demos = record_demos(
        args.run_dir, args.episodes, args.seed, args.trust
    )  # after the check: not wasted
    demos.save(out)
    returns = [ep.true_return for ep in demos.episodes]
    print(
        f"recorded {len(returns)} episodes of {demos.env_id} (true return {np.mean(returns):.1f} "
        f"± {np.std(returns):.1f}) to {out}; use them with rlhp train --demos {out}"
    )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rlhp demos`` to the CLI."""
    p = subparsers.add_parser(
        "demos",
        help="record demonstrations: episodes of a saved run's policy, for --demos",
        description="Play RUN_DIR's policy (newest checkpoint, deterministic) and save the "
        "episodes (observations, actions, true rewards, simulator states) as a --demos file.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run whose policy demonstrates")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=7_000_000, help="seed of the first episode")
    p.add_argument("--out", default=None, help="the file (default RUN_DIR/demos-N.npz)")
    add_trust_argument(p)
    p.set_defaults(func=_demos_command)
