"""Atomic writes: readers see the old file or the new one, and writers at once do not collide."""

from __future__ import annotations

import threading
from pathlib import Path

from rlhp.core.durable import atomic_write_text


def test_writers_at_once_each_replace_the_file_whole(tmp_path: Path) -> None:
    path = tmp_path / "config.json"
    texts = [f"writer {k} " * 200 for k in range(8)]
    errors: list[BaseException] = []
    start = threading.Barrier(len(texts))

    def write(text: str) -> None:
        start.wait()
        try:
            for _ in range(40):
                atomic_write_text(path, text)
        except BaseException as exc:  # noqa: BLE001 (collected for the assertion)
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(t,)) for t in texts]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors[:3]
    assert path.read_text() in texts
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json"], "no temporary left"
