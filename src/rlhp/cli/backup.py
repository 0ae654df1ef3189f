"""``rlhp backup``: the command line of :mod:`rlhp.store.backup`."""

from __future__ import annotations

import argparse
import time

from rlhp.store.backup import backup_store
from rlhp.store.rundir import DB_NAME, RunDir


def _backup_command(args: argparse.Namespace) -> int:
    out = args.out or str(RunDir(args.run_dir).backups / time.strftime("rlhp-%Y%m%d-%H%M%S.sqlite"))
    info = backup_store(args.run_dir, out)
    print(
        f"backed up {info.labels} labels and {info.segments} segments to {info.path} "
        f"({info.bytes / 2**20:.1f} MiB, {info.seconds:.1f} s); to use it: copy it to "
        f"RUN_DIR/{DB_NAME} of a run directory"
    )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rlhp backup`` to the CLI."""
    p = subparsers.add_parser(
        "backup",
        help="a consistent copy of a run's store, also while the run writes to it",
        description=(
            "Copy RUN_DIR's store (labels, segments, queries, reward-model versions) with "
            "SQLite's online backup: what a plain copy of rlhp.sqlite would miss from its "
            "write-ahead log is included, and the run may go on writing meanwhile."
        ),
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run directory")
    p.add_argument(
        "--out", default=None, help="the copy (default RUN_DIR/backups/rlhp-DATE-TIME.sqlite)"
    )
    p.set_defaults(func=_backup_command)
