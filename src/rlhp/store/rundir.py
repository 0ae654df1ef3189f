"""The layout of a run directory, in one place.

``rlhp.sqlite`` (segments, queries, labels, model versions), ``config.json``, ``models/``
(reward-model versions), ``checkpoints/`` (policy, normaliser, reward model and run state),
``evaluations.csv`` and ``progress.jsonl`` (curves), ``tb/`` (TensorBoard), ``logs/`` (worker
tracebacks), ``videos/`` (clips of the policy, if asked for), ``lock`` (held by the ``rlhp train``
that writes the run) and, once the run has finished, ``summary.json``.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from rlhp.core.errors import RlhpError

DB_NAME = "rlhp.sqlite"


@dataclass(frozen=True)
class RunDir:
    """Paths inside one run directory (nothing is created until someone writes)."""

    root: Path

    def __init__(self, root: str | Path) -> None:
        object.__setattr__(self, "root", Path(root))

    @property
    def db(self) -> Path:
        return self.root / DB_NAME

    @property
    def config(self) -> Path:
        return self.root / "config.json"

    @property
    def models(self) -> Path:
        return self.root / "models"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def evaluations(self) -> Path:
        return self.root / "evaluations.csv"

    @property
    def progress(self) -> Path:
        return self.root / "progress.jsonl"

    @property
    def page_url(self) -> Path:
        """The labelling page's address with its token (the owner's to read only)."""
        return self.root / "page.url"

    @property
    def tensorboard(self) -> Path:
        return self.root / "tb"

    @property
    def summary(self) -> Path:
        return self.root / "summary.json"

    @property
    def videos(self) -> Path:
        """Clips of the policy (``rlhp train --video-every``, ``rlhp video``)."""
        return self.root / "videos"

    @property
    def backups(self) -> Path:
        """Consistent copies of the store (``rlhp backup``; a run's own at each checkpoint)."""
        return self.root / "backups"

    @property
    def lock(self) -> Path:
        return self.root / "lock"

    def log(self, worker: str) -> Path:
        """Where a worker process writes its traceback if it raises."""
        return self.root / "logs" / f"{worker}.log"

    def is_run(self) -> bool:
        return self.db.exists()


# Tries to take a run's lock before it is refused as held, LOCK_RETRY_SECONDS apart.
LOCK_TRIES = 5
LOCK_RETRY_SECONDS = 0.05


class RunLock:
    """The one writer of a run directory: an exclusive ``flock`` on ``RUN_DIR/lock``.

    Two ``rlhp train`` on one run directory would delete each other's checkpoints and double the
    queries; the second is refused, with who holds the lock. The kernel drops the lock when its
    holder exits, however it exits (SIGKILL included), so a crash leaves no stale lock. (``flock``
    does not reach across NFS clients on every system; the store refuses NFS anyway, for WAL.)
    """

    def __init__(self, rundir: RunDir) -> None:
        self.path = rundir.lock
        self._fh: IO[str] | None = None
        self._created = False

    def acquire(self) -> RunLock:
        """Take the lock or raise :class:`RlhpError` naming its holder (pid, host, since).

        Taking it changes nothing in the run directory but an empty lock file where there was
        none (removed again by :meth:`release` unless :meth:`announce` wrote to it), so a run that
        is then refused (a resume of another env's run, say) leaves its directory as it was.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._created = not self.path.exists()
        fh = open(self.path, "a+")  # noqa: SIM115 (held open until release)
        # lock_held (`rlhp status`) takes the lock shared for a moment: a few short tries tell
        # that moment from a writer, which holds it for the whole run.
        for attempt in range(1, LOCK_TRIES + 1):
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if attempt == LOCK_TRIES:
                    fh.seek(0)
                    text = fh.read()
                    fh.close()
                    raise RlhpError(f"{self.path.parent} is in use: {_holder(text)}") from None
                time.sleep(LOCK_RETRY_SECONDS)
        self._fh = fh
        return self

    def announce(self) -> None:
        """Write who holds the lock into it (the run has been accepted)."""
        assert self._fh is not None, "announce() needs the lock"
        self._fh.seek(0)
        self._fh.truncate()
        holder = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}
        self._fh.write(json.dumps(holder))
        self._fh.flush()
        self._created = False

    @property
    def held(self) -> bool:
        return self._fh is not None

    def release(self) -> None:
        if self._fh is not None:
            if self._created:  # taken, never announced: leave the directory as it was
                self.path.unlink(missing_ok=True)
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    def __enter__(self) -> RunLock:
        return self.acquire() if self._fh is None else self

    def __exit__(self, *exc: object) -> None:
        self.release()


def lock_held(path: Path) -> bool | None:
    """Whether some process holds the ``flock`` on a run's lock file (its writer holds it until
    it exits, however it exits); None where that cannot be asked (no such file, no flock here).

    Asking takes a shared lock for a moment, on a read-only descriptor: nothing is written, and a
    writer that starts in that moment waits it out (:meth:`RunLock.acquire` retries).
    """
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return None
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def _holder(text: str) -> str:
    try:
        holder = json.loads(text)
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(holder["since"])))
        return (
            f"rlhp train pid {holder['pid']} on host {holder['host']} holds its lock "
            f"(since {since}); stop it first or choose another --run-dir"
        )
    except (ValueError, KeyError, TypeError):
        return "another process holds its lock; stop it first or choose another --run-dir"
