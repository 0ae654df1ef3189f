"""``rlhp import`` treats the file as untrusted: it checks the whole export against the format
(sizes, types, versions, ids, arrays) before writing anything, refuses a bad one with one line,
and leaves nothing behind."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rlhp.cli import main
from rlhp.store import Store

LEFT = {"n": 2, "tiers": [[0], [1]]}


def _segment(length: int = 5, **over: object) -> bytes:
    arrays = {
        "obs": np.zeros((length, 3), np.float32),
        "actions": np.zeros((length, 1), np.float32),
        "true_rewards": np.ones(length, np.float32),
        "env_step": np.array(0),
        **over,
    }
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _judgement(label_id: int = 1, query_id: int = 1, **over: object) -> dict:
    j = {
        "label_id": label_id,
        "query_id": query_id,
        "segment_ids": [1, 2],
        "tiers": LEFT,
        "labeller": "ann",
        "created": 1.0e9,
        "query": {"selector": "random", "score": None, "env_step": 0, "answers_wanted": 1,
                  "created": 1.0e9},
    }  # fmt: skip
    j.update(over)
    return j


def _export(path: Path, manifest: object = None, lines: list | None = None,
            segments: dict | None = None, raw_lines: bytes | None = None) -> Path:  # fmt: skip
    """A labels export written from the format's description alone (no rlhp code)."""
    if manifest is None:
        manifest = {"format": "rlhp-labels", "version": 1, "env_id": "Pendulum-v1"}
    lines = [_judgement()] if lines is None else lines
    segments = {1: _segment(), 2: _segment()} if segments is None else segments
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("manifest.json", json.dumps(manifest))
        body = (
            raw_lines
            if raw_lines is not None
            else "".join(json.dumps(j) + "\n" for j in lines).encode()
        )
        zf.writestr("judgements.jsonl", body)
        for sid, data in segments.items():
            zf.writestr(f"segments/{sid}.npz", data)
    return path


def _refused(tmp_path: Path, export: Path, capsys, says: str) -> None:
    run = tmp_path / "new"
    assert main(["import", str(export), "--run-dir", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and says in err, err
    assert not run.exists(), sorted(p.name for p in run.iterdir())


def test_a_file_written_from_the_format_alone_imports_and_its_labels_read(tmp_path, capsys):
    export = _export(tmp_path / "hand.zip")
    run = tmp_path / "new"
    assert main(["import", str(export), "--run-dir", str(run)]) == 0
    with Store(run, create=False) as store:
        (label,) = store.labels()
        assert label.judgement.answer == "left" and label.labeller == "ann"
    assert sorted(p.name for p in run.iterdir()) == ["rlhp.sqlite"]


@pytest.mark.parametrize(
    ("manifest", "says"),
    [
        (["a", "list"], "not a JSON object"),
        ({"format": "rlhp-labels", "version": None}, "version"),
        ({"format": "rlhp-labels", "version": 0}, "version"),
        ({"format": "rlhp-labels", "version": -3}, "version"),
        ({"format": "rlhp-labels", "version": True}, "version"),
        ({"format": "something-else", "version": 1}, "not an rlhp labels export"),
        ({"format": "rlhp-labels", "version": 9}, "newer than this rlhp reads"),
    ],
)
def test_a_bad_manifest_is_one_line_and_leaves_nothing(tmp_path, capsys, manifest, says):
    _refused(tmp_path, _export(tmp_path / "bad.zip", manifest=manifest), capsys, says)


@pytest.mark.parametrize(
    ("judgement", "says"),
    [
        ({"tiers": [0, 1]}, "tiers"),  # positions, not the judgement object the format names
        ({"tiers": {"n": 2, "tiers": [[0], [0]]}}, "tiers"),
        ({"tiers": {"n": 3, "tiers": [[0], [1], [2]]}}, "judges 3 clips but shows 2"),
        ({"segment_ids": None}, "segment_ids"),
        ({"segment_ids": [1, 1]}, "twice"),
        ({"label_id": "7"}, "label_id"),
        ({"query_id": 0}, "query_id"),
        ({"labeller": 12}, "labeller"),
        ({"created": float("nan")}, "created"),
        ({"query": [1, 2]}, "query"),
        (
            {
                "query": {
                    "selector": "random",
                    "score": None,
                    "env_step": -1,
                    "answers_wanted": 1,
                    "created": 1.0,
                }
            },
            "env_step",
        ),  # fmt: skip
    ],
)
def test_a_bad_judgement_is_one_line_and_leaves_nothing(tmp_path, capsys, judgement, says):
    bad = _judgement(**judgement)
    if judgement.get("segment_ids") is None and "segment_ids" in judgement:
        bad.pop("segment_ids")
        says = "has no segment_ids"
    _refused(tmp_path, _export(tmp_path / "bad.zip", lines=[bad]), capsys, says)


def test_repeated_ids_and_a_query_shown_two_ways_are_refused(tmp_path, capsys):
    twice = [_judgement(1), _judgement(1)]
    _refused(tmp_path, _export(tmp_path / "a.zip", lines=twice), capsys, "repeats label_id")
    other = [_judgement(1), _judgement(2, segment_ids=[2, 1])]
    _refused(tmp_path, _export(tmp_path / "b.zip", lines=other), capsys, "other clips")


@pytest.mark.parametrize(
    ("segment", "says"),
    [
        (_segment(actions=np.zeros((4, 1), np.float32)), "one row per step"),
        (_segment(true_rewards=np.array([1.0, np.nan, 0, 0, 0])), "finite"),
        (_segment(env_step=np.array(-2)), "env_step"),
        (_segment(extra=np.zeros(3)), "holds"),
        (_segment(obs=np.array(["a"] * 5)), "not numbers"),
        (b"not a zip at all", "not an .npz"),
    ],
)
def test_a_bad_segment_is_one_line_and_leaves_nothing(tmp_path, capsys, segment, says):
    export = _export(tmp_path / "bad.zip", segments={1: _segment(), 2: segment})
    _refused(tmp_path, export, capsys, says)


def test_a_pickled_array_is_refused(tmp_path, capsys):
    buf = io.BytesIO()
    np.savez(buf, obs=np.array([object()] * 5, dtype=object), actions=np.zeros((5, 1)),
             true_rewards=np.ones(5), env_step=np.array(0))  # fmt: skip
    export = _export(tmp_path / "bad.zip", segments={1: _segment(), 2: buf.getvalue()})
    _refused(tmp_path, export, capsys, "segment 2")


def test_a_missing_segment_is_refused(tmp_path, capsys):
    _refused(
        tmp_path,
        _export(tmp_path / "bad.zip", segments={1: _segment()}),
        capsys,
        "no segments/2.npz",
    )


def test_a_small_file_that_expands_enormously_is_refused_unread(tmp_path, capsys):
    """A few hundred KB that would expand to 300 MB of judgements is refused by its declared
    size, before it is read."""
    export = _export(tmp_path / "bomb.zip", raw_lines=b"\n" * (300 * 1024 * 1024))
    assert export.stat().st_size < 2 * 1024 * 1024
    _refused(tmp_path, export, capsys, "uncompressed")


def test_an_existing_store_is_never_touched(tmp_path, capsys):
    run = tmp_path / "run"
    with Store(run) as store:
        store.set_meta("env_id", "Pendulum-v1")
    before = (run / "rlhp.sqlite").read_bytes()
    assert main(["import", str(_export(tmp_path / "ok.zip")), "--run-dir", str(run)]) == 2
    assert "already has a store" in capsys.readouterr().err
    assert (run / "rlhp.sqlite").read_bytes() == before


def test_a_damaged_compressed_member_is_one_line(tmp_path, capsys):
    """A segment whose compressed bytes are damaged (zlib cannot inflate them, or their CRC is
    wrong): one line, nothing behind. Found by benchmarks/fuzz_import.py."""
    export = _export(tmp_path / "ok.zip", segments={1: _segment(length=400), 2: _segment()})
    data = bytearray(export.read_bytes())
    with zipfile.ZipFile(export) as zf:
        info = zf.getinfo("segments/1.npz")
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for k in range(start + 5, start + min(info.compress_size, 60)):
        data[k] ^= 0xFF
    damaged = tmp_path / "damaged.zip"
    damaged.write_bytes(bytes(data))
    _refused(tmp_path, damaged, capsys, "segments/1.npz")
