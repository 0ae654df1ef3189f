"""Keep a grid's results without its runs (``rlhp archive``).

A finished run directory holds its store, checkpoints, models and logs (tens to hundreds of MB)
next to the few files that ``rlhp report`` reads and ``rlhp sweep`` checks. Copying only those
(a few KB a run) gives a folder that can be committed beside the docs it backs: the report can
be redrawn from it, and copied back under a sweep's ``--out`` it marks those cells done, so a
grid too long for one machine or one session is run in parts on fresh checkouts.
"""

from __future__ import annotations

import argparse
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from rlhp.errors import RlhpError
from rlhp.report import find_runs

# What the report reads (summary, curve, sweep cell) and how the run was configured.
KEPT_FILES = ("summary.json", "evaluations.csv", "cell.json", "config.json")


@dataclass(frozen=True)
class ArchiveResult:
    """What ``archive`` did.

    Attributes:
        copied: run directories whose files were written under the destination.
        unchanged: run directories the destination already held byte for byte.
        unfinished: directories with an ``evaluations.csv`` but no ``summary.json`` (left out).
    """

    copied: list[Path]
    unchanged: list[Path]
    unfinished: list[Path]


def archive(sources: Iterable[str | Path], dest: str | Path) -> ArchiveResult:
    """Copy the kept files of every finished run under ``sources`` to ``dest``.

    Each run lands at ``dest / <its path relative to the source folder it was found under>``
    (a source that is itself a run directory lands as ``dest / <its name>``), so archiving
    ``runs/ablations`` to ``results/ablations`` keeps the ``ENV/CELL`` layout that the sweep
    and the report expect. Files are replaced only where they differ; nothing is deleted.
    """
    dest = Path(dest).resolve()
    found: dict[Path, Path] = {}
    unfinished: set[Path] = set()
    for source in map(Path, sources):
        # The runs the report would read: the same test of "finished" for both.
        runs, left = find_runs([source])
        root = source.resolve()
        for run in (r.path for r in runs):
            if run.is_relative_to(dest):
                continue
            rel = Path(root.name) if run == root else run.relative_to(root)
            found.setdefault(run, dest / rel)
        unfinished.update(p for p in left if not p.is_relative_to(dest))
    if not found:
        names = ", ".join(map(str, sources))
        raise RlhpError(f"no finished runs (summary.json) under {names}")
    copied: list[Path] = []
    unchanged: list[Path] = []
    for run, target in found.items():
        changed = False
        for name in KEPT_FILES:
            src = run / name
            if not src.is_file():
                continue
            out = target / name
            if out.is_file() and out.read_bytes() == src.read_bytes():
                continue
            target.mkdir(parents=True, exist_ok=True)
            tmp = out.with_name(out.name + ".part")
            shutil.copyfile(src, tmp)
            tmp.replace(out)
            changed = True
        (copied if changed else unchanged).append(run)
    return ArchiveResult(copied, unchanged, sorted(unfinished))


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
