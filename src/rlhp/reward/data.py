"""Labelled pairs as the stacked arrays the reward fitting trains on."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rlhp.segments import Segment

# One pairwise target: (segment σ¹, segment σ², μ₁ = P[σ¹ ≻ σ²] in the answer, query id).
# Paper §2.2.3: μ is a distribution over {1, 2}; "equal" is μ = (½, ½).
PairTarget = tuple[Segment, Segment, float, int]


@dataclass
class PreferenceData:
    """Pairwise targets as stacked arrays (all segments of a run have one length)."""

    obs_left: np.ndarray
    act_left: np.ndarray
    obs_right: np.ndarray
    act_right: np.ndarray
    mu_left: np.ndarray
    true_left: np.ndarray
    true_right: np.ndarray
    is_val: np.ndarray

    @classmethod
    def build(cls, pairs: Sequence[PairTarget], val_fraction: float) -> PreferenceData:
        """Stack pairwise targets (from :meth:`rlhp.feedback.Judgement.pairs`).

        Each target's train/validation assignment is a fixed function of its query id, so it
        never changes between fits or processes (no validation label ever leaks into training),
        and all the pairs of one ranking fall on the same side.
        """
        if not pairs:
            raise ValueError("no usable labels")

        def stack(idx: int, attr: str) -> np.ndarray:
            return np.stack([getattr(p[idx], attr) for p in pairs])

        qid = np.array([p[3] for p in pairs], dtype=np.uint64)
        # A multiplicative hash of the query id, uniform in [0, 1).
        u = ((qid * np.uint64(2654435761)) % np.uint64(2**32)).astype(np.float64) / 2**32
        return cls(
            obs_left=stack(0, "obs"),
            act_left=stack(0, "actions"),
            obs_right=stack(1, "obs"),
            act_right=stack(1, "actions"),
            mu_left=np.array([p[2] for p in pairs], dtype=np.float32),
            true_left=np.array([p[0].true_return for p in pairs], dtype=np.float32),
            true_right=np.array([p[1].true_return for p in pairs], dtype=np.float32),
            is_val=u < val_fraction,
        )

    def __len__(self) -> int:
        return len(self.mu_left)
