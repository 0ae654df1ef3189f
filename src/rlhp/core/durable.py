"""Writes that survive a power loss: fsync the file, rename it into place, fsync the directory.

A rename is atomic but not durable until the directory holding it is fsynced: after a power loss
the file system may show the old name, the new one, or neither, unless the directory entry itself
reached the disk (POSIX ``rename(2)``, ``fsync(2)``; what ext4 and XFS document).
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from rlhp.core.errors import RlhpError

# The errors of a full, read-only or failing disk: reported as one line, not a traceback.
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS})


def refuse_existing(path: str | Path) -> Path:
    """``path`` as a Path, or :class:`RlhpError` if something is there already (the commands
    that write a file the user names never overwrite one)."""
    path = Path(path)
    if path.exists():
        raise RlhpError(f"{path} exists; choose another --out")
    return path


def fsync_dir(path: str | Path) -> None:
    """Make the entries of directory ``path`` (a rename, a new file) durable."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_file(path: str | Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def fsync_tree(root: str | Path) -> None:
    """fsync every file and directory under ``root``, then ``root`` itself."""
    for dirpath, _, files in os.walk(root, topdown=False):
        for name in files:
            fsync_file(Path(dirpath) / name)
        fsync_dir(dirpath)


def atomic_write_bytes(path: str | Path, data: bytes, mode: int = 0o644) -> None:
    """Replace ``path`` with ``data``: a reader sees the old file or the new one, never half.

    ``mode``: the new file's permissions (``0o600`` for a secret: no moment where others can
    read it, since the file is private from its creation).
    """
    path = Path(path)
    # A temporary name of its own (two writers at once must not share one), removed on failure.
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def atomic_write_text(path: str | Path, text: str, mode: int = 0o644) -> None:
    atomic_write_bytes(path, text.encode(), mode)


def disk_error_message(exc: OSError, run_dir: str | Path) -> str:
    """One line for a disk error: what failed, and that the run resumes once it is fixed."""
    what = {
        errno.ENOSPC: "the disk is full",
        errno.EDQUOT: "the disk quota is exceeded",
        errno.EROFS: "the file system is read-only",
    }.get(exc.errno or 0, "the disk failed (I/O error)")
    where = f" writing {exc.filename}" if exc.filename else ""
    return (
        f"{what}{where}; labels already given are safe in the store: free space (or fix the "
        f"disk) and continue with rlhp train --resume --run-dir {run_dir}"
    )
