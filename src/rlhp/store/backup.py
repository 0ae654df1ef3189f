"""Consistent copies of a live store (``rlhp backup``, and a run's own at each checkpoint).

Copying ``rlhp.sqlite`` by hand misses what is still in its write-ahead log (``-wal``): the most
recent labels. SQLite's online backup copies the database as one transaction sees it, WAL
included, while the run goes on writing; the copy is a single self-contained file (no ``-wal``),
checked with ``PRAGMA integrity_check`` before it is called done.
"""

from __future__ import annotations

import os
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from rlhp.core.durable import fsync_dir, refuse_existing
from rlhp.core.errors import RlhpError
from rlhp.store.rundir import DB_NAME, RunDir

# A run keeps this many of its own backups (the newest ones).
KEEP = 2
# Pages copied per step of the online backup: all of them, in one step. A backup copied in
# smaller steps starts again whenever another connection writes between two of them, and a run's
# workers write every few seconds: on a large store it might never finish. In one step it reads
# one snapshot (the store is in WAL mode, so the writers go on meanwhile), and a signal's
# handler (SIGTERM's checkpoint) runs as soon as the step returns.
PAGES_PER_STEP = -1


@dataclass(frozen=True)
class BackupInfo:
    path: Path
    labels: int
    segments: int
    bytes: int
    seconds: float


def source_and_target(run_dir: str | Path, out: str | Path) -> tuple[Path, Path]:
    """A run directory's store and a new file to copy it to; :class:`RlhpError` if there is
    no store or the file exists."""
    db = Path(run_dir) / DB_NAME
    if not db.is_file():
        raise RlhpError(f"{run_dir} is not an rlhp run directory (no {DB_NAME})")
    return db, refuse_existing(out)


def backup_store(run_dir: str | Path, out: str | Path) -> BackupInfo:
    """Copy ``run_dir``'s store to ``out`` (a new file) while others may write to it.

    Raises:
        RlhpError: no store there, ``out`` exists, or the copy fails its integrity check.
    """
    src_path, out = source_and_target(run_dir, out)
    out.parent.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    tmp = out.with_name(out.name + ".partial")
    tmp.unlink(missing_ok=True)
    src = sqlite3.connect(f"file:{src_path}?mode=ro", uri=True, timeout=60.0)
    dst = sqlite3.connect(tmp)
    try:
        src.backup(dst, pages=PAGES_PER_STEP)
        # One file: the copy needs no -wal beside it.
        dst.execute("PRAGMA journal_mode=DELETE")
        check = dst.execute("PRAGMA integrity_check").fetchone()[0]
        if check != "ok":
            raise RlhpError(f"the copy of {src_path} failed its integrity check: {check}")
        labels = dst.execute("SELECT COUNT(*) FROM labels").fetchone()[0]
        segments = dst.execute("SELECT COUNT(*) FROM segments").fetchone()[0]
    except sqlite3.Error as exc:
        tmp.unlink(missing_ok=True)
        raise RlhpError(f"backup of {src_path} failed: {exc}") from exc
    finally:
        dst.close()
        src.close()
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, out)
    fsync_dir(out.parent)
    return BackupInfo(out, labels, segments, out.stat().st_size, time.perf_counter() - started)


def scheduled_backup(run_dir: str | Path, env_steps: int, keep: int = KEEP) -> BackupInfo:
    """A run's own backup, ``RUN_DIR/backups/rlhp-step-N.sqlite``; only the newest ``keep``
    stay."""
    folder = RunDir(run_dir).backups
    out = folder / f"rlhp-step-{env_steps:010d}.sqlite"
    if out.exists():
        out.unlink()
    info = backup_store(run_dir, out)
    for old in sorted(folder.glob("rlhp-step-*.sqlite"))[:-keep]:
        old.unlink(missing_ok=True)
    return info
