"""Reward-model versions: each fit is published as a file named in the store; others follow."""

from __future__ import annotations

from pathlib import Path

from rlhp.reward.model import RewardModel
from rlhp.store import Store


class ModelFollower:
    """Keeps a local :class:`RewardModel` at the newest published version."""

    def __init__(self, store: Store, model: RewardModel, models_dir: Path) -> None:
        self.store = store
        self.model = model
        self.models_dir = Path(models_dir)
        self.version = 0

    def refresh(self) -> bool:
        """Load a newer version if there is one; returns whether it did."""
        latest = self.store.latest_model()
        if latest is None or latest["version"] <= self.version:
            return False
        self.model.load(self.models_dir / latest["path"])
        self.version = latest["version"]
        return True
