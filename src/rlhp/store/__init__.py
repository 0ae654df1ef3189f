"""The run's store: one SQLite database (WAL mode) in the run directory.

It is the single source of truth for segments, queries, labels and reward-model versions
(DESIGN.md, "The loop"). Every label is committed before the call that adds it returns, so an
acknowledged judgement survives any crash. Each process opens its own :class:`Store`; within a
process a lock makes one connection safe to share between threads (the web server's).
"""

from __future__ import annotations

from rlhp.store.labels import LabelTable
from rlhp.store.records import (
    AlreadyAnswered,
    InvalidJudgement,
    Label,
    LabelRejected,
    NotLeased,
    Query,
    TooLateToUndo,
    UnknownQuery,
)
from rlhp.store.rundir import DB_NAME
from rlhp.store.schema import SCHEMA_VERSION
from rlhp.store.segments import SegmentTable

__all__ = [
    "DB_NAME",
    "SCHEMA_VERSION",
    "AlreadyAnswered",
    "InvalidJudgement",
    "Label",
    "LabelRejected",
    "NotLeased",
    "Query",
    "Store",
    "TooLateToUndo",
    "UnknownQuery",
]


class Store(SegmentTable, LabelTable):
    """Open (or create) the store of a run directory: one SQLite database, WAL mode.

    Args:
        run_dir: the run directory; the database is ``run_dir/rlhp.sqlite``.
        create: create the database if it does not exist. Opening a missing store with
            ``create=False`` raises :class:`~rlhp.core.errors.RlhpError`.

    A store of schema version 1 is migrated to version 2 when it is opened (one transaction);
    a store newer than this rlhp understands is refused. The tables' methods live beside their
    tables (:mod:`rlhp.store.segments`, :mod:`~rlhp.store.queries`, :mod:`~rlhp.store.labels`).
    """

    def __enter__(self) -> Store:
        return self
