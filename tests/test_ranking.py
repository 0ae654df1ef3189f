"""Rankings of K clips (issue 12): K-way selection, the loss over a whole ordering, a run."""

from __future__ import annotations

import math
import sqlite3

import numpy as np
import pytest
import torch

from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.core.judgements import Judgement
from rlhp.core.segments import Segment
from rlhp.feedback.selection import (
    DisagreementSelector,
    candidate_groups,
    candidate_pairs,
    group_scores,
)
from rlhp.feedback.teachers import SIMULATED_TEACHERS, SimulatedTeacher
from rlhp.loop.run import train
from rlhp.reward.losses import preference_loss


def _segments(returns):
    """One-step segments whose true returns are ``returns``."""
    return [Segment(obs=np.zeros((1, 2), np.float32), actions=np.zeros((1, 1), np.float32),
                    true_rewards=np.array([r], np.float32)) for r in returns]  # fmt: skip


def _teacher(name, seed=0):
    return SimulatedTeacher(name=name, rng=np.random.default_rng(seed), **SIMULATED_TEACHERS[name])


def test_a_stochastic_teacher_ranks_by_plackett_luce():
    teacher = _teacher("stoc")  # β = 1
    returns = [1.0, 3.0, 0.0, 2.0]
    firsts, orders = [], []
    for _ in range(4000):
        j = teacher.judge(_segments(returns))
        orders.append(tuple(p for tier in j.tiers for p in tier))
        firsts.append(orders[-1][0])
    # P(best first) = e³ / (e³ + e² + e¹ + e⁰) = 0.6439; P(exact order 1, 3, 0, 2), the product
    # of the sequential choices: 0.6439 · e²/(e²+e+1) · e/(e+1) = 0.6439 · 0.6652 · 0.7311.
    assert np.mean(np.array(firsts) == 1) == pytest.approx(0.6439, abs=0.025)
    assert np.mean([o == (1, 3, 0, 2) for o in orders]) == pytest.approx(0.3131, abs=0.025)
    # For two segments it is the pairs' rule: P(left) = σ(β (R_left − R_right)).
    pair = [teacher._rank(_segments([1.0, 0.0])).tiers[0][0] for _ in range(3000)]
    assert np.mean(np.array(pair) == 0) == pytest.approx(1 / (1 + math.exp(-1)), abs=0.03)


def test_mistakes_random_answers_ties_and_skips_in_rankings():
    returns = [1.0, 3.0, 0.0, 2.0]
    truth = ((1,), (3,), (0,), (2,))
    mistake = _teacher("mistake")  # ε = 0.1: a random order with probability 0.2
    right = np.mean([mistake.judge(_segments(returns)).tiers == truth for _ in range(4000)])
    assert right == pytest.approx(0.8 + 0.2 / 24, abs=0.025)
    random = _teacher("random")  # ε = 0.5: always a random order, every one alike
    counts = {}
    for _ in range(4800):
        order = random.judge(_segments(returns)).tiers
        counts[order] = counts.get(order, 0) + 1
    assert len(counts) == 24 and min(counts.values()) > 120 and max(counts.values()) < 285
    # equal: neighbours within 10% of the mean |segment return| share a tier.
    equal = _teacher("equal")
    assert equal.judge(_segments([1.0, 1.05, 3.0, 2.0])).tiers == ((2,), (3,), (0, 1))
    # skip: no segment above 10% of the typical return, "can't tell".
    skip = _teacher("skip")
    skip.judge(_segments([10.0, 8.0, 9.0]))  # sets the typical |return| near 9
    assert skip.judge(_segments([0.1, 0.2, 0.3])).incomparable


def test_the_loss_of_a_ranking_is_the_mean_over_the_pairs_it_orders_by_hand():
    """Returns R̂ = (1.0, 0.0, 2.0) for positions 0, 1, 2 and the ranking 2 ≻ 0 ≻ 1: the pairs
    (0, 1, μ=1), (0, 2, μ=0), (1, 2, μ=0); with ε = 0.1, P = 0.9 σ(z) + 0.05 for each."""
    judgement = Judgement.ranking([[2], [0], [1]], n=3)
    pairs = judgement.pairs()
    assert sorted(pairs) == [(0, 1, 1.0), (0, 2, 0.0), (1, 2, 0.0)]
    returns = [1.0, 0.0, 2.0]
    left = torch.tensor([returns[i] for i, _, _ in pairs])
    right = torch.tensor([returns[j] for _, j, _ in pairs])
    mu = torch.tensor([m for _, _, m in pairs])
    loss = float(preference_loss(left, right, mu, 0.1))

    def p(z: float) -> float:
        return 0.9 / (1 + math.exp(-z)) + 0.05

    # 0 ≻ 1: z = 1, μ = 1; 2 ≻ 0: z(0, 2) = −1, μ = 0; 2 ≻ 1: z(1, 2) = −2, μ = 0.
    by_hand = -(math.log(p(1.0)) + math.log(1 - p(-1.0)) + math.log(1 - p(-2.0))) / 3
    assert loss == pytest.approx(by_hand, rel=1e-6)
    # A tie inside the ranking is the paper's μ = 1/2 for that pair.
    tied = Judgement.ranking([[0, 2], [1]], n=3).pairs()
    assert (0, 2, 0.5) in tied


def test_candidate_groups_are_distinct_sets_and_pairs_stay_pairs():
    rng = np.random.default_rng(0)
    groups = candidate_groups(10, 50, 4, rng)
    assert groups.shape == (50, 4)
    assert all(len(set(g)) == 4 for g in groups.tolist())
    assert len({tuple(sorted(g)) for g in groups.tolist()}) == 50
    assert len(candidate_groups(5, 100, 4, rng)) == 5  # C(5, 4): no more exist
    a = candidate_groups(10, 20, 2, np.random.default_rng(3))
    np.testing.assert_array_equal(a, candidate_pairs(10, 20, np.random.default_rng(3)))


def test_a_group_scores_the_mean_disagreement_of_its_pairs_by_hand():
    # Two members; segment returns per member. Member disagreement on pair (i, j) is the
    # variance over members of σ(R_i − R_j).
    returns = np.array([[0.0, 1.0, 2.0, 0.0], [0.0, -1.0, 2.0, 3.0]])
    groups = np.array([[0, 1, 2], [0, 2, 3]])

    def var(i, j):
        p = 1 / (1 + np.exp(-(returns[:, i] - returns[:, j])))
        return p.var()

    scores = group_scores(DisagreementSelector(), groups, returns, np.random.default_rng(0))
    expected = [
        (var(0, 1) + var(0, 2) + var(1, 2)) / 3,
        (var(0, 2) + var(0, 3) + var(2, 3)) / 3,
    ]
    np.testing.assert_allclose(scores, expected, atol=1e-9)


def test_a_run_that_ranks_four_clips_stores_rankings_and_learns_from_them(tmp_path):
    cfg = TrainConfig(env_id="Pendulum-v1", steps=4_000, labels=24, sync=True, progress=False,
                      tensorboard=False, eval_every=100_000, final_eval_episodes=1,
                      clips_per_query=4, run_dir=str(tmp_path / "r"))  # fmt: skip
    cfg.fit.pretrain_epochs = 20
    summary = train(cfg)
    assert summary["labels_used"] == 24
    con = sqlite3.connect(tmp_path / "r" / "rlhp.sqlite")
    try:
        sizes = {n for (n,) in con.execute("SELECT COUNT(*) FROM query_segments GROUP BY query_id")}
        tiers = [Judgement.from_json(t) for (t,) in con.execute("SELECT tiers FROM labels")]
        selectors = {s for (s,) in con.execute("SELECT selector FROM queries")}
    finally:
        con.close()
    assert sizes == {4}
    assert all(j.n == 4 and len(j.pairs()) == 6 for j in tiers)  # the oracle ranks all four
    assert selectors == {"random", "disagreement"}  # disagreement once the ensemble is fitted
    # The ranking's pairs taught r̂ the order of held-out segments better than chance.
    assert summary["reward_true_correlation"] > 0.3


def test_ranking_options_are_checked():
    with pytest.raises(RlhpError, match="2 to 6"):
        TrainConfig(clips_per_query=7).validate()
    TrainConfig(clips_per_query=3, teacher="human").validate()  # the page ranks
    TrainConfig(clips_per_query=3, teacher="stoc").validate()  # every simulated teacher ranks
    with pytest.raises(RlhpError, match="judges pairs only; teachers that rank: human, oracle"):
        TrainConfig(clips_per_query=3, teacher="python:m.py:judge").validate()
    with pytest.raises(RlhpError, match="several labellers"):
        TrainConfig(answers_per_query=2).validate()
    TrainConfig(answers_per_query=2, teacher="human").validate()
