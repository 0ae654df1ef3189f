"""The queries table (with each query's segments) and the leases on them."""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Collection, Iterable, Sequence

import numpy as np

from rlhp.core.judgements import parse_feedback
from rlhp.store.base import StoreBase
from rlhp.store.records import Query, _rowid

# The store's meta key of the queries whose clips could not be shown.
UNSHOWABLE_KEY = "unshowable_queries"
# The store's meta key of the gold queries: those whose answer the run's owner marked as known.
GOLD_KEY = "gold_answers"
GOLD_ANSWERS = {"left": 1.0, "right": 0.0}


class QueryTable(StoreBase):
    # -- queries ------------------------------------------------------------------------------

    def add_queries(
        self,
        groups: Sequence[Sequence[int]],
        scores: Sequence[float] | np.ndarray | None,
        selector: str,
        env_step: int,
        answers_wanted: int = 1,
        asks: Sequence[str] = ("pairs",),
    ) -> list[int]:
        """Record the queries chosen by a selector; returns their ids.

        Args:
            groups: for each query, the ids of the segments it shows (2 or more), in the order
                they are shown; a :class:`~rlhp.core.judgements.Judgement` of it refers to positions in
                this order.
            scores: the selector's score of each query, or ``None``.
            selector: the selector's name.
            env_step: the policy's env step when the queries were chosen.
            answers_wanted: how many labellers should answer each query.
            asks: the kinds of feedback each query asks for
                (:data:`~rlhp.core.judgements.FEEDBACK_KINDS`).
        """
        kinds = ",".join(parse_feedback(",".join(asks)))
        groups = [tuple(int(i) for i in group) for group in groups]
        short = [g for g in groups if len(g) < 2]
        if short:
            raise ValueError(f"a query shows at least 2 segments, got {list(short[0])}")
        now = time.time()
        ids = []
        with self._write() as c:
            for k, group in enumerate(groups):
                score = None if scores is None else float(scores[k])
                cur = c.execute(
                    "INSERT INTO queries(score, selector, env_step, answers_wanted, created, "
                    "asks) VALUES (?, ?, ?, ?, ?, ?)",
                    (score, selector, int(env_step), answers_wanted, now, kinds),
                )
                query_id = _rowid(cur)
                c.executemany(
                    "INSERT INTO query_segments(query_id, position, segment_id) VALUES (?, ?, ?)",
                    [(query_id, position, seg) for position, seg in enumerate(group)],
                )
                ids.append(query_id)
        return ids

    def _segments_of(self, query_ids: Iterable[int]) -> dict[int, tuple[int, ...]]:
        """Each query's segment ids, in the order shown."""
        wanted = sorted({int(q) for q in query_ids})
        found: dict[int, list[int]] = {q: [] for q in wanted}
        for start in range(0, len(wanted), 500):
            chunk = wanted[start : start + 500]
            marks = ",".join("?" * len(chunk))
            rows = self._read(
                "SELECT query_id, segment_id FROM query_segments "
                f"WHERE query_id IN ({marks}) ORDER BY query_id, position",
                chunk,
            )
            for row in rows:
                found[int(row["query_id"])].append(int(row["segment_id"]))
        return {q: tuple(ids) for q, ids in found.items()}

    def _queries(self, rows: Sequence[sqlite3.Row]) -> list[Query]:
        segments = self._segments_of(int(r["id"]) for r in rows)
        return [
            Query(
                id=int(row["id"]),
                segment_ids=segments[int(row["id"])],
                score=row["score"],
                selector=row["selector"],
                env_step=int(row["env_step"]),
                answers_wanted=int(row["answers_wanted"]),
                status=row["status"],
                asks=tuple(str(row["asks"]).split(",")),
            )
            for row in rows
        ]

    def get_query(self, query_id: int) -> Query | None:
        rows = self._read("SELECT * FROM queries WHERE id=?", (int(query_id),))
        return self._queries(rows)[0] if rows else None

    def pending_queries(self, limit: int | None = None) -> list[Query]:
        """The queries still wanting answers, oldest first (at most ``limit``)."""
        sql = "SELECT * FROM queries WHERE status='pending' ORDER BY id"
        if limit is not None:
            return self._queries(self._read(sql + " LIMIT ?", (int(limit),)))
        return self._queries(self._read(sql))

    def mark_unshowable(self, query_id: int) -> None:
        """Record that ``query_id``'s clips cannot be shown (they failed to render): no page
        leases it again, and the asking step asks another in its place
        (:meth:`count_showable_queries`)."""
        with self._write() as c:
            row = c.execute("SELECT value FROM meta WHERE key=?", (UNSHOWABLE_KEY,)).fetchone()
            ids = set(json.loads(row["value"])) if row is not None else set()
            ids.add(int(query_id))
            c.execute(
                "INSERT INTO meta(key, value) VALUES (?, ?) "
                "ON CONFLICT(key) DO UPDATE SET value=excluded.value",
                (UNSHOWABLE_KEY, json.dumps(sorted(ids))),
            )

    def unshowable_queries(self) -> set[int]:
        """The queries whose clips could not be shown (:meth:`mark_unshowable`)."""
        return {int(i) for i in self.get_meta(UNSHOWABLE_KEY, [])}

    def set_gold_answer(self, query_id: int, answer: str | None) -> None:
        """Mark the answer of two-clip query ``query_id`` as known (``"left"`` or ``"right"``;
        ``None`` unmarks it). Each labeller's answers to gold queries are measured against it,
        and the crowd model takes it as the truth (:mod:`rlhp.reward.reliability`).

        Raises:
            ValueError: for a query that does not exist, shows more than two clips, or an
                answer other than left or right.
        """
        query = self.get_query(query_id)
        if query is None:
            raise ValueError(f"no query {query_id} in this run")
        if len(query.segment_ids) != 2:
            raise ValueError(
                f"query {query_id} shows {len(query.segment_ids)} clips: a gold answer is for "
                "a query of two"
            )
        if answer is not None and answer not in GOLD_ANSWERS:
            raise ValueError(f"a gold answer is left or right, not {answer!r}")
        with self._write() as c:
            row = c.execute("SELECT value FROM meta WHERE key=?", (GOLD_KEY,)).fetchone()
            gold = dict(json.loads(row["value"])) if row is not None else {}
            if answer is None:
                gold.pop(str(int(query_id)), None)
            else:
                gold[str(int(query_id))] = answer
            c.execute(
                "INSERT INTO meta(key, value) VALUES (?, ?) "
                "ON CONFLICT(key) DO UPDATE SET value=excluded.value",
                (GOLD_KEY, json.dumps(gold, sort_keys=True)),
            )

    def gold_answers(self) -> dict[int, float]:
        """The gold queries: query id → the known truth (1.0 left better, 0.0 right better).
        Entries that are not a query id with left or right (a hand-edited store) are left out."""
        gold = self.get_meta(GOLD_KEY, {})
        if not isinstance(gold, dict):
            return {}
        out = {}
        for key, answer in gold.items():
            if isinstance(key, str) and key.isascii() and key.isdigit() and answer in GOLD_ANSWERS:
                out[int(key)] = GOLD_ANSWERS[answer]
        return out

    def count_showable_queries(self) -> int:
        """Queries asked, less those whose clips could not be shown."""
        return self.count_queries() - len(self.unshowable_queries())

    def count_open_answers(self) -> int:
        """Answers still wanted of the queries that wait for them (a query asking ``k`` answers
        with one given wants ``k − 1``), less those of queries whose clips could not be shown."""
        rows = self._read(
            "SELECT q.id, q.answers_wanted - (SELECT COUNT(*) FROM labels l WHERE "
            "l.query_id=q.id) AS open FROM queries q WHERE q.status='pending'"
        )
        unshowable = self.unshowable_queries()
        return sum(max(0, int(r["open"])) for r in rows if int(r["id"]) not in unshowable)

    def count_queries(self, status: str | None = None) -> int:
        if status is None:
            return int(self._read("SELECT COUNT(*) AS n FROM queries")[0]["n"])
        return int(
            self._read("SELECT COUNT(*) AS n FROM queries WHERE status=?", (status,))[0]["n"]
        )

    def lease_query(
        self,
        labeller: str,
        lease_seconds: float,
        exclude: Collection[int] = (),
    ) -> Query | None:
        """Lease the oldest pending query this labeller has not answered and nobody else holds.

        A query that wants ``k`` answers can be leased by up to ``k`` labellers at once. A lease
        that expires returns the query to the pool. A labeller who already holds a live lease gets
        that query back (a page reload does not grab a second one). Queries in ``exclude`` are
        never leased (the page leaves out those it could not show).
        """
        now = time.time()
        skipped = sorted({int(q) for q in exclude})
        shows = f"AND q.id NOT IN ({','.join('?' * len(skipped))}) " if skipped else ""
        skip: tuple[int, ...] = tuple(skipped)
        with self._write() as c:
            held = c.execute(
                "SELECT q.* FROM leases l JOIN queries q ON q.id = l.query_id "
                f"WHERE l.labeller=? AND l.expires>? AND q.status='pending' {shows}"
                "ORDER BY q.id LIMIT 1",
                (labeller, now, *skip),
            ).fetchone()
            if held is not None:
                c.execute(
                    "UPDATE leases SET expires=? WHERE query_id=? AND labeller=?",
                    (now + lease_seconds, held["id"], labeller),
                )
                row = held
            else:
                row = c.execute(
                    "SELECT q.* FROM queries q WHERE q.status='pending' "
                    "AND NOT EXISTS "
                    "  (SELECT 1 FROM labels b WHERE b.query_id=q.id AND b.labeller=?) "
                    "AND (SELECT COUNT(*) FROM labels b WHERE b.query_id=q.id) "
                    "  + (SELECT COUNT(*) FROM leases l WHERE l.query_id=q.id AND l.expires>?) "
                    f"  < q.answers_wanted {shows}"
                    "ORDER BY q.id LIMIT 1",
                    (labeller, now, *skip),
                ).fetchone()
                if row is None:
                    return None
                c.execute(
                    "INSERT INTO leases(query_id, labeller, expires) VALUES (?, ?, ?) "
                    "ON CONFLICT(query_id, labeller) DO UPDATE SET expires=excluded.expires",
                    (row["id"], labeller, now + lease_seconds),
                )
            return self._queries([row])[0]

    def release_lease(self, query_id: int, labeller: str) -> None:
        """Give a leased query back to the pool at once."""
        with self._write() as c:
            c.execute(
                "DELETE FROM leases WHERE query_id=? AND labeller=?", (int(query_id), labeller)
            )

    def renew_lease(self, query_id: int, labeller: str, lease_seconds: float) -> None:
        """Start a labeller's lease on a query again from now (once its clips are ready)."""
        with self._write() as c:
            c.execute(
                "UPDATE leases SET expires=? WHERE query_id=? AND labeller=?",
                (time.time() + lease_seconds, int(query_id), labeller),
            )

    # -- for the labelling server ---------------------------------------------------------------

    def count_live_leases(self) -> int:
        """How many leases have not expired (queries being shown to labellers now)."""
        rows = self._read("SELECT COUNT(*) AS n FROM leases WHERE expires>?", (time.time(),))
        return int(rows[0]["n"])
