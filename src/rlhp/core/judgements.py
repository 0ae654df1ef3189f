"""Feedback: what a teacher answers about the segments of one query.

The paper asks about two segments at a time (§2.2.3): the teacher says which one is better, that
both are equally good, or that they cannot be compared. A :class:`Judgement` generalises that to a
query over ``n ≥ 2`` segments as an ordering of their positions into tiers, best tier first, with
the segments in one tier judged equal. The two-clip answers are its ``n = 2`` cases; the reward
fitting sees every judgement as the pairs it orders (:meth:`Judgement.pairs`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

# The answers to a two-clip query, as the web page and a user's teacher function name them.
TWO_CLIP_ANSWERS = ("left", "right", "equal", "incomparable")

_TWO_CLIP_TIERS: dict[str, tuple[tuple[int, ...], ...]] = {
    "left": ((0,), (1,)),
    "right": ((1,), (0,)),
    "equal": ((0, 1),),
    "incomparable": (),
}


@dataclass(frozen=True)
class Judgement:
    """A teacher's judgement of the ``n`` segments shown in one query.

    Args:
        n: how many segments the query showed (positions ``0 … n−1``, in the order shown).
        tiers: the positions in tiers, best first; positions in one tier are judged equal.
            Every position appears exactly once. Empty means "can't tell" (:attr:`incomparable`).

    For two segments (paper §2.2.3) "left" is ``((0,), (1,))``, "right" ``((1,), (0,))``,
    "equal" ``((0, 1),)`` and "incomparable" ``()``. Positions inside a tier are kept sorted, so
    two judgements that order the segments alike compare equal.

    Example::

        Judgement.ranking([[2], [0, 3], [1]], n=4).pairs()
        # [(0, 1, 1.0), (0, 2, 0.0), (0, 3, 0.5), (1, 2, 0.0), (1, 3, 0.0), (2, 3, 1.0)]
    """

    n: int
    tiers: tuple[tuple[int, ...], ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 2:
            raise ValueError(f"a judgement is over at least 2 segments, got n={self.n!r}")
        tiers = tuple(tuple(sorted(_position(p, self.n) for p in tier)) for tier in self.tiers)
        if any(not tier for tier in tiers):
            raise ValueError("a tier of a ranking cannot be empty")
        seen = [p for tier in tiers for p in tier]
        if len(seen) != len(set(seen)):
            raise ValueError(f"a position appears more than once in {_show(tiers)}")
        if tiers and len(seen) != self.n:
            missing = sorted(set(range(self.n)) - set(seen))
            raise ValueError(f"a ranking of {self.n} segments must place all; missing {missing}")
        object.__setattr__(self, "tiers", tiers)

    # -- constructors -------------------------------------------------------------------------

    @classmethod
    def from_answer(cls, name: str) -> Judgement:
        """A two-clip answer: ``"left"``, ``"right"``, ``"equal"`` or ``"incomparable"``."""
        if not isinstance(name, str) or name not in _TWO_CLIP_TIERS:
            raise ValueError(
                f"a two-clip answer is one of {', '.join(TWO_CLIP_ANSWERS)}, got {name!r}"
            )
        return cls(2, _TWO_CLIP_TIERS[name])

    @classmethod
    def ranking(cls, tiers: Iterable[Iterable[int]], n: int) -> Judgement:
        """A ranking of all ``n`` positions into tiers, best first; raises ValueError if invalid.

        An empty ``tiers`` is not a ranking: use :meth:`cannot_tell` for "can't tell".
        """
        as_tuples = tuple(tuple(tier) for tier in tiers)
        if not as_tuples:
            raise ValueError("a ranking needs at least one tier (use cannot_tell for none)")
        return cls(n, as_tuples)

    @classmethod
    def cannot_tell(cls, n: int = 2) -> Judgement:
        """The teacher cannot compare the ``n`` segments ("incomparable")."""
        return cls(n, ())

    # -- views --------------------------------------------------------------------------------

    @property
    def incomparable(self) -> bool:
        """True for "can't tell": the paper drops such answers from fitting (§2.2.3)."""
        return not self.tiers

    @property
    def answer(self) -> str | None:
        """The two-clip name of this judgement, or ``None`` if it is over more than two."""
        if self.n != 2:
            return None
        for name, tiers in _TWO_CLIP_TIERS.items():
            if tiers == self.tiers:
                return name
        raise AssertionError(f"unreachable: {self.tiers}")  # every 2-position judgement is named

    def pairs(self) -> list[tuple[int, int, float]]:
        """The pairwise targets ``(i, j, μ_i)`` for all positions ``i < j`` this judgement orders.

        Paper §2.2.3: μ is a distribution over {1, 2}; μ_i is the mass on segment ``i``: 1.0 if
        ``i``'s tier is better, 0.0 if worse, 0.5 if both are in one tier (equal is the uniform
        μ). "Incomparable" orders nothing and gives ``[]`` (not used for fitting). Pairs come in
        ascending ``i``, then ``j``; a two-clip judgement gives the one pair ``(0, 1, μ_left)``.
        """
        if self.incomparable:
            return []
        tier_of = {p: k for k, tier in enumerate(self.tiers) for p in tier}
        out = []
        for i in range(self.n):
            for j in range(i + 1, self.n):
                a, b = tier_of[i], tier_of[j]
                out.append((i, j, 1.0 if a < b else 0.0 if a > b else 0.5))
        return out

    def __str__(self) -> str:
        return self.answer or _show(self.tiers)

    # -- JSON (what the store keeps) ------------------------------------------------------------

    def to_json(self) -> str:
        """``{"n": 2, "tiers": [[0], [1]]}``; :meth:`from_json` reads it back."""
        return json.dumps(
            {"n": self.n, "tiers": [list(t) for t in self.tiers]}, separators=(",", ":")
        )

    @classmethod
    def from_json(cls, text: str) -> Judgement:
        """Read what :meth:`to_json` wrote; raises ValueError for anything else."""
        try:
            data = json.loads(text)
        except (TypeError, ValueError):
            raise ValueError(f"a judgement must be JSON, got {text!r}") from None
        if not isinstance(data, dict) or set(data) != {"n", "tiers"}:
            raise ValueError(f'a judgement is {{"n": …, "tiers": […]}}, got {text!r}')
        tiers = data["tiers"]
        if not isinstance(tiers, list) or not all(isinstance(t, list) for t in tiers):
            raise ValueError(f"a judgement's tiers are a list of lists, got {tiers!r}")
        return cls(data["n"], tuple(tuple(t) for t in tiers))


def _position(p: object, n: int) -> int:
    if isinstance(p, bool) or not isinstance(p, int) or not 0 <= p < n:
        raise ValueError(f"a position of a query over {n} segments is 0…{n - 1}, got {p!r}")
    return p


def _show(tiers: Sequence[Sequence[int]]) -> str:
    """``2 > 0 = 3 > 1``: best first, ``=`` inside a tier."""
    return " > ".join(" = ".join(str(p) for p in tier) for tier in tiers) or "incomparable"


# Auto-labels that demonstrations give (rlhp.feedback.demos): who gave them, and where their ids
# start (apart from every stored query's).
# Labeller name of the auto-labelled demonstration pairs (in the fit, never in the store).
DEMO_LABELLER = "demonstration"
# Query ids of those pairs (for the train/validation split) start here, above any real id.
DEMO_QUERY_BASE = 2**62
