"""``rlhp report``: the command line of :mod:`rlhp.experiments.report`."""

from __future__ import annotations

import argparse
from pathlib import Path

from rlhp.core.errors import RlhpError
from rlhp.experiments.report import BOOTSTRAP_REPS, GOAL, make_report


def parse_rename(text: str) -> tuple[str, str]:
    """``OLD=NEW`` from the command line, as ``(OLD, NEW)``."""
    old, sep, new = text.partition("=")
    if not sep or not old.strip() or not new.strip():
        raise argparse.ArgumentTypeError(f"expected OLD=NEW (two variant names), got {text!r}")
    return old.strip(), new.strip()


def _report_command(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else Path(args.dirs[0]) / "report"
    if args.bootstrap_reps < 100:
        raise RlhpError(f"--bootstrap-reps must be at least 100, got {args.bootstrap_reps}")
    if not 0 < args.goal <= 2:
        raise RlhpError(f"--goal is a normalised score in (0, 2], got {args.goal}")
    result = make_report(
        args.dirs,
        out,
        title=args.title or "",
        reps=args.bootstrap_reps,
        goal=args.goal,
        renames=dict(args.rename),
        versus=args.versus,
    )
    print(result.table_md.read_text(), end="")
    print(
        f"{result.n_runs} runs; wrote {', '.join(str(p) for p in result.figures)}, "
        f"{result.table_csv}, {result.table_md}"
    )
    if result.mixed_machines:
        print("note: the runs ran on more than one machine or software stack (see Machines)")
    if result.unfinished:
        print(f"left out {len(result.unfinished)} unfinished run(s) (no summary.json)")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rlhp report`` to the CLI."""
    p = subparsers.add_parser(
        "report",
        help="learning curves and a normalised-score table from run directories",
        description=(
            "Find finished runs (summary.json, evaluations.csv) under DIR... and write "
            "learning_curves.png/.svg (true return vs env steps, mean ± std over seeds, one "
            "panel per task), scores.md/.csv (normalised score against the true-reward "
            "baseline as mean ± std and as IQM with a stratified-bootstrap 95% interval, per "
            "task and over all tasks; labels used, wall time, steps/s) and "
            "scores_vs_labels.png/.svg, with the labels each variant needs to reach --goal "
            "where it ran at several label budgets."
        ),
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="run directories or folders of them")
    p.add_argument("--out", default=None, help="output directory (default: FIRST_DIR/report)")
    p.add_argument("--title", default=None, help="figure title")
    p.add_argument(
        "--bootstrap-reps",
        type=int,
        default=BOOTSTRAP_REPS,
        help=f"resamples for the 95%% intervals (default {BOOTSTRAP_REPS:,})",
    )
    p.add_argument(
        "--goal",
        type=float,
        default=GOAL,
        help=f"normalised score for the labels-to-goal table (default {GOAL:g})",
    )
    p.add_argument(
        "--rename",
        type=parse_rename,
        action="append",
        default=[],
        metavar="OLD=NEW",
        help="report variant OLD as NEW, e.g. to join two variants' budgets into one curve "
        "(repeatable)",
    )
    p.add_argument(
        "--versus",
        default=None,
        metavar="VARIANT",
        help="the probability that a run of VARIANT (e.g. full) scores above a run of each "
        "other learned-reward line of its task, with a 95%% interval",
    )
    p.set_defaults(func=_report_command)
