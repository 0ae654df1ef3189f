"""How far each labeller can be trusted: a per-labeller error rate in the preference likelihood.

The paper's likelihood assumes one teacher who answers uniformly at random 10% of the time
(§2.2.3): ``P = (1 − ε) σ(R̂¹ − R̂²) + ε/2``, ε = 0.1. With several labellers rlhp gives each its
own ε_l, estimated by expectation–maximisation against the reward model, which all labellers'
answers fitted: an answer the model finds unlikely was, with posterior probability

    r = (ε_l / 2) / ((1 − ε_l) · p + ε_l / 2)        (p: the model's probability of that answer)

given at random, and ε_l is the (prior-smoothed) mean of r over the labeller's answers. A
labeller whose answers agree with the others' (through the model) gets ε_l near the base rate;
one who answers at random gets ε_l near 1, and since then P ≈ 1/2 whatever r̂ does, their answers
stop moving r̂: the weighting is the likelihood itself. With one labeller nothing changes (the
paper's ε for everyone).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

# Prior on every ε_l: Beta(a, b) with mean a / (a + b) = 0.1 (the paper's base rate), worth
# ten answers, so that a labeller with few answers starts near the base rate.
PRIOR_WEIGHT = 10.0
PRIOR_A, PRIOR_B = 1.0, 9.0
EM_ITERATIONS = 50
# ε is kept inside (0, 1): at 1 the likelihood no longer depends on r̂ at all.
MAX_ERROR_RATE = 0.99


@dataclass(frozen=True)
class LabellerReliability:
    """One labeller's standing: how many pair answers, how often the model agrees with them, and
    their estimated error rate ε (the chance an answer is given at random)."""

    labeller: str
    answers: int
    agreement: float
    error_rate: float

    def to_json(self) -> dict:
        """A JSON object; an agreement or error rate that cannot be measured (a labeller whose
        answers in the fit were all "equal") is null, which JSON can carry, not NaN."""
        return {
            "labeller": self.labeller,
            "answers": self.answers,
            "agreement": _finite(self.agreement),
            "error_rate": _finite(self.error_rate),
        }


def _finite(x: Any) -> float | None:
    """``x`` rounded for the records, or ``None`` where it is no finite number."""
    try:
        value = float(x)
    except (TypeError, ValueError):
        return None
    return round(value, 4) if math.isfinite(value) else None


def estimate_error_rates(
    p_answer: np.ndarray,
    labeller: np.ndarray,
    n_labellers: int,
    prior: tuple[float, float] = (PRIOR_A, PRIOR_B),
    iterations: int = EM_ITERATIONS,
) -> np.ndarray:
    """ε per labeller by EM, from the model's probability ``p_answer`` of each given answer
    (decided answers only: μ ∈ {0, 1}) and the index of who gave it."""
    a, b = prior
    eps = np.full(n_labellers, a / (a + b))
    counts = np.bincount(labeller, minlength=n_labellers).astype(np.float64)
    p = np.clip(np.asarray(p_answer, dtype=np.float64), 1e-6, 1 - 1e-6)
    for _ in range(iterations):
        e = eps[labeller]
        random = (e / 2) / ((1 - e) * p + e / 2)
        eps = (np.bincount(labeller, weights=random, minlength=n_labellers) + a) / (counts + a + b)
    return np.minimum(eps, MAX_ERROR_RATE)


def labeller_reliability(
    names: Sequence[str], p_answer: np.ndarray, labeller: np.ndarray, base_rate: float = 0.1
) -> list[LabellerReliability]:
    """Every labeller's answers, agreement with the model and estimated error rate (the prior
    centred on ``base_rate``, worth ten answers)."""
    prior = (PRIOR_WEIGHT * base_rate, PRIOR_WEIGHT * (1 - base_rate))
    eps = estimate_error_rates(p_answer, labeller, len(names), prior)
    out = []
    for k, name in enumerate(names):
        mine = labeller == k
        agree = float(np.mean(p_answer[mine] > 0.5)) if mine.any() else float("nan")
        out.append(LabellerReliability(name, int(mine.sum()), agree, float(eps[k])))
    return out


def labeller_table(store: Any, latest: dict[str, Any] | None) -> list[dict[str, Any]]:
    """Each labeller's labels, and their reliability as the newest reward version measured it."""
    measured = {}
    if latest is not None:
        measured = {r["labeller"]: r for r in latest["metrics"].get("labellers", [])}
    rows = []
    for name, n in store.labels_per_labeller().items():
        m = measured.get(name, {})
        # Stores written before NaN was kept out of the records may still hold it.
        rows.append({"labeller": name, "labels": n, "agreement": _finite(m.get("agreement")),
                     "error_rate": _finite(m.get("error_rate"))})  # fmt: skip
    return rows
