"""The layout of a run directory, in one place.

``rlhp.sqlite`` (segments, queries, labels, model versions), ``config.json``, ``models/``
(reward-model versions), ``checkpoints/`` (policy, normaliser, reward model and run state),
``evaluations.csv`` and ``progress.jsonl`` (curves), ``tb/`` (TensorBoard), ``logs/`` (worker
tracebacks) and, once the run has finished, ``summary.json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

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
    def tensorboard(self) -> Path:
        return self.root / "tb"

    @property
    def summary(self) -> Path:
        return self.root / "summary.json"

    def log(self, worker: str) -> Path:
        """Where a worker process writes its traceback if it raises."""
        return self.root / "logs" / f"{worker}.log"

    def is_run(self) -> bool:
        return self.db.exists()
