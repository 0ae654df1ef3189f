"""A short real run must beat the random policy on the true reward."""

import csv
import json

from rlhp.config import TrainConfig
from rlhp.training import train


def test_short_run_beats_random_on_true_reward(tmp_path):
    cfg = TrainConfig(
        env_id="InvertedPendulum-v5", steps=30_000, labels=120, seed=0,
        run_dir=str(tmp_path / "ip"), eval_every=10_000, progress=False,
    )
    summary = train(cfg)
    assert summary["env_steps"] <= 30_000
    assert summary["labels_used"] <= 120
    # The random policy keeps the pole up for a handful of steps; learning from the oracle's
    # judgements alone (the agent never sees the true reward) must do far better.
    assert summary["true_return"] > summary["random_return"] + 50, summary
    rows = list(csv.DictReader(open(tmp_path / "ip" / "evaluations.csv")))
    assert int(rows[-1]["env_steps"]) == summary["env_steps"]
    assert json.loads((tmp_path / "ip" / "summary.json").read_text()) == summary
