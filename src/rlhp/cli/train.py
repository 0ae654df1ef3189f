"""``rlhp train``: a run from its options, every one of them generated from the config's fields."""

from __future__ import annotations

import argparse
import dataclasses

from rlhp.cli.args import (
    add_clip_processes_argument,
    add_config_options,
    add_trust_argument,
    values_given,
)
from rlhp.config import DEFAULT_ENV, DEFAULT_LABELS, DEFAULT_STEPS, TrainConfig
from rlhp.loop.run import train
from rlhp.web.clips import CLIP_PROCESSES

DESCRIPTION = (
    "Train an agent from a teacher's preferences over clips of its own behaviour. "
    f"With no options: {DEFAULT_ENV}, {DEFAULT_STEPS} steps, {DEFAULT_LABELS} synthetic labels. "
    "Tasks with their own scale (Atari, MinAtar) bring their own defaults for the options not "
    "given."
)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train an agent from preferences (or on the true reward)",
        description=DESCRIPTION,
    )
    add_config_options(p)
    # What the command does with the run, not part of the run's config.
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    add_trust_argument(p)
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="labelling server address (--teacher human); default: 127.0.0.1",
    )
    p.add_argument(
        "--port", type=int, default=0, help="labelling server port; default: 0, any free one"
    )
    add_clip_processes_argument(p, CLIP_PROCESSES)
    p.set_defaults(func=_train)


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The run's config from ``rlhp train``'s options (the task's own values for the rest)."""
    given, fit_given = values_given(args)
    cfg = TrainConfig(**given)
    if fit_given:
        cfg.fit = dataclasses.replace(cfg.fit, **fit_given)
    cfg.validate()
    return cfg


def _train(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    summary = train(cfg, resume=args.resume, host=args.host, port=args.port, trust=args.trust,
                    clip_processes=args.clip_processes)  # fmt: skip
    print(
        f"done: {summary['env']} {summary['reward']} reward, {summary['env_steps']} steps, "
        f"{summary['labels_used']} labels, true return {summary['true_return']:.1f} "
        f"(random {summary['random_return']:.1f}); summary in {cfg.run_dir}/summary.json"
    )
    return 0
