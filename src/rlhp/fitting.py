"""Fitting: the reward ensemble learns from the store's labels; each fit is a new version."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rlhp.reward_model import PreferenceData, RewardModel
from rlhp.segments import Segment
from rlhp.store import Store


class RewardFitter:
    """Fits ``model`` on every usable label in ``store`` and publishes versions.

    Args:
        store: the run's store.
        model: the ensemble being fitted (owned by whoever runs the fitting).
        models_dir: where version snapshots are written (``reward-vNNNNN.pt``).
        val_fraction: held-out share of labels (paper: 1/e).
        norm_segments: recent segments whose steps set each member's normalisation.
    """

    def __init__(
        self,
        store: Store,
        model: RewardModel,
        models_dir: Path,
        val_fraction: float,
        norm_segments: int = 500,
    ) -> None:
        self.store = store
        self.model = model
        self.models_dir = Path(models_dir)
        self.val_fraction = val_fraction
        self.norm_segments = norm_segments
        self._pairs: list[tuple[Segment, Segment, str, int]] = []
        self._last_label = 0

    def dataset(self) -> PreferenceData | None:
        """All labels so far (new ones are read incrementally); ``None`` if none is usable."""
        new = self.store.labels(after_id=self._last_label)
        if new:
            ids = [i for lab in new for i in (lab.left_id, lab.right_id)]
            segs = self.store.get_segments(ids)
            for k, lab in enumerate(new):
                self._pairs.append((segs[2 * k], segs[2 * k + 1], lab.judgement, lab.query_id))
            self._last_label = new[-1].id
        try:
            return PreferenceData.build(self._pairs, self.val_fraction)
        except ValueError:
            return None

    @property
    def n_labels(self) -> int:
        return len(self._pairs)

    def labelled_segment_ids(self) -> set[int]:
        return {s.id for p in self._pairs for s in p[:2] if s.id is not None}

    def fit_and_publish(self, epochs: int, max_steps: int | None = None) -> dict | None:
        """One fit, the normalisation refreshed on recent behaviour, and a new version."""
        data = self.dataset()
        if data is None:
            return None
        result = self.model.fit(data, epochs, max_steps)
        recent = self.store.recent_segments(self.norm_segments)
        if recent:
            self.model.update_normalization(
                np.concatenate([s.obs for s in recent]), np.concatenate([s.actions for s in recent])
            )
        metrics = {
            "train_loss": result.train_loss,
            "val_loss": result.val_loss,
            "val_accuracy": result.val_accuracy,
            "l2": result.l2,
            "n_train": result.n_train,
            "n_val": result.n_val,
        }
        path = self.models_dir / f"reward-v{self.model.fits:05d}.pt"
        self.model.save(path)
        version = self.store.add_model_version(str(path.name), self.n_labels, metrics)
        return {"version": version, **metrics}


def reward_true_correlation(model: RewardModel, segments: list[Segment]) -> float:
    """Pearson correlation of predicted and true segment returns (NaN if undefined)."""
    if len(segments) < 3:
        return float("nan")
    pred = model.predicted_returns(segments)
    true = np.array([s.true_return for s in segments])
    if pred.std() == 0 or true.std() == 0:
        return float("nan")
    return float(np.corrcoef(pred, true)[0, 1])
