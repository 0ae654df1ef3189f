"""Asking: choose pairs from the recent segments and put them to the teacher (paper §2.2.4)."""

from __future__ import annotations

import numpy as np

from rlhp.reward import RewardModel
from rlhp.selection import RandomSelector, Selector, candidate_pairs, member_preferences, select
from rlhp.store import Store
from rlhp.teachers import Teacher


class QueryMaker:
    """Draws ``candidate_factor`` × more candidate pairs than asked and keeps the best.

    Args:
        store: the run's store (the recent-segment pool and where queries are recorded).
        selector: scores candidates (disagreement, info gain, random).
        candidate_factor: candidates per query asked (paper: ~10×).
        pool_size: how many of the most recent segments pairs are drawn from.
        rng: the query maker's own random generator.
    """

    def __init__(
        self,
        store: Store,
        selector: Selector,
        candidate_factor: int,
        pool_size: int,
        rng: np.random.Generator,
    ) -> None:
        self.store = store
        self.selector = selector
        self.candidate_factor = candidate_factor
        self.pool_size = pool_size
        self.rng = rng

    def make_queries(self, n: int, model: RewardModel | None, env_step: int) -> list[int]:
        """Record up to ``n`` new queries; returns their ids."""
        if n <= 0:
            return []
        pool = self.store.recent_segments(self.pool_size)
        pairs = candidate_pairs(len(pool), n * self.candidate_factor, self.rng)
        if len(pairs) == 0:
            return []
        p_left = None
        selector = self.selector
        if selector.needs_ensemble and model is not None and model.fits > 0:
            p_left = member_preferences(model.member_returns(pool), pairs)
        if selector.needs_ensemble and p_left is None:
            # No fitted ensemble yet (the first labels, from the random policy): ask at random.
            selector = RandomSelector()
        chosen, scores = select(selector, pairs, p_left, n, self.rng)
        groups = [(pool[i].id, pool[j].id) for i, j in pairs[chosen]]
        return self.store.add_queries(groups, scores, selector.name, env_step)


def answer_pending(store: Store, teacher: Teacher) -> int:
    """Let a synthetic or scripted teacher answer every pending query; returns how many."""
    n = 0
    for q in store.pending_queries():
        segments = store.get_segments(q.segment_ids)
        store.add_label(q.id, teacher.judge(segments), teacher.name)
        n += 1
    return n
