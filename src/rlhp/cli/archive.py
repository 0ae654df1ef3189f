"""``rlhp archive``: the command line of :mod:`rlhp.experiments.archive`."""

from __future__ import annotations

import argparse

from rlhp.experiments.archive import archive


def _archive_command(args: argparse.Namespace) -> int:
    result = archive(args.dirs, args.to)
    print(
        f"{len(result.copied)} run(s) written to {args.to}, "
        f"{len(result.unchanged)} already there unchanged"
    )
    if result.unfinished:
        print(f"left out {len(result.unfinished)} unfinished run(s) (no summary.json)")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rlhp archive`` to the CLI."""
    p = subparsers.add_parser(
        "archive",
        help="copy finished runs' results (not their stores) to a folder that can be committed",
        description=(
            "Copy summary.json, evaluations.csv, cell.json and config.json of every finished "
            "run under DIR... to --to, keeping the layout under DIR. `rlhp report` reads the "
            "copy as it reads the runs; copied back under a sweep's --out, it marks those "
            "cells done, so a grid can be carried to another machine or session."
        ),
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="run directories or folders of them")
    p.add_argument("--to", required=True, metavar="DEST", help="folder to copy the results to")
    p.set_defaults(func=_archive_command)
