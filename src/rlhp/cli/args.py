"""Arguments that several commands share, and the parsers of option values."""

from __future__ import annotations

import argparse

# How evaluations choose the policy's actions (``TrainConfig.eval_deterministic``).
EVAL_POLICIES = ("deterministic", "sampled")


def _integer(text: str) -> int:
    """An integer, also written like 1e6; its range is checked with the rest of the config."""
    try:
        return int(float(text)) if "e" in text.lower() else int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _count_or_share(text: str) -> int | float:
    """A number of labels (``350``), or a share of ``--labels`` written as a percentage (``50%``,
    returned as the fraction 0.5); ranges are checked with the rest of the config."""
    if text.endswith("%"):
        try:
            return float(text[:-1]) / 100.0
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected N or P%, got {text!r}") from None
    try:
        return _integer(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected N or P%, got {text!r}") from None


def _widths(text: str) -> tuple[int, ...]:
    """Layer widths written as comma-separated positive integers: ``128,128,128``."""
    try:
        widths = tuple(int(part) for part in text.split(","))
    except ValueError:
        widths = ()
    if not widths or min(widths) < 1:
        raise argparse.ArgumentTypeError(
            f"expected positive widths separated by commas (e.g. 64,64), got {text!r}"
        )
    return widths


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """``RUN_DIR`` and ``--checkpoint STEP``: the arguments of the commands that read a run."""
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run directory")
    p.add_argument(
        "--checkpoint",
        type=int,
        default=None,
        metavar="STEP",
        help="env step of the checkpoint (default: the newest)",
    )


def add_eval_policy_argument(p: argparse.ArgumentParser, default: str) -> None:
    """``--eval-policy deterministic|sampled``: how evaluations choose the policy's actions."""
    p.add_argument(
        "--eval-policy",
        choices=EVAL_POLICIES,
        default=None,
        help=f"the most likely action or one sampled from the policy ({default})",
    )


def eval_deterministic(args: argparse.Namespace) -> bool | None:
    """``--eval-policy`` as ``eval_deterministic``; None where it was not given."""
    return None if args.eval_policy is None else args.eval_policy == "deterministic"
