"""Many labellers (issue 12): each one's error rate estimated and used in the likelihood."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.core.judgements import Judgement
from rlhp.envs.presets import get_preset
from rlhp.feedback.queries import answer_pending
from rlhp.feedback.teachers import make_teacher
from rlhp.reward import make_reward_model
from rlhp.reward.config import RewardFitConfig
from rlhp.reward.fitting import RewardFitter
from rlhp.reward.losses import preference_loss
from rlhp.reward.reliability import estimate_error_rates, labeller_reliability
from rlhp.store import Store
from segment_helpers import step_segment


def _answers(rng, p_true, error_rate):
    """A labeller who answers at random with probability ``error_rate``, else as p_true says."""
    random = rng.random(len(p_true)) < error_rate
    follows = rng.random(len(p_true)) < p_true
    coin = rng.random(len(p_true)) < 0.5
    return np.where(random, coin, follows)  # True: "left"


def test_em_recovers_a_random_labellers_error_rate_on_synthetic_data():
    rng = np.random.default_rng(0)
    n = 600
    diff = rng.normal(0, 3, size=n)  # true return differences of the pairs shown
    p_true = 1 / (1 + np.exp(-diff))
    truth = {"ann": 0.1, "bob": 0.1, "eve": 1.0}  # eve answers at random
    p_answer, who = [], []
    for k, eps in enumerate(truth.values()):
        left = _answers(rng, p_true, eps)
        p_answer.append(np.where(left, p_true, 1 - p_true))
        who.append(np.full(n, k))
    p_answer, who = np.concatenate(p_answer), np.concatenate(who)
    est = estimate_error_rates(p_answer, who, 3)
    assert est[0] == pytest.approx(0.1, abs=0.06) and est[1] == pytest.approx(0.1, abs=0.06)
    assert est[2] > 0.85
    rel = labeller_reliability(list(truth), p_answer, who)
    assert [r.labeller for r in rel] == ["ann", "bob", "eve"]
    assert rel[2].agreement == pytest.approx(0.5, abs=0.06) and rel[0].agreement > 0.75
    assert rel[0].answers == n


def test_one_error_rate_per_target_is_the_papers_loss_when_all_are_equal():
    rng = np.random.default_rng(1)
    rl, rr = torch.tensor(rng.normal(size=50)), torch.tensor(rng.normal(size=50))
    mu = torch.tensor(rng.integers(0, 2, 50).astype(float))
    scalar = preference_loss(rl, rr, mu, 0.1)
    per_target = preference_loss(rl, rr, mu, torch.full((50,), 0.1, dtype=torch.float64))
    assert float(per_target) == pytest.approx(float(scalar), rel=1e-6)
    # At ε → 1 an answer says nothing: the loss no longer depends on r̂.
    rl.requires_grad_(True)
    preference_loss(rl, rr, mu, torch.full((50,), 0.999999, dtype=torch.float64)).backward()
    assert rl.grad is not None and float(rl.grad.abs().max()) < 1e-5


def _random_pendulum_segments():
    """60 segments of 20 random steps of Pendulum, and the (closed) env for its spaces."""
    env = get_preset("Pendulum-v1").make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    segments = [step_segment(env, 20, env_step=20 * k) for k in range(60)]
    env.close()
    return env, segments


@pytest.mark.slow
def test_the_fitter_finds_the_labeller_who_answers_at_random(tmp_path):
    env, segments = _random_pendulum_segments()
    rng = np.random.default_rng(2)
    with Store(tmp_path) as store:
        ids = store.add_segments(segments)
        by_id = dict(zip(ids, segments, strict=True))
        pairs = [tuple(rng.choice(ids, 2, replace=False)) for _ in range(300)]
        queries = store.add_queries(pairs, None, "random", 0)
        for q, (a, b) in zip(queries, pairs, strict=True):
            left_better = by_id[a].true_return > by_id[b].true_return
            name = ("ann", "bob", "eve")[q % 3]
            if name == "eve":
                left_better = rng.random() < 0.5
            store.add_label(q, Judgement.from_answer("left" if left_better else "right"), name)
        model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
        fitter = RewardFitter(store, model, tmp_path / "models", 0.4)
        (tmp_path / "models").mkdir()
        fitter.fit_and_publish(epochs=40, max_steps=400)
        fitter.fit_and_publish(epochs=40, max_steps=400)  # now with each labeller's own ε
        rates = fitter.error_rates
        # The model, fitted on everyone, is not sharp enough to put eve at 1 (EM on the true
        # probabilities does, above); she stands out by several times the others' rate.
        assert rates["eve"] > 0.3 and rates["eve"] > 4 * max(rates["ann"], rates["bob"])
        stored = store.latest_model()["metrics"]["labellers"]
        assert {r["labeller"] for r in stored} == {"ann", "bob", "eve"}
        from rlhp.reward.reliability import labeller_table

        table = {r["labeller"]: r for r in labeller_table(store, store.latest_model())}
        assert table["eve"]["labels"] == 100 and table["eve"]["error_rate"] == pytest.approx(
            rates["eve"], abs=1e-3
        )


def test_a_fitter_forgets_a_label_that_was_taken_back(tmp_path):
    env = get_preset("Pendulum-v1").make_env()
    env.reset(seed=0)
    segments = [step_segment(env, 10, env_step=10 * k) for k in range(6)]
    env.close()
    with Store(tmp_path) as store:
        ids = store.add_segments(segments)
        queries = store.add_queries([(ids[k], ids[k + 1]) for k in range(5)], None, "random", 0)
        labels = [
            store.add_label(q, Judgement.from_answer("left"), "ann", require_lease=False)
            for q in queries
        ]
        model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
        fitter = RewardFitter(store, model, tmp_path, 0.3)
        assert len(fitter.dataset()) == 5
        store.undo_label(labels[-1].id, "ann", window_seconds=30, lease_seconds=60)
        data = fitter.dataset()
        assert len(data) == 4 and fitter.n_labels == 4
        assert not fitter.has_new_labels()


@pytest.mark.slow
def test_a_crowd_shares_the_queries_and_its_random_member_is_found(tmp_path):
    env, segments = _random_pendulum_segments()
    crowd = make_teacher("crowd:oracle,oracle,random", np.random.default_rng(0))
    assert [m.name for m in crowd.answerers(4, 3)] == ["oracle-2", "random-3", "oracle-1"]
    rng = np.random.default_rng(2)
    with Store(tmp_path) as store:
        ids = store.add_segments(segments)
        pairs = [tuple(rng.choice(ids, 2, replace=False)) for _ in range(300)]
        store.add_queries(pairs, None, "random", 0)
        assert answer_pending(store, crowd) == 300
        per = store.labels_per_labeller()
        assert per == {"oracle-1": 100, "oracle-2": 100, "random-3": 100}
        by_id = dict(zip(ids, segments, strict=True))
        right = {"oracle-1": 0, "random-3": 0}
        for lab in store.labels():
            if lab.labeller in right:
                a, b = (by_id[i] for i in lab.segment_ids)
                said_left = lab.judgement.answer == "left"
                right[lab.labeller] += said_left == (a.true_return > b.true_return)
        assert right["oracle-1"] == 100 and 30 < right["random-3"] < 70
        # Unweighted (--equal-labellers): the rates are still estimated and shown, but every
        # answer is fitted with the base ε.
        model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
        (tmp_path / "models").mkdir()
        fitter = RewardFitter(store, model, tmp_path / "models", 0.4, labeller_weights=False)
        seen = []
        fit = model.fit
        model.fit = lambda data, *a, **k: (seen.append(data.error_rate), fit(data, *a, **k))[1]
        fitter.fit_and_publish(epochs=40, max_steps=400)
        fitter.fit_and_publish(epochs=40, max_steps=400)
        rates = fitter.error_rates
        assert rates["random-3"] > 4 * max(rates["oracle-1"], rates["oracle-2"])
        assert seen == [None, None]
        fitter.labeller_weights = True
        fitter.fit_and_publish(epochs=1, max_steps=1)
        assert seen[-1] is not None and seen[-1].max() == pytest.approx(rates["random-3"])


@pytest.mark.parametrize(
    "teacher, extra, message",
    [
        ("crowd:oracle", {}, "at least two members"),
        ("crowd:oracle,sloppy", {}, "sloppy is not a simulated teacher"),
        ("crowd:oracle,random", {"answers_per_query": 3}, "only 2 members"),
    ],
)
def test_crowd_options_are_checked(teacher, extra, message):
    cfg = TrainConfig.for_env("Pendulum-v1", teacher=teacher, **extra)
    with pytest.raises(RlhpError, match=message):
        cfg.validate()


@pytest.mark.slow
def test_a_crowd_trains_and_rlhp_label_status_shows_each_member(tmp_path, capsys):
    from rlhp.cli import main

    run = tmp_path / "run"
    args = ["train", "--env", "Pendulum-v1", "--steps", "2400", "--labels", "60", "--sync",
            "--teacher", "crowd:oracle,random", "--run-dir", str(run), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    capsys.readouterr()
    assert main(["label", str(run), "--status"]) == 0
    rows = {}
    for line in capsys.readouterr().out.splitlines():
        words = line.split()
        if words and words[0] in ("labellers",):
            words = words[1:]
        if words and words[0] in ("oracle-1", "random-2"):
            rows[words[0]] = [float(w) for w in words[1:]]
    assert set(rows) == {"oracle-1", "random-2"}
    assert rows["oracle-1"][0] + rows["random-2"][0] == 60  # every label, by who gave it
    assert rows["random-2"][2] > rows["oracle-1"][2], "the random member is trusted less"
