"""A short real run must beat the random policy on the true reward."""

import csv
import json

import pytest

from rlhp.config import TrainConfig
from rlhp.loop.run import train


@pytest.mark.slow
def test_short_run_beats_random_on_true_reward(tmp_path):
    cfg = TrainConfig(
        env_id="HalfCheetah-v5",
        steps=20_000,
        labels=100,
        seed=0,
        sync=True,
        run_dir=str(tmp_path / "hc"),
        eval_every=5_000,
        progress=False,
    )
    summary = train(cfg)
    assert summary["env_steps"] <= 20_000
    assert summary["labels_used"] <= 100
    # Learning from the oracle's judgements alone (the agent never sees the true reward) the
    # cheetah must run forward, well past what random actions achieve.
    assert summary["true_return"] > summary["random_return"] + 150, summary
    rows = list(csv.DictReader((tmp_path / "hc" / "evaluations.csv").read_text().splitlines()))
    assert int(rows[-1]["env_steps"]) == summary["env_steps"]
    assert json.loads((tmp_path / "hc" / "summary.json").read_text()) == summary
