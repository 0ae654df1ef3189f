"""Many labellers: each one's confusion (α, β) estimated and used in the likelihood; gold answers."""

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
from rlhp.reward.losses import confusion_loss, preference_loss
from rlhp.reward.reliability import estimate_confusion, labeller_reliability
from rlhp.store import Store
from segment_helpers import step_segment


def _answers(rng, p_true, kind):
    """A labeller's answers (True: "left") to pairs whose left clip is better with probability
    ``p_true``: ``good`` follows it, ``random`` tosses a coin, ``flip`` says the opposite,
    ``left`` always says left."""
    follows = rng.random(len(p_true)) < p_true
    return {
        "good": follows,
        "random": rng.random(len(p_true)) < 0.5,
        "flip": ~follows,
        "left": np.ones(len(p_true), dtype=bool),
    }[kind]


def _crowd_answers(rng, kinds, n=600):
    diff = rng.normal(0, 3, size=n)  # true return differences of the pairs shown
    p_true = 1 / (1 + np.exp(-diff))
    said, who, p = [], [], []
    for k, kind in enumerate(kinds):
        said.append(_answers(rng, p_true, kind))
        who.append(np.full(n, k))
        p.append(p_true)
    return np.concatenate(p), np.concatenate(said), np.concatenate(who)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_em_recovers_each_bad_labellers_confusion_on_synthetic_data(seed):
    rng = np.random.default_rng(seed)
    kinds = ["good", "good", "random", "flip", "left"]
    p_left, said, who = _crowd_answers(rng, kinds)
    ab, _ = estimate_confusion(p_left, said, who, len(kinds))
    truth = {"random": (0.5, 0.5), "flip": (0.0, 0.0), "left": (1.0, 0.0)}
    for k, kind in enumerate(kinds):
        if kind == "good":  # follows σ(diff) itself: the truth is the model's own p, α = β = 1
            assert ab[k] == pytest.approx([1.0, 1.0], abs=0.06)
        else:
            assert ab[k] == pytest.approx(truth[kind], abs=0.12), kind
    rel = labeller_reliability(["ann", "bob", "ray", "flo", "lea"], p_left, said, who)
    assert [r.flag for r in rel] == [
        None, None, "answers at random", "flips answers", "always answers left"
    ]  # fmt: skip
    assert rel[2].agreement == pytest.approx(0.5, abs=0.06) and rel[0].agreement > 0.75
    assert rel[3].error_rate > 0.9 and rel[0].error_rate < 0.05
    assert rel[0].answers == 600


def test_gold_answers_measure_each_labeller_and_pull_the_estimate_to_the_truth():
    rng = np.random.default_rng(3)
    p_left, said, who = _crowd_answers(rng, ["good", "flip"], n=200)
    # A model that has it the wrong way round: alone it would trust the flipper.
    wrong = 1 - p_left
    fooled = labeller_reliability(["ann", "flo"], wrong, said, who)
    assert fooled[1].flag is None and fooled[0].flag == "flips answers"
    # Gold truth on a fifth of the pairs, which both answered, puts it right.
    gold = np.full(len(p_left), np.nan)
    known = np.tile(np.arange(200) % 5 == 0, 2)
    gold[known] = (p_left[known] > 0.5).astype(float)
    right = labeller_reliability(["ann", "flo"], wrong, said, who, gold=gold)
    assert right[1].gold_answers == 40 and right[1].gold_agreement < 0.3
    assert right[0].gold_agreement > 0.7
    assert right[0].error_rate < fooled[0].error_rate - 0.1
    assert right[1].error_rate > fooled[1].error_rate + 0.1


def test_the_confusion_loss_is_the_papers_at_its_teacher_and_silent_for_bad_labellers():
    rng = np.random.default_rng(1)
    rl, rr = torch.tensor(rng.normal(size=50)), torch.tensor(rng.normal(size=50))
    mu = torch.tensor(rng.integers(0, 2, 50).astype(float))
    scalar = preference_loss(rl, rr, mu, 0.1)
    paper = torch.full((50,), 0.95, dtype=torch.float64)
    assert float(confusion_loss(rl, rr, mu, paper, paper)) == pytest.approx(float(scalar))
    # One who flips every answer is the paper's likelihood with the sides swapped.
    zero = torch.zeros(50, dtype=torch.float64)
    flipped = confusion_loss(rl, rr, mu, zero, zero)
    assert float(flipped) == pytest.approx(float(preference_loss(rl, rr, 1 - mu, 0.0)), rel=1e-5)
    # At random (α = β = ½) or always left (α = 1, β = 0), an answer says nothing of r̂.
    for alpha, beta in ((0.5, 0.5), (1.0, 0.0)):
        rl.grad = None
        rl.requires_grad_(True)
        a = torch.full((50,), alpha, dtype=torch.float64)
        b = torch.full((50,), beta, dtype=torch.float64)
        confusion_loss(rl, rr, mu, a, b).backward()
        assert rl.grad is not None and float(rl.grad.abs().max()) < 1e-5, (alpha, beta)
    # A hand-made pair: the paper's teacher said left; the gradient pushes the left return up.
    left, right = torch.tensor([0.0], requires_grad=True), torch.tensor([0.0])
    p = torch.tensor([0.95])
    confusion_loss(left, right, torch.tensor([1.0]), p, p).backward()
    assert float(left.grad) == pytest.approx(-0.45)  # −(α − (1 − β)) σ'(0) / P = −0.9·¼/½


def test_simulated_bad_labellers_answer_as_named():
    env, segments = _random_pendulum_segments()
    rng = np.random.default_rng(0)
    oracle, flip, left = (make_teacher(n, rng) for n in ("oracle", "flip", "left"))
    for a, b in zip(segments[:20], segments[20:40], strict=True):
        truth = oracle.judge([a, b]).answer
        assert flip.judge([a, b]).answer == {"left": "right", "right": "left"}[truth]
        assert left.judge([a, b]).answer == "left"
    four = segments[:4]
    assert flip.judge(four).tiers == tuple(reversed(oracle.judge(four).tiers))
    assert left.judge(four).tiers == ((0,), (1,), (2,), (3,))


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
        # Half of eve's answers go against the truth; the model, fitted on everyone, puts her
        # near that and the others several times lower.
        assert rates["eve"] > 0.3 and rates["eve"] > 4 * max(rates["ann"], rates["bob"])
        flags = {r.labeller: r.flag for r in fitter.reliability}
        assert flags == {"ann": None, "bob": None, "eve": "answers at random"}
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
        model.fit = lambda data, *a, **k: (seen.append(data.confusion), fit(data, *a, **k))[1]
        fitter.fit_and_publish(epochs=40, max_steps=400)
        fitter.fit_and_publish(epochs=40, max_steps=400)
        rates = fitter.error_rates
        assert rates["random-3"] > 4 * max(rates["oracle-1"], rates["oracle-2"])
        assert seen == [None, None]
        fitter.labeller_weights = True
        random_ab = fitter.confusion["random-3"]
        fitter.fit_and_publish(epochs=1, max_steps=1)
        assert seen[-1] is not None
        data = fitter.dataset()
        theirs = data.labeller == data.labellers.index("random-3")
        assert np.allclose(seen[-1][theirs], random_ab) and not np.allclose(
            seen[-1][~theirs], random_ab
        )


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
    args = ["train", "--env", "Pendulum-v1", "--steps", "4800", "--labels", "120", "--sync",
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
            numbers = words[1 : words.index("!")] if "!" in words else words[1:]
            rows[words[0]] = [float(w) for w in numbers]
    assert set(rows) == {"oracle-1", "random-2"}
    assert rows["oracle-1"][0] + rows["random-2"][0] == 120  # every label, by who gave it
    assert rows["random-2"][2] > rows["oracle-1"][2], "the random member is trusted less"


@pytest.mark.slow
def test_a_crowd_of_five_finds_its_three_bad_members_and_learns_from_the_flipper(tmp_path):
    env, segments = _random_pendulum_segments()
    crowd = make_teacher("crowd:oracle,oracle,random,flip,left", np.random.default_rng(0))
    rng = np.random.default_rng(4)
    fitted = {}
    for weighted in (True, False):
        with Store(tmp_path / str(weighted)) as store:
            ids = store.add_segments(segments)
            pairs = [tuple(rng.choice(ids, 2, replace=False)) for _ in range(500)]
            store.add_queries(pairs, None, "random", 0)
            assert answer_pending(store, crowd) == 500
            model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
            (tmp_path / f"models-{weighted}").mkdir()
            fitter = RewardFitter(store, model, tmp_path / f"models-{weighted}", 0.4,
                                  labeller_weights=weighted)  # fmt: skip
            for _ in range(3):
                fitter.fit_and_publish(epochs=40, max_steps=400)
            fitted[weighted] = (fitter, model)
    flags = {r.labeller: r.flag for r in fitted[True][0].reliability}
    assert flags == {"oracle-1": None, "oracle-2": None, "random-3": "answers at random",
                     "flip-4": "flips answers", "left-5": "always answers left"}  # fmt: skip
    assert sum(fitted[True][0].confusion["flip-4"]) < 0.5
    # Weighted, the flipper's answers teach r̂ the right way round and the others' noise is
    # silenced: r̂ orders the clips by their true return better than unweighted.
    true = np.array([s.true_return for s in segments])
    order = {
        w: np.corrcoef(m.predicted_returns(segments), true)[0, 1] for w, (_, m) in fitted.items()
    }
    assert order[True] > order[False] + 0.05 and order[True] > 0.8, order


@pytest.mark.slow
def test_a_crowds_first_fit_is_refitted_with_the_confusions_it_estimated(tmp_path, monkeypatch):
    """Before its first fit a crowd's bad members count as the paper's teacher; fitting again with
    the estimated confusions (EM over r̂ and the confusions) gives a first r̂ that orders the
    clips better, and a flipper seen as one, than one fit given as many gradient steps."""
    import rlhp.reward.fitting as fitting

    env = get_preset("Pendulum-v1").make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    segments = [step_segment(env, 20, env_step=20 * k) for k in range(200)]
    env.close()
    true = np.array([s.true_return for s in segments])
    first = {}
    for settle in (0, fitting.CROWD_SETTLE_FITS):
        monkeypatch.setattr(fitting, "CROWD_SETTLE_FITS", settle)
        crowd = make_teacher("crowd:oracle,oracle,random,flip,left", np.random.default_rng(1))
        rng = np.random.default_rng(101)
        with Store(tmp_path / str(settle)) as store:
            ids = store.add_segments(segments)
            store.add_queries([tuple(rng.choice(ids, 2, replace=False)) for _ in range(175)],
                              None, "random", 0)  # fmt: skip
            answer_pending(store, crowd)
            torch.manual_seed(0)
            model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
            (tmp_path / f"m{settle}").mkdir()
            fitter = RewardFitter(store, model, tmp_path / f"m{settle}", 1 / np.e, seed=1)
            fits = 1 if settle else 1 + fitting.CROWD_SETTLE_FITS  # as many steps, at most
            fitter.fit_and_publish(epochs=200 * fits, max_steps=600 * fits)
            corr = np.corrcoef(model.predicted_returns(segments), true)[0, 1]
            first[settle] = (corr, sum(fitter.confusion["flip-4"]))
    (plain, plain_flip), (settled, settled_flip) = first[0], first[fitting.CROWD_SETTLE_FITS]
    assert settled > plain + 0.1 and settled > 0.7, first
    assert settled_flip < plain_flip, first  # α + β of the flipper: lower is nearer the truth, 0


def test_gold_answers_are_marked_checked_and_shown(tmp_path, capsys):
    from rlhp.cli import main

    run = tmp_path / "run"
    args = ["train", "--env", "Pendulum-v1", "--steps", "600", "--labels", "20", "--sync",
            "--teacher", "crowd:oracle,flip", "--answers-per-query", "2",
            "--run-dir", str(run), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    with Store(run, create=False) as store:
        labels = store.labels()
        first = labels[0].query_id
        oracle = next(lab for lab in labels if lab.query_id == first and lab.labeller == "oracle-1")
        truth = oracle.judgement.answer
    before = (run / "rlhp.sqlite").read_bytes()
    for bad, message in [("x=left", "QUERY=ANSWER"), (f"{first}=up", "left, right or none"),
                         ("99999=left", "no query 99999")]:  # fmt: skip
        capsys.readouterr()
        assert main(["label", str(run), "--gold", f"{first}=left", "--gold", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1
    assert (run / "rlhp.sqlite").read_bytes() == before, "a refused mark wrote nothing"
    capsys.readouterr()
    assert main(["label", str(run), "--gold", f"{first}={truth}"]) == 0
    with Store(run, create=False) as store:
        assert store.gold_answers() == {first: 1.0 if truth == "left" else 0.0}
        model = make_reward_model(*_spaces(), RewardFitConfig())
        (tmp_path / "models").mkdir()
        fitter = RewardFitter(store, model, tmp_path / "models", 0.4)
        fitter.fit_and_publish(epochs=5, max_steps=20)
        gold = {r.labeller: (r.gold_answers, r.gold_agreement) for r in fitter.reliability}
    assert gold == {"oracle-1": (1, 1.0), "flip-2": (1, 0.0)}
    capsys.readouterr()
    assert main(["label", str(run), "--status"]) == 0
    out = capsys.readouterr().out
    assert "gold" in out and "1/1" in out and "0/1" in out
    # Every query oracle-1 answered, with oracle-1's answers.
    assert main(["label", str(run), "--gold-from", "oracle-1"]) == 0
    with Store(run, create=False) as store:
        mine = {lab.query_id: lab.judgement.answer for lab in store.labels()
                if lab.labeller == "oracle-1" and lab.judgement.answer in ("left", "right")}  # fmt: skip
        assert store.gold_answers() == {q: float(a == "left") for q, a in mine.items()}
    assert main(["label", str(run), "--gold-from", "nobody"]) == 2


def _spaces():
    env = get_preset("Pendulum-v1").make_env()
    env.close()
    return env.observation_space, env.action_space
