"""Keep a grid's results without its runs (``rlhp archive``).

A finished run directory holds its store, checkpoints, models and logs (tens to hundreds of MB)
next to the few files that ``rlhp report`` reads and ``rlhp sweep`` checks. Copying only those
(a few KB a run) gives a folder that can be committed beside the docs it backs: the report can
be redrawn from it, and copied back under a sweep's ``--out`` it marks those cells done, so a
grid too long for one machine or one session is run in parts on fresh checkouts.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from rlhp.core.errors import RlhpError
from rlhp.experiments.report import find_runs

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
