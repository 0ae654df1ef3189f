"""The label schedule: how many labels should have been asked for by env step T (paper A.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LabelSchedule:
    """A first fraction of the budget from the random initial policy, then a decaying rate.

    Paper A.1: "25% of our comparisons from a randomly initialized policy network at the
    beginning of training", then a rate "roughly proportional to 2·10⁶/(T + 2·10⁶)". Integrating
    that rate gives ``c · ln(1 + T/c)``, scaled so the whole budget is used exactly at the last
    step: ``due(T) = n₀ + (N − n₀) · ln(1 + T/c) / ln(1 + T_total/c)``.

    ``kind="uniform"`` spreads the labels after the first ones evenly over the run instead,
    ``due(T) = n₀ + (N − n₀) · T / T_total``: with asking in rounds, equal batches every round
    (PEBBLE's feedback schedule).
    """

    total_labels: int
    total_steps: int
    initial_fraction: float = 0.25
    c: float = 2e6
    kind: str = "paper"

    def __post_init__(self) -> None:
        if self.total_labels < 0 or self.total_steps <= 0 or self.c <= 0:
            raise ValueError(f"invalid schedule {self}")
        if self.kind not in ("paper", "uniform"):
            raise ValueError(f"unknown schedule kind {self.kind!r}")
        if not 0.0 <= self.initial_fraction <= 1.0:
            raise ValueError(f"initial_fraction must be in [0, 1], got {self.initial_fraction}")

    @property
    def initial(self) -> int:
        return min(self.total_labels, round(self.total_labels * self.initial_fraction))

    def due(self, step: int) -> int:
        """Labels that should exist by env step ``step`` (never more than the budget)."""
        n0 = self.initial
        if step <= 0:
            return n0
        if self.kind == "uniform":
            frac = min(step, self.total_steps) / self.total_steps
        else:
            frac = math.log1p(min(step, self.total_steps) / self.c) / math.log1p(
                self.total_steps / self.c
            )
        return min(self.total_labels, n0 + math.floor((self.total_labels - n0) * frac + 1e-9))
