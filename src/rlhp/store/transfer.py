"""The labels as data: ``rlhp export`` and ``rlhp import`` (format ``rlhp-labels``, version 1).

An export is one ZIP file that needs nothing of rlhp to read:

* ``manifest.json``: ``{"format": "rlhp-labels", "version": 1, "env_id", "exported"
  (Unix time), "source" (the run directory), "labels", "queries", "segments"}``;
* ``judgements.jsonl``: one JSON object per judgement, oldest first: ``label_id``,
  ``query_id``, ``segment_ids`` (the clips in the order they were shown), ``tiers`` (positions
  in that order, best tier first; positions in one tier were judged equal; an empty list:
  "can't tell"), ``labeller``, ``created`` (Unix time) and ``query``: how it was asked —
  ``selector``, ``score``, ``env_step``, ``answers_wanted``, ``created``;
* ``segments/<id>.npz``: each shown segment's arrays, ``obs`` (in the env's dtype: uint8 frames
  stay uint8), ``actions``, ``true_rewards``, ``states`` (the simulator state before each step,
  where the env has one) and ``env_step``.

``rlhp import FILE --run-dir NEW`` seeds a new run directory with it: the same ids, judgements
and segments, so exporting the seeded store again gives the same ``judgements.jsonl`` byte for
byte. ``rlhp train --run-dir NEW`` then starts its run on top of them: they count against the
label budget and are in every fit.
"""

from __future__ import annotations

import io
import json
import sqlite3
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from rlhp.core.errors import RlhpError
from rlhp.store import Store
from rlhp.store.backup import source_and_target
from rlhp.store.records import _array, _pack, _unpack
from rlhp.store.rundir import RunDir

FORMAT = "rlhp-labels"
VERSION = 1
# The store's meta key that marks a run directory seeded by an import (and from what).
IMPORTED_KEY = "imported_from"


def export_labels(run_dir: str | Path, out: str | Path) -> dict[str, Any]:
    """Write every judgement in ``run_dir``'s store, with its query and segments, to ``out``.

    Returns the manifest. Reads one consistent snapshot, also while the run writes.
    """
    db, out = source_and_target(run_dir, out)
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=60.0)
    con.row_factory = sqlite3.Row
    try:
        con.execute("BEGIN")  # one snapshot for everything below
        meta = {
            r["key"]: json.loads(r["value"]) for r in con.execute("SELECT key, value FROM meta")
        }
        labels = con.execute("SELECT * FROM labels ORDER BY id").fetchall()
        query_ids = sorted({int(r["query_id"]) for r in labels})
        queries = {int(r["id"]): r for r in _rows_in(con, "queries", "id", query_ids)}
        shown: dict[int, list[int]] = {q: [] for q in query_ids}
        for r in _rows_in(con, "query_segments", "query_id", query_ids, "query_id, position"):
            shown[int(r["query_id"])].append(int(r["segment_id"]))
        segment_ids = sorted({s for ids in shown.values() for s in ids})
        segments = _rows_in(con, "segments", "id", segment_ids)
        con.execute("COMMIT")
    finally:
        con.close()
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "env_id": meta.get("env_id"),
        "exported": time.time(),
        "source": str(Path(run_dir).resolve()),
        "labels": len(labels),
        "queries": len(query_ids),
        "segments": len(segments),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("manifest.json", json.dumps(manifest, indent=2))
        lines = []
        for r in labels:
            q = queries[int(r["query_id"])]
            lines.append(
                json.dumps(
                    {
                        "label_id": int(r["id"]),
                        "query_id": int(r["query_id"]),
                        "segment_ids": shown[int(r["query_id"])],
                        "tiers": json.loads(r["tiers"]),
                        "labeller": r["labeller"],
                        "created": float(r["created"]),
                        "query": {
                            "selector": q["selector"],
                            "score": q["score"],
                            "env_step": int(q["env_step"]),
                            "answers_wanted": int(q["answers_wanted"]),
                            "created": float(q["created"]),
                        },
                    },
                    sort_keys=True,
                )
            )
        zf.writestr("judgements.jsonl", "".join(line + "\n" for line in lines))
        for s in segments:
            arrays: dict[str, Any] = {
                "obs": _array(s["obs"]),
                "actions": _array(s["actions"]),
                "true_rewards": _array(s["true_rewards"]),
                "env_step": np.array(int(s["env_step"])),
            }
            states = _unpack(s["states"])
            if states is not None:
                arrays["states"] = states
            buf = io.BytesIO()
            np.savez_compressed(buf, **arrays)
            zf.writestr(f"segments/{int(s['id'])}.npz", buf.getvalue())
    tmp.replace(out)
    return manifest


def read_export(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]], zipfile.ZipFile]:
    """The manifest and judgements of an export (and the open file, for its segments)."""
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise RlhpError(f"{path}: not an rlhp labels export ({exc})") from None
    try:
        manifest = json.loads(zf.read("manifest.json"))
        if manifest.get("format") != FORMAT:
            raise RlhpError(
                f"{path}: not an rlhp labels export (format {manifest.get('format')!r})"
            )
        if int(manifest.get("version", 0)) > VERSION:
            raise RlhpError(
                f"{path}: labels export version {manifest['version']} is newer than this rlhp "
                f"reads ({VERSION}); upgrade rlhp"
            )
        judgements = [json.loads(line) for line in zf.read("judgements.jsonl").splitlines()]
    except (KeyError, ValueError) as exc:
        zf.close()
        raise RlhpError(f"{path}: a damaged rlhp labels export ({exc})") from None
    return manifest, judgements, zf


def import_labels(path: str | Path, run_dir: str | Path) -> dict[str, Any]:
    """Seed a new run directory's store with an export; returns its manifest.

    Raises:
        RlhpError: ``run_dir`` already holds a run or labels, or the file is no export.
    """
    rundir = RunDir(run_dir)
    if rundir.config.exists():
        raise RlhpError(f"{rundir.root} already holds a run; import into a new --run-dir")
    manifest, judgements, zf = read_export(path)
    with zf, Store(rundir.root) as store:
        if store.count_labels() or store.count_queries() or store.recent_segments(1):
            raise RlhpError(f"{rundir.root} already has segments or labels; use a new --run-dir")
        now = time.time()
        with store._write() as c:
            segment_ids = sorted({s for j in judgements for s in j["segment_ids"]})
            for sid in segment_ids:
                with np.load(io.BytesIO(zf.read(f"segments/{sid}.npz"))) as data:
                    rewards = data["true_rewards"]
                    c.execute(
                        "INSERT INTO segments(id, env_step, length, true_return, obs, actions, "
                        "true_rewards, states, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (
                            sid,
                            int(data["env_step"]),
                            len(rewards),
                            float(np.sum(rewards)),
                            _pack(data["obs"]),
                            _pack(data["actions"]),
                            _pack(rewards),
                            _pack(data["states"]) if "states" in data.files else None,
                            now,
                        ),
                    )
            seen: set[int] = set()
            for j in judgements:
                qid = int(j["query_id"])
                if qid not in seen:
                    seen.add(qid)
                    q = j["query"]
                    c.execute(
                        "INSERT INTO queries(id, score, selector, env_step, answers_wanted, "
                        "status, created) VALUES (?, ?, ?, ?, ?, 'pending', ?)",
                        (qid, q["score"], q["selector"], q["env_step"], q["answers_wanted"],
                         q["created"]),
                    )  # fmt: skip
                    c.executemany(
                        "INSERT INTO query_segments(query_id, position, segment_id) "
                        "VALUES (?, ?, ?)",
                        [(qid, pos, int(s)) for pos, s in enumerate(j["segment_ids"])],
                    )
                c.execute(
                    "INSERT INTO labels(id, query_id, tiers, labeller, created) "
                    "VALUES (?, ?, ?, ?, ?)",
                    (int(j["label_id"]), qid, json.dumps(j["tiers"]), j["labeller"],
                     float(j["created"])),
                )  # fmt: skip
            # A query is answered once it has every answer it wanted (as in the source).
            c.execute(
                "UPDATE queries SET status='answered' WHERE answers_wanted <= "
                "(SELECT COUNT(*) FROM labels b WHERE b.query_id=queries.id)"
            )
        # Meta values are JSON, as Store.set_meta writes them.
        if manifest.get("env_id"):
            store.set_meta("env_id", manifest["env_id"])
        store.set_meta(IMPORTED_KEY, {"file": str(Path(path).resolve()), **manifest})
    return manifest


def seeded_env(run_dir: str | Path) -> str | None:
    """The env id of a run directory seeded by ``rlhp import`` and not yet trained, else None
    (no store, a store of a run, or one never imported into)."""
    rundir = RunDir(run_dir)
    if rundir.config.exists() or not rundir.db.exists():
        return None
    con = sqlite3.connect(f"file:{rundir.db}?mode=ro", uri=True)
    try:
        keys = dict(con.execute("SELECT key, value FROM meta").fetchall())
    except sqlite3.Error:
        return None
    finally:
        con.close()
    if IMPORTED_KEY not in keys or "env_id" not in keys:
        return None
    return str(json.loads(keys["env_id"]))


def _rows_in(
    con: sqlite3.Connection, table: str, column: str, ids: list[int], order: str | None = None
) -> list[sqlite3.Row]:
    rows: list[sqlite3.Row] = []
    for start in range(0, len(ids), 500):
        chunk = ids[start : start + 500]
        marks = ",".join("?" * len(chunk))
        sql = f"SELECT * FROM {table} WHERE {column} IN ({marks}) ORDER BY {order or column}"
        rows.extend(con.execute(sql, chunk).fetchall())
    return rows
