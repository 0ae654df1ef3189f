"""`rlhp backup` (issue 12): a consistent copy of a store while a run writes to it."""

from __future__ import annotations

import shutil
import sqlite3
import threading
from pathlib import Path

import pytest

from rlhp.cli import main
from rlhp.errors import RlhpError
from rlhp.feedback import Judgement
from rlhp.presets import get_preset
from rlhp.store import Store
from rlhp.store.backup import backup_store, scheduled_backup
from segment_helpers import step_segment

N_QUERIES = 400


def _seeded_store(run_dir: Path) -> list[int]:
    env = get_preset("InvertedPendulum-v5").make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    segments = [step_segment(env, 5, env_step=5 * k) for k in range(20)]
    env.close()
    with Store(run_dir) as store:
        ids = store.add_segments(segments)
        pairs = [(ids[q % 20], ids[(q + 1) % 20]) for q in range(N_QUERIES)]
        return store.add_queries(pairs, None, "random", 100)


def _labels(db: Path) -> list[tuple]:
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT id, query_id, tiers, labeller, created FROM labels").fetchall()
    finally:
        con.close()


def test_a_backup_taken_while_labels_are_written_is_whole_and_consistent(tmp_path: Path) -> None:
    run = tmp_path / "run"
    queries = _seeded_store(run)
    started, done = threading.Event(), threading.Event()

    def write_labels() -> None:
        with Store(run) as store:
            for i, qid in enumerate(queries):
                store.add_label(qid, Judgement.from_answer("left" if i % 2 else "right"), "ann")
                if i == 50:
                    started.set()
        done.set()

    writer = threading.Thread(target=write_labels)
    writer.start()
    assert started.wait(60)
    copies = [backup_store(run, tmp_path / f"copy-{k}.sqlite") for k in range(3)]
    writer.join(120)
    assert done.is_set()
    final = _labels(run / "rlhp.sqlite")
    assert len(final) == N_QUERIES
    for info in copies:
        assert not Path(str(info.path) + "-wal").exists(), "one self-contained file"
        got = _labels(info.path)
        assert len(got) == info.labels >= 51
        # A prefix of what the writer committed, each label exactly as in the live store.
        assert got == final[: len(got)]
        con = sqlite3.connect(info.path)
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        con.close()
    # The copy is a store rlhp opens as it is.
    restored = tmp_path / "restored"
    restored.mkdir()
    shutil.copy(copies[-1].path, restored / "rlhp.sqlite")
    with Store(restored, create=False) as store:
        assert store.count_labels() == copies[-1].labels


def test_a_plain_copy_can_miss_what_the_backup_keeps(tmp_path: Path) -> None:
    """Why the command exists: the newest labels live in the -wal file until a checkpoint."""
    run = tmp_path / "run"
    queries = _seeded_store(run)
    store = Store(run)  # kept open: SQLite folds the WAL in only when the last one closes
    for qid in queries[:10]:
        store.add_label(qid, Judgement.from_answer("left"), "ann")
    shutil.copy(run / "rlhp.sqlite", tmp_path / "plain.sqlite")
    info = backup_store(run, tmp_path / "backup.sqlite")
    store.close()
    assert info.labels == 10
    assert len(_labels(tmp_path / "plain.sqlite")) < 10


def test_scheduled_backups_keep_the_newest_two_and_the_cli(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    _seeded_store(run)
    for step in (1000, 2000, 3000):
        scheduled_backup(run, step)
    kept = sorted(p.name for p in (run / "backups").iterdir())
    assert kept == ["rlhp-step-0000002000.sqlite", "rlhp-step-0000003000.sqlite"]
    assert main(["backup", str(run), "--out", str(tmp_path / "b.sqlite")]) == 0
    assert "backed up 0 labels and 20 segments" in capsys.readouterr().out
    assert main(["backup", str(run), "--out", str(tmp_path / "b.sqlite")]) == 2  # exists
    assert main(["backup", str(tmp_path / "nowhere")]) == 2
    assert "not an rlhp run directory" in capsys.readouterr().err
    with pytest.raises(RlhpError, match="exists"):  # the copy is never replaced
        backup_store(run, tmp_path / "b.sqlite")
