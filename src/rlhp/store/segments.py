"""The segments table (the pool of recent behaviour queries are drawn from) and the reward-model
versions."""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable, Sequence
from typing import Any

from rlhp.core.segments import Segment
from rlhp.store.base import StoreBase
from rlhp.store.records import _array, _pack, _rowid, _unpack


class SegmentTable(StoreBase):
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
                seg.id = _rowid(cur)
                ids.append(seg.id)
        return ids

    @staticmethod
    def _segment(row: sqlite3.Row) -> Segment:
        return Segment(
            obs=_array(row["obs"]),
            actions=_array(row["actions"]),
            true_rewards=_array(row["true_rewards"]),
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
        # Under the store's lock: the web server's threads read and evict the cache too.
        with self._lock:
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

    def prune_segments(self, keep_recent: int) -> int:
        """Delete segments that are neither among the ``keep_recent`` newest nor in any query."""
        with self._write() as c:
            cur = c.execute(
                "DELETE FROM segments WHERE id <= (SELECT COALESCE(MAX(id), 0) FROM segments) - ? "
                "AND id NOT IN (SELECT segment_id FROM query_segments)",
                (int(keep_recent),),
            )
            return cur.rowcount

    # -- reward-model versions ----------------------------------------------------------------

    def add_model_version(self, path: str, n_labels: int, metrics: dict[str, Any]) -> int:
        with self._write() as c:
            cur = c.execute(
                "INSERT INTO models(path, n_labels, metrics, created) VALUES (?, ?, ?, ?)",
                (path, int(n_labels), json.dumps(metrics), time.time()),
            )
            return _rowid(cur)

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
