import numpy as np
import pytest

from rlhp.feedback.schedule import LabelSchedule
from rlhp.feedback.selection import (
    DisagreementSelector,
    InfoGainSelector,
    RandomSelector,
    candidate_pairs,
    member_preferences,
    select,
)


def test_disagreement_picks_the_most_disputed_pair():
    # Three members, four candidate pairs; pair 2 is where the members disagree most.
    p_left = np.array(
        [
            [0.9, 0.5, 0.95, 0.2],
            [0.9, 0.6, 0.05, 0.2],
            [0.9, 0.4, 0.50, 0.3],
        ]
    )
    chosen, scores = select(
        DisagreementSelector(), np.zeros((4, 2)), p_left, 2, np.random.default_rng(0)
    )
    assert chosen[0] == 2
    assert scores[0] == pytest.approx(p_left[:, 2].var())


def test_info_gain_prefers_disagreement_over_shared_uncertainty():
    # Pair 0: every member says 0.5 (uncertain but agreeing: no information about the model).
    # Pair 1: members are confident and contradict each other (maximal mutual information).
    p_left = np.array([[0.5, 0.99], [0.5, 0.01]])
    chosen, _ = select(InfoGainSelector(), np.zeros((2, 2)), p_left, 1, np.random.default_rng(0))
    assert chosen[0] == 1


def test_random_selector_ignores_the_ensemble():
    rng = np.random.default_rng(0)
    picks = {int(select(RandomSelector(), np.zeros((5, 2)), None, 1, rng)[0][0]) for _ in range(50)}
    assert len(picks) > 2


def test_member_preferences_from_returns():
    returns = np.array([[0.0, 1.0, 2.0], [2.0, 1.0, 0.0]])
    p = member_preferences(returns, np.array([[2, 0]]))
    assert p[0, 0] == pytest.approx(1 / (1 + np.exp(-2.0)))
    assert p[1, 0] == pytest.approx(1 / (1 + np.exp(2.0)))


def test_candidate_pairs_are_distinct_and_bounded():
    rng = np.random.default_rng(0)
    pairs = candidate_pairs(5, 100, rng)
    assert len(pairs) == 10  # all 5·4/2 pairs, no more
    assert all(i != j for i, j in pairs)
    assert len({tuple(sorted(p)) for p in pairs}) == 10


def test_schedule_front_loads_a_quarter_then_decays():
    s = LabelSchedule(total_labels=700, total_steps=1_000_000, initial_fraction=0.25, c=2e6)
    assert s.due(0) == 175
    assert s.due(1_000_000) == 700
    assert s.due(10**9) == 700  # never above the budget
    dues = [s.due(t) for t in range(0, 1_000_001, 50_000)]
    assert dues == sorted(dues)
    first_half = s.due(500_000) - s.due(0)
    second_half = s.due(1_000_000) - s.due(500_000)
    assert first_half > second_half  # rate proportional to c / (T + c) decays


def test_schedule_rejects_nonsense():
    with pytest.raises(ValueError):
        LabelSchedule(total_labels=10, total_steps=0)
    with pytest.raises(ValueError):
        LabelSchedule(total_labels=10, total_steps=10, initial_fraction=1.5)
