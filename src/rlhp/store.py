"""The run's store: one SQLite database (WAL mode) in the run directory.

It is the single source of truth for segments, queries, labels and reward-model versions
(DESIGN.md, "The loop"). Every label is committed before the call that adds it returns, so an
acknowledged judgement survives any crash. Each process opens its own :class:`Store`; within a
process a lock makes one connection safe to share between threads (the web server's).
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rlhp.errors import RlhpError
from rlhp.segments import Segment

SCHEMA_VERSION = 1
DB_NAME = "rlhp.sqlite"

JUDGEMENTS = ("left", "right", "equal", "incomparable")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS segments (
    id INTEGER PRIMARY KEY,
    env_step INTEGER NOT NULL,
    length INTEGER NOT NULL,
    true_return REAL NOT NULL,
    obs BLOB NOT NULL,
    actions BLOB NOT NULL,
    true_rewards BLOB NOT NULL,
    states BLOB,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS queries (
    id INTEGER PRIMARY KEY,
    left_id INTEGER NOT NULL REFERENCES segments(id),
    right_id INTEGER NOT NULL REFERENCES segments(id),
    score REAL,
    selector TEXT NOT NULL,
    env_step INTEGER NOT NULL,
    answers_wanted INTEGER NOT NULL DEFAULT 1,
    status TEXT NOT NULL DEFAULT 'pending' CHECK (status IN ('pending', 'answered')),
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS leases (
    query_id INTEGER NOT NULL REFERENCES queries(id),
    labeller TEXT NOT NULL,
    expires REAL NOT NULL,
    PRIMARY KEY (query_id, labeller)
);
CREATE TABLE IF NOT EXISTS labels (
    id INTEGER PRIMARY KEY,
    query_id INTEGER NOT NULL REFERENCES queries(id),
    judgement TEXT NOT NULL CHECK (judgement IN ('left', 'right', 'equal', 'incomparable')),
    labeller TEXT NOT NULL,
    created REAL NOT NULL,
    UNIQUE (query_id, labeller)
);
CREATE TABLE IF NOT EXISTS models (
    version INTEGER PRIMARY KEY,
    path TEXT NOT NULL,
    n_labels INTEGER NOT NULL,
    metrics TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS queries_status ON queries(status);
CREATE INDEX IF NOT EXISTS labels_query ON labels(query_id);
"""


def _pack(array: np.ndarray | None) -> bytes | None:
    """``dtype;shape;`` then the raw bytes: a tenth of the cost of ``np.save`` to read back."""
    if array is None:
        return None
    array = np.ascontiguousarray(array)
    if array.dtype.hasobject:
        raise TypeError("object arrays cannot be stored")
    shape = ",".join(str(d) for d in array.shape)
    return f"{array.dtype.str};{shape};".encode() + array.tobytes()


def _unpack(blob: bytes | None) -> np.ndarray | None:
    if blob is None:
        return None
    first = blob.index(b";")
    second = blob.index(b";", first + 1)
    dtype = np.dtype(blob[:first].decode())
    dims = blob[first + 1 : second].decode()
    shape = tuple(int(d) for d in dims.split(",")) if dims else ()
    return np.frombuffer(blob, dtype=dtype, offset=second + 1).reshape(shape).copy()


@dataclass(frozen=True)
class Query:
    id: int
    left_id: int
    right_id: int
    score: float | None
    selector: str
    env_step: int
    answers_wanted: int
    status: str


@dataclass(frozen=True)
class Label:
    id: int
    query_id: int
    left_id: int
    right_id: int
    judgement: str
    labeller: str
    created: float


class LabelRejected(RlhpError):
    """An answer to a query that is unknown, already answered or not leased to the labeller."""

    def __init__(self, message: str, status: int = 409) -> None:
        super().__init__(message)
        self.status = status


class Store:
    """Open (or create) the store of a run directory.

    Args:
        run_dir: the run directory; the database is ``run_dir/rlhp.sqlite``.
        create: create the database if it does not exist. Opening a missing store with
            ``create=False`` raises :class:`RlhpError`.
    """

    def __init__(self, run_dir: str | Path, create: bool = True) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / DB_NAME
        if not self.path.exists() and not create:
            raise RlhpError(f"{self.run_dir} is not an rlhp run directory (no {DB_NAME})")
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        # Segments never change once stored, so this process may keep the ones it has read.
        self._cache: dict[int, Segment] = {}
        self._cache_limit = 4_096
        self._conn = sqlite3.connect(
            self.path, timeout=60.0, isolation_level=None, check_same_thread=False
        )
        self._conn.row_factory = sqlite3.Row
        self._conn.execute("PRAGMA journal_mode=WAL")
        # FULL: a committed label is on disk before the commit returns, even on power loss.
        self._conn.execute("PRAGMA synchronous=FULL")
        self._conn.execute("PRAGMA foreign_keys=ON")
        self._init_schema()

    # -- plumbing -----------------------------------------------------------------------------

    def _init_schema(self) -> None:
        with self._lock:
            found = self._conn.execute(
                "SELECT name FROM sqlite_master WHERE type='table' AND name='meta'"
            ).fetchone()
            if found is not None:
                row = self._conn.execute(
                    "SELECT value FROM meta WHERE key='schema_version'"
                ).fetchone()
                version = int(row["value"]) if row else 0
                if version > SCHEMA_VERSION:
                    raise RlhpError(
                        f"{self.path} has schema version {version}, newer than this rlhp "
                        f"understands ({SCHEMA_VERSION}); upgrade rlhp to open it"
                    )
            self._conn.executescript(_SCHEMA)
            with self._write():
                self._conn.execute(
                    "INSERT OR IGNORE INTO meta(key, value) VALUES ('schema_version', ?)",
                    (str(SCHEMA_VERSION),),
                )

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction; IMMEDIATE so concurrent writers queue instead of failing."""
        with self._lock:
            self._conn.execute("BEGIN IMMEDIATE")
            try:
                yield self._conn
            except BaseException:
                self._conn.execute("ROLLBACK")
                raise
            else:
                self._conn.execute("COMMIT")

    def _read(self, sql: str, params: Sequence[Any] = ()) -> list[sqlite3.Row]:
        with self._lock:
            return self._conn.execute(sql, params).fetchall()

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- meta ---------------------------------------------------------------------------------

    def get_meta(self, key: str, default: Any = None) -> Any:
        rows = self._read("SELECT value FROM meta WHERE key=?", (key,))
        return json.loads(rows[0]["value"]) if rows else default

    def set_meta(self, key: str, value: Any) -> None:
        with self._write() as c:
            c.execute(
                "INSERT INTO meta(key, value) VALUES (?, ?) "
                "ON CONFLICT(key) DO UPDATE SET value=excluded.value",
                (key, json.dumps(value)),
            )

    @property
    def schema_version(self) -> int:
        return int(self._read("SELECT value FROM meta WHERE key='schema_version'")[0]["value"])

    # -- segments -----------------------------------------------------------------------------

    def add_segments(self, segments: Iterable[Segment]) -> list[int]:
        """Store segments in one transaction; sets and returns their ids."""
        segments = list(segments)
        now = time.time()
        ids: list[int] = []
        with self._write() as c:
            for seg in segments:
                cur = c.execute(
                    "INSERT INTO segments(env_step, length, true_return, obs, actions, "
                    "true_rewards, states, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        int(seg.env_step),
                        len(seg),
                        seg.true_return,
                        _pack(seg.obs),
                        _pack(seg.actions),
                        _pack(seg.true_rewards),
                        _pack(seg.states),
                        now,
                    ),
                )
                seg.id = int(cur.lastrowid)
                ids.append(seg.id)
        return ids

    @staticmethod
    def _segment(row: sqlite3.Row) -> Segment:
        return Segment(
            obs=_unpack(row["obs"]),
            actions=_unpack(row["actions"]),
            true_rewards=_unpack(row["true_rewards"]),
            states=_unpack(row["states"]),
            env_step=int(row["env_step"]),
            id=int(row["id"]),
        )

    def recent_segments(self, limit: int) -> list[Segment]:
        """The ``limit`` most recent segments (the pool queries are drawn from), oldest first."""
        rows = self._read("SELECT id FROM segments ORDER BY id DESC LIMIT ?", (int(limit),))
        return self.get_segments([int(r["id"]) for r in reversed(rows)])

    def get_segments(self, ids: Sequence[int]) -> list[Segment]:
        """Segments by id, in the order asked; raises KeyError for an unknown id."""
        if not ids:
            return []
        missing = sorted({int(i) for i in ids} - self._cache.keys())
        for start in range(0, len(missing), 500):
            chunk = missing[start : start + 500]
            marks = ",".join("?" * len(chunk))
            for row in self._read(f"SELECT * FROM segments WHERE id IN ({marks})", chunk):
                self._cache[int(row["id"])] = self._segment(row)
        unknown = [i for i in missing if i not in self._cache]
        if unknown:
            raise KeyError(f"unknown segment ids {unknown[:5]}")
        out = [self._cache[int(i)] for i in ids]
        if len(self._cache) > self._cache_limit:
            keep = {s.id for s in out}
            for key in sorted(self._cache)[: len(self._cache) - self._cache_limit // 2]:
                if key not in keep:
                    del self._cache[key]
        return out

    def count_segments(self) -> int:
        return int(self._read("SELECT COUNT(*) AS n FROM segments")[0]["n"])

    def prune_segments(self, keep_recent: int) -> int:
        """Delete segments that are neither among the ``keep_recent`` newest nor in any query."""
        with self._write() as c:
            cur = c.execute(
                "DELETE FROM segments WHERE id <= (SELECT COALESCE(MAX(id), 0) FROM segments) - ? "
                "AND id NOT IN (SELECT left_id FROM queries) "
                "AND id NOT IN (SELECT right_id FROM queries)",
                (int(keep_recent),),
            )
            return cur.rowcount

    # -- queries ------------------------------------------------------------------------------

    def add_queries(
        self,
        pairs: Sequence[tuple[int, int]],
        scores: Sequence[float] | None,
        selector: str,
        env_step: int,
        answers_wanted: int = 1,
    ) -> list[int]:
        """Record the queries chosen by a selector; returns their ids."""
        now = time.time()
        ids = []
        with self._write() as c:
            for k, (left, right) in enumerate(pairs):
                score = None if scores is None else float(scores[k])
                cur = c.execute(
                    "INSERT INTO queries(left_id, right_id, score, selector, env_step, "
                    "answers_wanted, created) VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (int(left), int(right), score, selector, int(env_step), answers_wanted, now),
                )
                ids.append(int(cur.lastrowid))
        return ids

    @staticmethod
    def _query(row: sqlite3.Row) -> Query:
        return Query(
            id=int(row["id"]),
            left_id=int(row["left_id"]),
            right_id=int(row["right_id"]),
            score=row["score"],
            selector=row["selector"],
            env_step=int(row["env_step"]),
            answers_wanted=int(row["answers_wanted"]),
            status=row["status"],
        )

    def get_query(self, query_id: int) -> Query | None:
        rows = self._read("SELECT * FROM queries WHERE id=?", (int(query_id),))
        return self._query(rows[0]) if rows else None

    def pending_queries(self) -> list[Query]:
        return [
            self._query(r)
            for r in self._read("SELECT * FROM queries WHERE status='pending' ORDER BY id")
        ]

    def count_queries(self, status: str | None = None) -> int:
        if status is None:
            return int(self._read("SELECT COUNT(*) AS n FROM queries")[0]["n"])
        return int(
            self._read("SELECT COUNT(*) AS n FROM queries WHERE status=?", (status,))[0]["n"]
        )

    def lease_query(self, labeller: str, lease_seconds: float) -> Query | None:
        """Lease the oldest pending query this labeller has not answered and nobody else holds.

        A query that wants ``k`` answers can be leased by up to ``k`` labellers at once. A lease
        that expires returns the query to the pool. A labeller who already holds a live lease gets
        that query back (a page reload does not grab a second one).
        """
        now = time.time()
        with self._write() as c:
            held = c.execute(
                "SELECT q.* FROM leases l JOIN queries q ON q.id = l.query_id "
                "WHERE l.labeller=? AND l.expires>? AND q.status='pending' ORDER BY q.id LIMIT 1",
                (labeller, now),
            ).fetchone()
            if held is not None:
                c.execute(
                    "UPDATE leases SET expires=? WHERE query_id=? AND labeller=?",
                    (now + lease_seconds, held["id"], labeller),
                )
                return self._query(held)
            row = c.execute(
                "SELECT q.* FROM queries q WHERE q.status='pending' "
                "AND NOT EXISTS (SELECT 1 FROM labels b WHERE b.query_id=q.id AND b.labeller=?) "
                "AND (SELECT COUNT(*) FROM labels b WHERE b.query_id=q.id) "
                "  + (SELECT COUNT(*) FROM leases l WHERE l.query_id=q.id AND l.expires>?) "
                "  < q.answers_wanted "
                "ORDER BY q.id LIMIT 1",
                (labeller, now),
            ).fetchone()
            if row is None:
                return None
            c.execute(
                "INSERT INTO leases(query_id, labeller, expires) VALUES (?, ?, ?) "
                "ON CONFLICT(query_id, labeller) DO UPDATE SET expires=excluded.expires",
                (row["id"], labeller, now + lease_seconds),
            )
            return self._query(row)

    def add_label(
        self,
        query_id: int,
        judgement: str,
        labeller: str,
        require_lease: bool = False,
    ) -> Label:
        """Record a judgement; durable when this returns.

        Sending the same answer again for the same query and labeller returns the existing label
        and changes nothing. Raises :class:`LabelRejected` for an unknown judgement (422), an
        unknown query (404), a query already answered by enough labellers or differently by this
        one (409), or, with ``require_lease``, a lease that is missing or expired (409).
        """
        if judgement not in JUDGEMENTS:
            raise LabelRejected(
                f"judgement must be one of {', '.join(JUDGEMENTS)}, got {judgement!r}", 422
            )
        now = time.time()
        with self._write() as c:
            q = c.execute("SELECT * FROM queries WHERE id=?", (int(query_id),)).fetchone()
            if q is None:
                raise LabelRejected(f"unknown query {query_id}", 404)
            mine = c.execute(
                "SELECT * FROM labels WHERE query_id=? AND labeller=?", (int(query_id), labeller)
            ).fetchone()
            if mine is not None:
                if mine["judgement"] == judgement:
                    return self._label(mine, q)
                raise LabelRejected(
                    f"query {query_id} was already answered {mine['judgement']!r} by {labeller}"
                )
            if q["status"] == "answered":
                raise LabelRejected(f"query {query_id} is already answered")
            if require_lease:
                lease = c.execute(
                    "SELECT expires FROM leases WHERE query_id=? AND labeller=?",
                    (int(query_id), labeller),
                ).fetchone()
                if lease is None or lease["expires"] <= now:
                    raise LabelRejected(f"query {query_id} is not leased to {labeller} (expired?)")
            cur = c.execute(
                "INSERT INTO labels(query_id, judgement, labeller, created) VALUES (?, ?, ?, ?)",
                (int(query_id), judgement, labeller, now),
            )
            c.execute(
                "DELETE FROM leases WHERE query_id=? AND labeller=?", (int(query_id), labeller)
            )
            n = c.execute(
                "SELECT COUNT(*) AS n FROM labels WHERE query_id=?", (int(query_id),)
            ).fetchone()["n"]
            if n >= q["answers_wanted"]:
                c.execute("UPDATE queries SET status='answered' WHERE id=?", (int(query_id),))
            row = c.execute("SELECT * FROM labels WHERE id=?", (cur.lastrowid,)).fetchone()
            return self._label(row, q)

    @staticmethod
    def _label(row: sqlite3.Row, query: sqlite3.Row) -> Label:
        return Label(
            id=int(row["id"]),
            query_id=int(row["query_id"]),
            left_id=int(query["left_id"]),
            right_id=int(query["right_id"]),
            judgement=row["judgement"],
            labeller=row["labeller"],
            created=float(row["created"]),
        )

    def labels(self, after_id: int = 0) -> list[Label]:
        """All labels with id greater than ``after_id``, oldest first."""
        rows = self._read(
            "SELECT b.*, q.left_id, q.right_id FROM labels b JOIN queries q ON q.id=b.query_id "
            "WHERE b.id>? ORDER BY b.id",
            (int(after_id),),
        )
        return [self._label(r, r) for r in rows]  # each row carries its query's pair

    def count_labels(self, usable_only: bool = False) -> int:
        sql = "SELECT COUNT(*) AS n FROM labels"
        if usable_only:
            sql += " WHERE judgement != 'incomparable'"
        return int(self._read(sql)[0]["n"])

    # -- reward-model versions ----------------------------------------------------------------

    def add_model_version(self, path: str, n_labels: int, metrics: dict[str, float]) -> int:
        with self._write() as c:
            cur = c.execute(
                "INSERT INTO models(path, n_labels, metrics, created) VALUES (?, ?, ?, ?)",
                (path, int(n_labels), json.dumps(metrics), time.time()),
            )
            return int(cur.lastrowid)

    def latest_model(self) -> dict[str, Any] | None:
        rows = self._read("SELECT * FROM models ORDER BY version DESC LIMIT 1")
        if not rows:
            return None
        r = rows[0]
        return {
            "version": int(r["version"]),
            "path": r["path"],
            "n_labels": int(r["n_labels"]),
            "metrics": json.loads(r["metrics"]),
            "created": float(r["created"]),
        }

    # -- for the labelling server ---------------------------------------------------------------

    def count_live_leases(self) -> int:
        """How many leases have not expired (queries being shown to labellers now)."""
        rows = self._read("SELECT COUNT(*) AS n FROM leases WHERE expires>?", (time.time(),))
        return int(rows[0]["n"])

    def count_labels_by(self, labeller: str) -> int:
        """How many labels ``labeller`` has given."""
        rows = self._read("SELECT COUNT(*) AS n FROM labels WHERE labeller=?", (labeller,))
        return int(rows[0]["n"])
