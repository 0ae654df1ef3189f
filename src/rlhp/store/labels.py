"""The labels table: every judgement, durable when the call that adds it returns."""

from __future__ import annotations

import json
import math
import sqlite3
import time

from rlhp.core.judgements import Judgement
from rlhp.store.queries import QueryTable
from rlhp.store.records import (
    AlreadyAnswered,
    InvalidJudgement,
    Label,
    NotLeased,
    TooLateToUndo,
    UnknownQuery,
)

# The store's meta key of the highest label id taken back: new ids start above it.
ID_FLOOR_KEY = "label_id_floor"
# Labellers who asked the page for a pair and found none, with when (the asking step counts them
# as labelling); entries older than WAITING_KEEP seconds are dropped.
WAITING_KEY = "labellers_waiting"
WAITING_KEEP = 300.0
# Someone who answered, asked for a pair or held one this recently is labelling now (the page
# draws ahead for them, the run asks ahead for them).
LABELLING_SECONDS = 60.0
# The longest an answer's measured time may be (a day: a page left open overnight).
MAX_SECONDS = 86_400.0


class LabelTable(QueryTable):
    def add_label(
        self,
        query_id: int,
        judgement: Judgement,
        labeller: str,
        require_lease: bool = False,
        seconds: float | None = None,
    ) -> Label:
        """Record a judgement; durable when this returns.

        ``seconds``: how long the labeller took (the page measures it from when the clips
        were ready to the answer); ``None`` where nobody measured.

        Sending the same judgement again for the same query and labeller returns the existing
        label and changes nothing.

        Raises:
            UnknownQuery: no query has this id.
            InvalidJudgement: the judgement is over a different number of segments than the
                query shows.
            AlreadyAnswered: the query has all the answers it wants, or this labeller answered
                it differently.
            NotLeased: with ``require_lease``, the labeller never held a lease on the query, or
                it expired and others now hold the answers it still wants. (A late answer to a
                query nobody else took meanwhile is kept: it is a person's work.)
        """
        if seconds is not None and not (math.isfinite(seconds) and 0 <= seconds <= MAX_SECONDS):
            raise ValueError(f"an answer's seconds are 0 to {MAX_SECONDS:g}, not {seconds!r}")
        if not isinstance(judgement, Judgement):
            raise TypeError(
                f"a label's judgement is a rlhp.core.judgements.Judgement, got {type(judgement).__name__}"
                " (Judgement.from_answer turns a two-clip answer into one)"
            )
        now = time.time()
        with self._write() as c:
            q = c.execute("SELECT * FROM queries WHERE id=?", (int(query_id),)).fetchone()
            if q is None:
                raise UnknownQuery(f"unknown query {query_id}")
            shown = tuple(
                int(r["segment_id"])
                for r in c.execute(
                    "SELECT segment_id FROM query_segments WHERE query_id=? ORDER BY position",
                    (int(query_id),),
                )
            )
            if judgement.n != len(shown):
                raise InvalidJudgement(
                    f"query {query_id} shows {len(shown)} segments; the judgement is over "
                    f"{judgement.n}"
                )
            asks = str(q["asks"]).split(",")
            unasked = [k for k in judgement.kinds if k not in asks and k != "pairs"]
            if unasked:
                raise InvalidJudgement(
                    f"query {query_id} asks for {', '.join(asks)}, not {', '.join(unasked)}"
                )
            if judgement.moments or judgement.corrections:
                marks = ",".join("?" * len(shown))
                lengths = {
                    int(r["id"]): int(r["length"])
                    for r in c.execute(
                        f"SELECT id, length FROM segments WHERE id IN ({marks})", shown
                    )
                }
                for m in judgement.moments:
                    if m.end > lengths[shown[m.position]]:
                        raise InvalidJudgement(
                            f"query {query_id}: clip {m.position} has "
                            f"{lengths[shown[m.position]]} steps; a moment marks steps "
                            f"{m.start}…{m.end - 1}"
                        )
                for fix in judgement.corrections:
                    if fix.step >= lengths[shown[fix.position]]:
                        raise InvalidJudgement(
                            f"query {query_id}: clip {fix.position} has "
                            f"{lengths[shown[fix.position]]} steps; a correction is at step "
                            f"{fix.step}"
                        )
            mine = c.execute(
                "SELECT * FROM labels WHERE query_id=? AND labeller=?", (int(query_id), labeller)
            ).fetchone()
            if mine is not None:
                given = Judgement.from_json(mine["tiers"])
                if given == judgement:
                    return self._label(mine, shown)
                raise AlreadyAnswered(
                    f"query {query_id} was already answered {str(given)!r} by {labeller}"
                )
            if q["status"] == "answered":
                raise AlreadyAnswered(f"query {query_id} is already answered")
            if require_lease:
                lease = c.execute(
                    "SELECT expires FROM leases WHERE query_id=? AND labeller=?",
                    (int(query_id), labeller),
                ).fetchone()
                if lease is None:
                    raise NotLeased(f"query {query_id} is not leased to {labeller}")
                if lease["expires"] <= now:
                    labels = c.execute(
                        "SELECT COUNT(*) AS n FROM labels WHERE query_id=?", (int(query_id),)
                    ).fetchone()["n"]
                    others = c.execute(
                        "SELECT COUNT(*) AS n FROM leases "
                        "WHERE query_id=? AND labeller<>? AND expires>?",
                        (int(query_id), labeller, now),
                    ).fetchone()["n"]
                    if labels + others >= q["answers_wanted"]:
                        raise NotLeased(
                            f"query {query_id}: the lease of {labeller} expired and the query "
                            "went to another labeller"
                        )
            # A new id above every id ever given, an undone one too: an id names one answer.
            top = c.execute("SELECT COALESCE(MAX(id), 0) AS m FROM labels").fetchone()["m"]
            floor = c.execute("SELECT value FROM meta WHERE key=?", (ID_FLOOR_KEY,)).fetchone()
            new_id = max(int(top), json.loads(floor["value"]) if floor else 0) + 1
            cur = c.execute(
                "INSERT INTO labels(id, query_id, tiers, labeller, created, seconds) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (
                    new_id,
                    int(query_id),
                    judgement.to_json(),
                    labeller,
                    now,
                    None if seconds is None else float(seconds),
                ),  # fmt: skip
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
            return self._label(row, shown)

    @staticmethod
    def _label(row: sqlite3.Row, segment_ids: tuple[int, ...]) -> Label:
        return Label(
            id=int(row["id"]),
            query_id=int(row["query_id"]),
            segment_ids=segment_ids,
            judgement=Judgement.from_json(row["tiers"]),
            labeller=row["labeller"],
            created=float(row["created"]),
            seconds=None if row["seconds"] is None else float(row["seconds"]),
        )

    def labels(self, after_id: int = 0) -> list[Label]:
        """All labels with id greater than ``after_id``, oldest first."""
        rows = self._read(
            "SELECT b.*, s.segment_id FROM labels b JOIN query_segments s ON s.query_id=b.query_id "
            "WHERE b.id>? ORDER BY b.id, s.position",
            (int(after_id),),
        )
        out: list[Label] = []
        shown: list[int] = []
        for k, row in enumerate(rows):  # one row per label and position shown
            shown.append(int(row["segment_id"]))
            if k + 1 == len(rows) or rows[k + 1]["id"] != row["id"]:
                out.append(self._label(row, tuple(shown)))
                shown = []
        return out

    def count_labels(self) -> int:
        return int(self._read("SELECT COUNT(*) AS n FROM labels")[0]["n"])

    def undo_label(
        self, label_id: int, labeller: str, window_seconds: float, lease_seconds: float
    ) -> int:
        """Take back a labeller's own label given less than ``window_seconds`` ago: the label
        is deleted, its query is pending again and leased to the same labeller (to answer
        again). Fitters notice through the ``labels_removed`` counter and re-read the labels.
        Returns the query id.

        Raises:
            TooLateToUndo: no such label of this labeller, or older than the window.
        """
        now = time.time()
        with self._write() as c:
            row = c.execute("SELECT * FROM labels WHERE id=?", (int(label_id),)).fetchone()
            if row is None or row["labeller"] != labeller:
                raise TooLateToUndo(f"label {label_id} is not one of {labeller}'s")
            if now - float(row["created"]) > window_seconds:
                raise TooLateToUndo(
                    f"label {label_id} is older than {window_seconds:.0f} s: too late to undo"
                )
            query_id = int(row["query_id"])
            c.execute("DELETE FROM labels WHERE id=?", (int(label_id),))
            floor = c.execute("SELECT value FROM meta WHERE key=?", (ID_FLOOR_KEY,)).fetchone()
            c.execute(
                "INSERT INTO meta(key, value) VALUES (?, ?) "
                "ON CONFLICT(key) DO UPDATE SET value=excluded.value",
                (
                    ID_FLOOR_KEY,
                    json.dumps(max(int(label_id), json.loads(floor["value"]) if floor else 0)),
                ),
            )
            c.execute("UPDATE queries SET status='pending' WHERE id=?", (query_id,))
            c.execute(
                "INSERT INTO leases(query_id, labeller, expires) VALUES (?, ?, ?) "
                "ON CONFLICT(query_id, labeller) DO UPDATE SET expires=excluded.expires",
                (query_id, labeller, now + lease_seconds),
            )
            removed = c.execute("SELECT value FROM meta WHERE key='labels_removed'").fetchone()
            count = (json.loads(removed["value"]) if removed else 0) + 1
            c.execute(
                "INSERT INTO meta(key, value) VALUES ('labels_removed', ?) "
                "ON CONFLICT(key) DO UPDATE SET value=excluded.value",
                (json.dumps(count),),
            )
        return query_id

    def labels_per_labeller(self) -> dict[str, int]:
        """How many labels each labeller has given, most first."""
        rows = self._read(
            "SELECT labeller, COUNT(*) AS n FROM labels GROUP BY labeller ORDER BY n DESC, labeller"
        )
        return {str(r["labeller"]): int(r["n"]) for r in rows}

    def people_labelling(self, seconds: float = LABELLING_SECONDS) -> int:
        """How many labellers answered, or asked for a pair and found none, in the last
        ``seconds``, or hold a pair now (a lease)."""
        now = time.time()
        rows = self._read(
            "SELECT labeller FROM labels WHERE created>? UNION "
            "SELECT labeller FROM leases WHERE expires>?",
            (now - float(seconds), now),
        )
        names = {str(r["labeller"]) for r in rows}
        names |= {n for n, t in self._waiting().items() if now - t <= seconds}
        return len(names)

    def note_waiting(self, labeller: str) -> None:
        """``labeller`` asked for a pair and there was none (written at most every 5 s each)."""
        now = time.time()
        waiting = self._waiting()
        if now - waiting.get(labeller, -math.inf) < 5.0:
            return
        waiting = {n: t for n, t in waiting.items() if now - t < WAITING_KEEP}
        waiting[labeller] = now
        self.set_meta(WAITING_KEY, waiting)

    def _waiting(self) -> dict[str, float]:
        waiting = self.get_meta(WAITING_KEY, {})
        if not isinstance(waiting, dict):  # a hand-edited store
            return {}
        return {str(n): float(t) for n, t in waiting.items() if isinstance(t, (int, float))}

    def count_labels_by(self, labeller: str) -> int:
        """How many labels ``labeller`` has given."""
        rows = self._read("SELECT COUNT(*) AS n FROM labels WHERE labeller=?", (labeller,))
        return int(rows[0]["n"])
