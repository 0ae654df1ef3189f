import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from rlhp.core.errors import RlhpError
from rlhp.core.segments import Segment
from rlhp.reward import AdaptiveL2, PreferenceData, make_reward_model, preference_loss
from rlhp.reward.config import RewardFitConfig


def test_preference_loss_matches_hand_computation():
    # R_left - R_right = 1; P = 0.9 * sigmoid(1) + 0.05; label "left" (mu = 1).
    p = 0.9 / (1 + math.exp(-1.0)) + 0.05
    loss = preference_loss(torch.tensor([3.0]), torch.tensor([2.0]), torch.tensor([1.0]), 0.1)
    assert float(loss) == pytest.approx(-math.log(p), rel=1e-6)
    # "equal" (mu = 1/2) averages both log-probabilities.
    loss_eq = preference_loss(torch.tensor([3.0]), torch.tensor([2.0]), torch.tensor([0.5]), 0.1)
    assert float(loss_eq) == pytest.approx(-0.5 * (math.log(p) + math.log(1 - p)), rel=1e-6)
    # Without the random-answer term it is the plain Bradley-Terry cross-entropy.
    plain = preference_loss(torch.tensor([0.0]), torch.tensor([2.0]), torch.tensor([1.0]), 0.0)
    assert float(plain) == pytest.approx(math.log(1 + math.exp(2.0)), rel=1e-6)


def test_random_answer_term_bounds_the_loss_of_a_confident_mistake():
    # With eps = 0.1 a confident wrong answer costs at most -log(0.05).
    loss = preference_loss(torch.tensor([100.0]), torch.tensor([0.0]), torch.tensor([0.0]), 0.1)
    assert float(loss) == pytest.approx(-math.log(0.05), rel=1e-4)


def test_adaptive_l2_moves_the_right_way():
    l2 = AdaptiveL2(1e-3, band=(1.1, 1.5))
    assert l2.update(train_loss=0.2, val_loss=0.5) > 1e-3  # overfitting: more regularisation
    before = l2.value
    assert l2.update(train_loss=0.5, val_loss=0.5) < before  # too loose a fit: less
    before = l2.value
    assert l2.update(train_loss=0.5, val_loss=0.65) == before  # inside the band: unchanged


def _segments(rng, n, length=10, dim=3):
    # The true reward is the first observation coordinate.
    out = []
    for _ in range(n):
        obs = rng.normal(size=(length, dim)).astype(np.float32) + rng.normal()
        out.append(Segment(obs, rng.normal(size=(length, 1)).astype(np.float32), obs[:, 0].copy()))
    return out


def _model(k=3, **kw):
    cfg = RewardFitConfig(ensemble_size=k, **kw)
    obs_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    act_space = gym.spaces.Box(-1, 1, (1,), np.float32)
    return make_reward_model(obs_space, act_space, cfg, seed=0)


def test_ensemble_learns_the_preferences_and_generalises():
    rng = np.random.default_rng(0)
    segs = _segments(rng, 700)
    pairs = []
    for q in range(300):
        a, b = segs[2 * q], segs[2 * q + 1]
        pairs.append((a, b, 1.0 if a.true_return > b.true_return else 0.0, q + 1))
    data = PreferenceData.build(pairs, val_fraction=1 / math.e)
    assert 0.25 < data.is_val.mean() < 0.5
    model = _model()
    before = model.accuracy(data, np.flatnonzero(data.is_val))
    result = model.fit(data, epochs=40)
    assert result.val_accuracy > 0.9 > before
    held_out = segs[-100:]
    pred = model.predicted_returns(held_out)
    true = np.array([s.true_return for s in held_out])
    assert np.corrcoef(pred, true)[0, 1] > 0.9


def test_predict_is_one_batch_for_all_members_and_normalised():
    model = _model()
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(4096, 3)).astype(np.float32)
    act = rng.normal(size=(4096, 1)).astype(np.float32)
    model.update_normalization(obs, act)
    r = model.predict(obs, act)
    assert r.shape == (4096,)
    # Each member has mean 0 and std 1 on these steps; their average has mean 0.
    assert abs(r.mean()) < 1e-4
    assert model.member_returns(_segments(rng, 5)).shape == (3, 5)


def test_validation_split_is_stable_across_builds():
    rng = np.random.default_rng(2)
    segs = _segments(rng, 40)
    pairs = [(segs[i], segs[i + 1], 1.0, i + 7) for i in range(0, 40, 2)]
    a = PreferenceData.build(pairs, 0.37)
    b = PreferenceData.build(pairs[:10], 0.37)
    assert (a.is_val[:10] == b.is_val).all()


def test_target_ablation_regresses_onto_true_returns():
    rng = np.random.default_rng(3)
    segs = _segments(rng, 200)
    pairs = [(segs[2 * q], segs[2 * q + 1], 1.0, q + 1) for q in range(100)]
    data = PreferenceData.build(pairs, 0.3)
    model = _model(loss="target")
    model.fit(data, epochs=60)
    raw = (
        model._returns(*data.side(np.arange(len(data)), right=False), False)
        .detach()
        .mean(0)
        .numpy()
    )
    assert np.corrcoef(raw, data.true_left)[0, 1] > 0.9


def test_save_and_load_round_trip(tmp_path):
    model = _model()
    rng = np.random.default_rng(4)
    obs = rng.normal(size=(50, 3)).astype(np.float32)
    act = rng.normal(size=(50, 1)).astype(np.float32)
    model.update_normalization(obs, act)
    model.save(tmp_path / "m.pt")
    other = _model()
    other.load(tmp_path / "m.pt")
    np.testing.assert_allclose(model.predict(obs, act), other.predict(obs, act))


def test_fast_path_matches_the_networks_own_forward_pass():
    """The fused NumPy r̂ (every env step) is the same function as the torch ensemble."""
    model = _model()
    rng = np.random.default_rng(5)
    segs = _segments(rng, 60)
    pairs = [(segs[2 * q], segs[2 * q + 1], 1.0, q + 1) for q in range(30)]
    model.fit(PreferenceData.build(pairs, 0.3), epochs=3)
    obs = rng.normal(size=(64, 3)).astype(np.float32) * 3
    act = rng.normal(size=(64, 1)).astype(np.float32)
    model.update_normalization(obs, act)
    fast = model.predict(obs, act)
    np.testing.assert_allclose(fast, model.predict_torch(obs, act), rtol=1e-4, atol=1e-5)
    assert fast.std() > 0.5  # normalised to std 1 over these steps, not a constant


@pytest.mark.parametrize("output", ["linear", "tanh"])
def test_a_pessimistic_r_hat_is_the_members_mean_less_their_spread(output):
    """With pessimism λ the agent's r̂ is mean − λ·std over the normalised members, on the fast
    path as in torch, and it is lowest where the members disagree most."""
    rng = np.random.default_rng(6)
    segs = _segments(rng, 60)
    pairs = [(segs[2 * q], segs[2 * q + 1], 1.0, q + 1) for q in range(30)]
    plain, pessimist = _model(output=output), _model(output=output, pessimism=2.0)
    obs = rng.normal(size=(64, 3)).astype(np.float32) * 3
    act = rng.normal(size=(64, 1)).astype(np.float32)
    for model in (plain, pessimist):
        model.fit(PreferenceData.build(pairs, 0.3), epochs=3)
        model.update_normalization(obs, act)
    with torch.no_grad():
        raw = plain._raw_steps(obs, act)
        members = ((raw - plain.out_mean[:, None]) / plain.out_std[:, None]).numpy()
    fast, slow = pessimist.predict(obs, act), pessimist.predict_torch(obs, act)
    assert type(pessimist._fast).__name__ == "FusedMLP"
    np.testing.assert_allclose(fast, slow, rtol=1e-4, atol=1e-5)
    # Same seed, same fit: the pessimist's r̂ is the plain mean less 2 spreads.
    spread = (plain.predict(obs, act) - fast) / 2.0
    assert spread.min() > 0 and spread.std() > 0
    np.testing.assert_allclose(spread, members.std(0), rtol=1e-4, atol=1e-5)
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(RlhpError, match="pessimism"):
            RewardFitConfig(pessimism=bad).validate()


def test_uint8_observations_reach_the_network_unchanged():
    """Image-like uint8 observations are cast at the network's input, not before."""
    cfg = RewardFitConfig(ensemble_size=2)
    obs_space = gym.spaces.Box(0, 255, (4, 4), np.uint8)
    model = make_reward_model(obs_space, gym.spaces.Discrete(3), cfg, seed=0)
    rng = np.random.default_rng(6)
    obs = rng.integers(0, 256, size=(5, 4, 4), dtype=np.uint8)
    act = rng.integers(0, 3, size=5)
    np.testing.assert_allclose(model.predict(obs, act), model.predict(obs.astype(np.float32), act))


@pytest.mark.parametrize("loss", ["bradley-terry", "target"])
def test_micro_batches_take_the_same_step_in_pieces(loss):
    """Fitting minibatches of 64 pairs in pieces of 10 (the last one 4) sums to the same
    gradients: after the same fit both ensembles are the same function, and one that far
    from where they started."""
    rng = np.random.default_rng(6)
    segs = _segments(rng, 200)
    pairs = [(segs[2 * q], segs[2 * q + 1], float(q % 3 == 0), q + 1) for q in range(100)]
    data = PreferenceData.build(pairs, 0.3)
    whole, pieces, start = _model(loss=loss), _model(loss=loss, micro_batch=10), _model()
    assert whole.cfg.micro_batch is None
    for model in (whole, pieces):
        model.fit(data, epochs=30)
    obs = rng.normal(size=(32, 3)).astype(np.float32)
    act = rng.normal(size=(32, 1)).astype(np.float32)
    fitted = whole._raw_steps(obs, act).detach().numpy()
    in_pieces = pieces._raw_steps(obs, act).detach().numpy()
    np.testing.assert_allclose(in_pieces, fitted, rtol=1e-4, atol=1e-5)
    moved = np.abs(fitted - start._raw_steps(obs, act).detach().numpy()).mean()
    assert moved > 100 * np.abs(in_pieces - fitted).max() and moved > 0.05


def test_a_reward_of_the_observation_alone_ignores_the_action():
    obs_space = gym.spaces.Box(-1, 1, (3,), np.float32)
    act_space = gym.spaces.Box(-1, 1, (2,), np.float32)
    rng = np.random.default_rng(7)
    obs = rng.normal(size=(6, 3)).astype(np.float32)
    a1, a2 = rng.normal(size=(2, 6, 2)).astype(np.float32)
    both = make_reward_model(obs_space, act_space, RewardFitConfig(ensemble_size=2), seed=0)
    alone = make_reward_model(
        obs_space, act_space, RewardFitConfig(ensemble_size=2, inputs="obs"), seed=0
    )
    assert both.encoder.dim == 5 and alone.encoder.dim == 3  # type: ignore[attr-defined]
    assert not np.allclose(both.predict(obs, a1), both.predict(obs, a2))
    np.testing.assert_array_equal(alone.predict(obs, a1), alone.predict(obs, a2))
    with pytest.raises(ValueError, match="obs or obs\\+action"):
        make_reward_model(obs_space, act_space, RewardFitConfig(inputs="action"))


def test_a_fit_reports_each_pass_and_the_same_fit_without_a_listener():
    """The pre-training's progress: told before each pass, ``(done, epochs)``, and the fit
    itself is the one without a listener (the same weights)."""
    rng = np.random.default_rng(3)
    segs = _segments(rng, 80)
    pairs = [(segs[2 * q], segs[2 * q + 1], float(q % 2), q + 1) for q in range(40)]
    data = PreferenceData.build(pairs, val_fraction=0.3)
    told: list[tuple[int, int]] = []
    listened, quiet = _model(), _model()
    listened.fit(data, epochs=4, progress=lambda done, total: told.append((done, total)))
    quiet.fit(data, epochs=4)
    assert told == [(0, 4), (1, 4), (2, 4), (3, 4)]
    for a, b in zip(listened.state()["net"].values(), quiet.state()["net"].values(), strict=True):
        assert torch.equal(a, b)
