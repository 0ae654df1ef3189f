"""``rlhp transfer``: the command line of :mod:`rlhp.store.transfer`."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rlhp.store.transfer import export_labels, import_labels


def _export_command(args: argparse.Namespace) -> int:
    out = args.out or str(Path(args.run_dir) / time.strftime("labels-%Y%m%d-%H%M%S.rlhp.zip"))
    m = export_labels(args.run_dir, out)
    print(f"exported {m['labels']} judgements over {m['segments']} segments to {out}")
    return 0


def _import_command(args: argparse.Namespace) -> int:
    m = import_labels(args.file, args.run_dir)
    print(
        f"seeded {args.run_dir} with {m['labels']} judgements over {m['segments']} segments "
        f"({m['env_id']}); train on top of them with: rlhp train --env {m['env_id']} "
        f"--run-dir {args.run_dir}"
    )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rlhp export`` and ``rlhp import`` to the CLI."""
    p = subparsers.add_parser(
        "export",
        help="every judgement of a run with its clips' data, as one documented file",
        description=(
            "Write RUN_DIR's judgements (who, when, the clips in the order shown, how the "
            "query was chosen) with their segments' observations, actions and simulator "
            "states to one ZIP file (format rlhp-labels, version 1; see rlhp.store.transfer)."
        ),
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run directory")
    p.add_argument("--out", default=None, help="the file (default RUN_DIR/labels-DATE.rlhp.zip)")
    p.set_defaults(func=_export_command)
    p = subparsers.add_parser(
        "import",
        help="seed a new run directory with exported judgements",
        description=(
            "Put an `rlhp export` file's judgements and segments into a new run directory; "
            "`rlhp train --run-dir` that directory then trains on top of them."
        ),
    )
    p.add_argument("file", metavar="FILE", help="an rlhp export (.rlhp.zip)")
    p.add_argument("--run-dir", required=True, help="the new run directory")
    p.set_defaults(func=_import_command)
