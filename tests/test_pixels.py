"""Pixel tasks (issue 11): Atari's and MinAtar's wrappers, the CNN reward model, frames in the
store and on the labelling page, and short real runs."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import torch

from rlhp.cli import build_parser
from rlhp.cli.train import config_from_args
from rlhp.config import TrainConfig
from rlhp.core.judgements import Judgement
from rlhp.core.segments import Segment, SegmentCutter
from rlhp.envs.pixels import ContinuousPlay, MinAtarEnv
from rlhp.envs.presets import PRESETS, get_preset
from rlhp.loop.plan import plan_run
from rlhp.loop.run import train
from rlhp.reward import EnsembleCNN, PreferenceData, make_reward_model
from rlhp.reward.config import RewardFitConfig
from rlhp.reward.fitting import RewardFitter
from rlhp.reward.nets import PAPER_CONVS, SMALL_CONVS
from rlhp.store import Store
from rlhp.web.clips import ClipRenderer
from segment_helpers import step_segment

PONG = "ALE/Pong-v5"
BREAKOUT = "ALE/Breakout-v5"
MINATAR = "MinAtar/Breakout-v1"


def play(env_id: str, steps: int, seed: int = 0):
    """Random play through the preset's env: (obs, terminated, truncated, info) per step."""
    env = get_preset(env_id).make_env()
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = []
    try:
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(env.action_space.sample())
            out.append((obs, terminated, truncated, info))
    finally:
        env.close()
    return out


# -- wrappers -------------------------------------------------------------------------------


def test_atari_observations_are_stacked_masked_uint8_frames() -> None:
    steps = play(BREAKOUT, 300)
    obs = np.stack([s[0] for s in steps])
    assert obs.shape == (300, 4, 84, 84) and obs.dtype == np.uint8
    top, bottom, left, right = PRESETS[BREAKOUT].wrap.keywords["regions"][0]  # type: ignore[union-attr]
    assert (obs[:, :, top:bottom, left:right] == 0).all(), "the score region is painted over"
    assert obs[:, :, bottom:].std() > 0, "the rest of the screen is not"
    # Consecutive observations share three frames (stacking), inside one game.
    assert np.array_equal(obs[10, :-1], obs[9, 1:])


def test_unmasked_breakout_shows_its_score_in_those_rows() -> None:
    # The mask covers something: without it, the score rows are not blank.
    import gymnasium as gym

    from rlhp.envs.pixels import register_atari

    register_atari()
    env = gym.wrappers.AtariPreprocessing(
        gym.make(BREAKOUT, frameskip=1, repeat_action_probability=0.0), noop_max=0
    )
    frame, _ = env.reset(seed=0)
    env.close()
    top, bottom, _, _ = PRESETS[BREAKOUT].wrap.keywords["regions"][0]  # type: ignore[union-attr]
    assert frame[top:bottom].max() > 0


def test_atari_agent_sees_no_life_loss_or_game_end_and_the_teacher_a_penalty() -> None:
    steps = play(BREAKOUT, 1500)
    assert not any(s[1] for s in steps), "no step is terminated for the agent"
    assert not any(s[2] for s in steps[:-1]), "no truncation inside the horizon"
    lives = [s[3]["lives"] for s in steps]
    assert len(set(lives)) > 2, "lives were lost (and not signalled)"
    over = [s[3] for s in steps if s[3].get("game_over")]
    assert over, "random Breakout loses a game within 1,500 steps"
    for info in over:
        assert info["label_reward"] == pytest.approx(info["true_reward"] - 10.0)
    others = [s[3] for s in steps if not s[3].get("game_over")]
    assert all(i["label_reward"] == i["true_reward"] for i in others)


def test_pong_has_no_end_penalty() -> None:
    wrap = PRESETS[PONG].wrap
    assert wrap is not None and wrap.keywords["end_penalty"] == 0.0  # type: ignore[attr-defined]
    assert PRESETS[BREAKOUT].wrap.keywords["end_penalty"] < 0  # type: ignore[union-attr]


def test_a_game_that_ends_on_a_timer_has_no_end_penalty() -> None:
    # Freeway's game stops after 2,500 steps whatever the chicken does: not a loss to penalise.
    preset = PRESETS["MinAtar/Freeway-v1"]
    assert preset.wrap is not None
    env = preset.wrap(MinAtarEnv("freeway"))
    env.reset(seed=0)
    steps = 0
    while True:
        _, reward, _, _, info = env.step(1)  # always up: the chicken crosses, and is hit, often
        steps += 1
        if info.get("game_over") or steps > 3000:
            break
    assert steps == 2501 and info["game_terminated"]  # MinAtar counts its timer down to -1
    assert info["label_reward"] == reward
    invaders = PRESETS["MinAtar/SpaceInvaders-v1"].wrap
    assert invaders.keywords["end_penalty"] < 0  # type: ignore[union-attr]


def test_continuous_play_resets_the_game_underneath() -> None:
    env = ContinuousPlay(MinAtarEnv("breakout"), end_penalty=-10.0)
    env.reset(seed=0)
    ends = 0
    for _ in range(3000):
        obs, reward, terminated, truncated, info = env.step(0)  # never moves: loses quickly
        assert not terminated and not truncated
        if info.get("game_over"):
            ends += 1
            assert info["label_reward"] == reward - 10.0
            assert obs.sum() > 0, "the next game's first frame"
    assert ends >= 2


def test_minatar_frames_are_uint8_channels_first() -> None:
    steps = play(MINATAR, 50)
    obs = np.stack([s[0] for s in steps])
    assert obs.dtype == np.uint8 and obs.shape == (50, 4, 10, 10) and set(np.unique(obs)) <= {0, 1}


# Objects (channels) of each MinAtar game's 10×10 frame.
MINATAR_CHANNELS = {"Asterix": 4, "Breakout": 4, "Freeway": 7, "Seaquest": 10, "SpaceInvaders": 6}


@pytest.mark.parametrize("game", sorted(MINATAR_CHANNELS))
def test_each_minatar_game_builds_with_the_papers_wrappers_and_its_reward_model(game) -> None:
    from rlhp.envs.pixels import MINATAR_GAMES

    assert set(MINATAR_GAMES) == set(MINATAR_CHANNELS)
    preset = PRESETS[f"MinAtar/{game}-v1"]
    env = preset.make_env()
    shape = (MINATAR_CHANNELS[game], 10, 10)
    try:
        assert env.observation_space.shape == shape and env.observation_space.dtype == np.uint8
        assert isinstance(env.get_wrapper_attr("end_penalty"), float)
        wrapped, continuous = env, False  # one endless episode: the paper's continuous play
        while hasattr(wrapped, "env"):
            continuous |= isinstance(wrapped, ContinuousPlay)
            wrapped = wrapped.env
        assert continuous
        env.reset(seed=0)
        env.action_space.seed(0)
        obs = []
        for _ in range(preset.segment_steps):
            o, _, terminated, truncated, _ = env.step(env.action_space.sample())
            assert not terminated
            obs.append(o)
        model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
    finally:
        env.close()
    assert isinstance(model.net, EnsembleCNN)  # type: ignore[attr-defined]
    assert model.net.frame_shape == shape  # type: ignore[attr-defined]
    r = model.predict(np.stack(obs), np.zeros(len(obs), dtype=int))
    assert r.shape == (preset.segment_steps,) and np.isfinite(r).all()


def test_evaluation_scores_one_game() -> None:
    from rlhp.loop.evaluation import evaluate

    preset = PRESETS[MINATAR]
    returns = evaluate(preset, lambda obs: np.zeros(len(obs), dtype=int), 2, seed=0)
    # The paddle that never moves scores at most a brick or two before its one game ends; over
    # the whole 2,000-step horizon (many games) it would score more.
    assert (returns <= 3).all()


def test_the_reward_correlation_reads_every_game_to_the_horizon() -> None:
    """The returns are the first game's; r̂ is read on every step to the horizon, where the
    policy plays on as it does in training (one game of a still paddle gives too few pieces)."""
    from rlhp.loop.evaluation import evaluate, evaluate_reward

    preset = PRESETS[MINATAR]
    still = lambda obs: np.zeros(len(obs), dtype=int)  # noqa: E731
    rows = []

    def counting(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        rows.append(len(obs))
        return obs.reshape(len(obs), -1).mean(axis=1)  # something that varies with the frame

    returns, r = evaluate_reward(preset, still, 2, 0, counting, preset.segment_steps)
    assert np.array_equal(returns, evaluate(preset, still, 2, seed=0))
    assert sum(rows) == 2 * preset.horizon and -1.0 <= r <= 1.0


# -- the CNN reward model -------------------------------------------------------------------


def test_paper_cnn_has_the_papers_layers_on_atari_frames() -> None:
    net = EnsembleCNN(3, (4, 84, 84))
    assert net.convs_spec == PAPER_CONVS == ((7, 3), (5, 2), (3, 1), (3, 1))
    assert len(net.members) == 3
    for member in net.members:
        assert [c.kernel_size for c in member.convs] == [(7, 7), (5, 5), (3, 3), (3, 3)]
        assert [c.stride for c in member.convs] == [(3, 3), (2, 2), (1, 1), (1, 1)]
        assert [c.out_channels for c in member.convs] == [16] * 4
        assert all(isinstance(n, torch.nn.BatchNorm2d) for n in member.norms)
        assert member.hidden.in_features == 16 * 7 * 7 and member.hidden.out_features == 64
        assert member.out.out_features == 1 and member.dropout == 0.5
    net.eval()
    assert net(torch.rand(5, 4, 84, 84)).shape == (3, 5)
    assert net(torch.rand(3, 5, 4, 84, 84)).shape == (3, 5)


def test_small_frames_get_one_convolution() -> None:
    net = EnsembleCNN(3, (4, 10, 10))
    assert net.convs_spec == SMALL_CONVS and net.flat == 16 * 8 * 8


def test_cnn_members_are_independent() -> None:
    net = EnsembleCNN(3, (4, 10, 10)).eval()
    x = torch.rand(6, 4, 10, 10)
    before = net(x).detach()
    with torch.no_grad():
        net.members[0].convs[0].weight += 0.5  # member 0's filters only
    after = net(x).detach()
    assert not torch.allclose(before[0], after[0])
    assert torch.equal(before[1:], after[1:])
    per_member = net(torch.stack([x, x.flip(0), x])).detach()
    assert torch.allclose(per_member[1], after[1].flip(0)), "member j sees its own batch"


def test_reward_model_for_frames_is_the_cnn_on_observations_only() -> None:
    preset = PRESETS[MINATAR]
    env = preset.make_env()
    model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig(), 0.05)
    env.close()
    assert isinstance(model.net, EnsembleCNN)  # type: ignore[attr-defined]
    obs = np.random.default_rng(0).integers(0, 2, (7, 4, 10, 10), dtype=np.uint8)
    r1 = model.predict(obs, np.zeros(7, dtype=int))
    r2 = model.predict(obs, np.full(7, 2))
    assert r1.shape == (7,) and np.array_equal(r1, r2), "r̂ = f(o): the action is not an input"


@pytest.mark.parametrize(
    ("env_id", "inputs", "pessimism"),
    [(MINATAR, None, 0.0), (MINATAR, "obs+action", 0.0), (PONG, None, 0.0), (MINATAR, None, 1.5)],
)
def test_the_fused_cnn_gives_the_networks_own_r_hat(
    env_id: str, inputs: str | None, pessimism: float
) -> None:
    # The per-step fast path folds batch norm, merges the members' first convolutions and the
    # output normalisation: the same r̂ as the members' own forward pass in eval mode.
    obs = np.stack([s[0] for s in play(env_id, 40)])
    env = PRESETS[env_id].make_env()
    actions = np.random.default_rng(0).integers(0, env.action_space.n, len(obs))  # type: ignore[attr-defined]
    fit = RewardFitConfig(inputs=inputs, pessimism=pessimism)
    model = make_reward_model(env.observation_space, env.action_space, fit, 0.3, seed=1)
    env.close()
    net = model.net  # type: ignore[attr-defined]
    net.train()
    with torch.no_grad():  # batch norm's running statistics away from their initial 0 and 1
        for _ in range(3):
            net(model.encoder(obs, actions))
    model.update_normalization(obs, actions)
    fast = model.predict(obs[:16], actions[:16])
    assert type(model._fast).__name__ == "FusedCNN"  # type: ignore[attr-defined]
    slow = model.predict_torch(obs[:16], actions[:16])
    assert slow.std() > 0.05  # a reward that varies, so that agreement means something
    # Folding batch norm reorders float32 sums; on Pong's 84×84 frames that moves r̂ by up to
    # 1.5e-5 on an AMD EPYC (within 1e-5 on the Intel Xeons this suite ran on before). A wrong
    # fold moves it by far more than 1e-3 of r̂'s spread.
    np.testing.assert_allclose(fast, slow, rtol=1e-3, atol=1e-3 * float(slow.std()))


def test_frames_can_take_the_action_as_planes() -> None:
    env = PRESETS[MINATAR].make_env()
    model = make_reward_model(
        env.observation_space, env.action_space, RewardFitConfig(inputs="obs+action"), 0.05
    )
    n = int(env.action_space.n)
    env.close()
    feats = model.encoder.numpy(np.ones((5, 4, 10, 10), dtype=np.uint8), np.array([0, 1, 2, 0, 1]))
    assert feats.shape == (5, 4 + n, 10, 10)
    assert np.array_equal(feats[:, 4:, 3, 7], np.eye(n, dtype=np.float32)[[0, 1, 2, 0, 1]])
    obs = np.random.default_rng(0).integers(0, 2, (7, 4, 10, 10), dtype=np.uint8)
    r1 = model.predict(obs, np.zeros(7, dtype=int))
    r2 = model.predict(obs, np.full(7, 2))
    assert not np.allclose(r1, r2), "r̂ = f(o, a): the action is an input"


def test_only_a_reward_model_that_sees_the_action_learns_a_reward_of_the_action() -> None:
    # A game where firing scores, whatever the frame shows (MinAtar: a shot at an alien above):
    # the frames alone carry nothing about the preference, the frames and actions all of it.
    rng = np.random.default_rng(0)
    env = PRESETS[MINATAR].make_env()
    space, actions = env.observation_space, env.action_space
    env.close()
    segs = []
    for i in range(200):
        act = rng.integers(0, 3, 6)
        obs = rng.integers(0, 2, (6, 4, 10, 10), dtype=np.uint8)
        segs.append(Segment(obs, act, (act == 2).astype(np.float64), id=i))
    pairs = [
        (a, b, float(a.true_return > b.true_return), k)
        for k, (a, b) in enumerate(zip(segs[::2], segs[1::2], strict=True))
        if a.true_return != b.true_return
    ]
    data = PreferenceData.build(pairs, 0.3)
    accuracy = {}
    for inputs in ("obs", "obs+action"):
        cfg = RewardFitConfig(inputs=inputs, batch_size=16, ensemble_size=1)
        model = make_reward_model(space, actions, cfg)
        model.fit(data, epochs=20)
        accuracy[inputs] = model.accuracy(data, np.flatnonzero(data.is_val))
    assert accuracy["obs+action"] > 0.85 and accuracy["obs"] < 0.7, accuracy


# -- frames in the store --------------------------------------------------------------------


def _atari_segment(length: int = 25) -> Segment:
    env = get_preset(BREAKOUT).make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    try:
        return step_segment(env, length)
    finally:
        env.close()


def test_stacked_uint8_frames_go_through_the_store_unchanged_and_once(tmp_path: Path) -> None:
    seg = _atari_segment()
    raw = seg.obs.copy()
    assert raw.dtype == np.uint8
    cutter = SegmentCutter(1, len(raw))
    (kept,) = [
        s
        for t in range(len(raw))
        for s in cutter.add(raw[t : t + 1], seg.actions[t : t + 1], np.zeros(1), np.zeros(1), t)
    ]
    assert np.array_equal(kept.obs, raw) and kept.obs.dtype == np.uint8
    # In memory the segment holds 28 distinct frames, not 25 × 4.
    owner = kept.obs
    while owner.base is not None:  # the array that holds the memory of the view
        owner = owner.base
    assert owner.size < raw.size / 3
    with Store(tmp_path) as store:
        (sid,) = store.add_segments([kept])
    with Store(tmp_path, create=False) as store:  # a fresh store: no cache
        (back,) = store.get_segments([sid])
    assert back.obs.dtype == np.uint8 and np.array_equal(back.obs, raw)
    db = sqlite3.connect(tmp_path / "rlhp.sqlite")
    (blob_bytes,) = db.execute("SELECT length(obs) FROM segments WHERE id = ?", (sid,)).fetchone()
    db.close()
    assert blob_bytes < raw.nbytes / 8, f"{blob_bytes} bytes for {raw.nbytes} of frames"


def test_frames_that_are_not_stacked_round_trip_too(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    grids = rng.integers(0, 2, (25, 4, 10, 10), dtype=np.uint8)
    flags = rng.integers(0, 2, (25, 6, 10, 10)).astype(bool)
    with Store(tmp_path) as store:
        ids = store.add_segments(
            [
                Segment(a, np.zeros(25, dtype=np.int64), np.zeros(25, np.float32))
                for a in (grids, flags)
            ]
        )
    with Store(tmp_path, create=False) as store:
        a, b = store.get_segments(ids)
    assert a.obs.dtype == np.uint8 and np.array_equal(a.obs, grids)
    assert b.obs.dtype == np.bool_ and np.array_equal(b.obs, flags)


# -- the label window -----------------------------------------------------------------------


def test_fitting_keeps_only_the_most_recent_labels(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    with Store(tmp_path) as store:
        segs = [
            Segment(
                rng.integers(0, 2, (5, 4, 10, 10), dtype=np.uint8),
                np.zeros(5, dtype=np.int64),
                np.full(5, float(k), np.float32),
            )  # fmt: skip
            for k in range(20)
        ]
        ids = store.add_segments(segs)
        queries = store.add_queries(
            [(ids[2 * q], ids[2 * q + 1]) for q in range(10)], None, "random", 0
        )
        env = PRESETS[MINATAR].make_env()
        model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
        env.close()
        fitter = RewardFitter(store, model, tmp_path / "models", 0.0, window=3)
        for q in queries[:6]:
            store.add_label(q, Judgement.from_answer("right"), "oracle")
        data = fitter.dataset()
        assert data is not None and len(data) == 3
        assert set(data.true_right.tolist()) == {35.0, 45.0, 55.0}, "labels 4-6, not 1-3"
        for q in queries[6:]:
            store.add_label(q, Judgement.from_answer("left"), "oracle")
        data = fitter.dataset()
        assert data is not None and len(data) == 3 and fitter.n_labels == 10
        assert set(data.true_left.tolist()) == {70.0, 80.0, 90.0}
        assert len(fitter._pairs) == 3, "older labels' segments are let go"


# -- clips for people -----------------------------------------------------------------------


@pytest.mark.parametrize("env_id", [MINATAR, BREAKOUT])
def test_pixel_clips_are_enlarged_game_frames(env_id: str, tmp_path: Path) -> None:
    env = get_preset(env_id).make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    seg = step_segment(env, 25, segment_id=1)
    env.close()
    renderer = ClipRenderer(tmp_path, env_id)
    try:
        clip = renderer.clip(seg)
    finally:
        renderer.close()
    assert clip.kind == "pixels" and clip.width >= 200 and clip.height >= 200
    from PIL import Image

    sheet = np.asarray(Image.open(tmp_path / "clips" / clip.name).convert("RGB"))
    first = sheet[: clip.height, : clip.width].astype(int)
    if env_id == MINATAR:  # objects in colour on black
        assert (first.max(-1) - first.min(-1)).max() > 60
    else:  # the newest grayscale frame
        newest = np.kron(seg.obs[0, -1], np.ones((clip.height // 84, clip.width // 84)))
        assert np.abs(first.mean(-1) - newest).mean() < 10


def test_the_page_serves_a_pixel_clip(tmp_path: Path) -> None:
    from test_web_api import Client, make_run, start_server

    make_run(tmp_path, n_segments=3, n_queries=2, steps=25, env_id=MINATAR)
    server = start_server(tmp_path, clip_size=256)
    try:
        client = Client(server)
        status, query = client.next("ann")
        assert status == 200 and query["clips"][0]["kind"] == "pixels"
        assert query["clips"][0]["width"] >= 200 and query["clips"][0]["frames"] == 25
        status, headers, body = client.get(query["clips"][0]["url"])
        assert status == 200 and headers["Content-Type"] == "image/jpeg" and len(body) > 1000
    finally:
        server.stop()


# -- runs -----------------------------------------------------------------------------------


def test_atari_and_minatar_start_with_no_other_option() -> None:
    parser = build_parser()
    pong = config_from_args(parser.parse_args(["train", "--env", PONG]))
    assert (pong.algo, pong.steps, pong.labels, pong.initial_labels) == ("a2c", 10**7, 5500, 500)
    assert pong.label_window == 3000 and pong.initial_fraction() == pytest.approx(500 / 5500)
    # The paper's 64 pairs a minibatch, through the CNN 8 at a time (memory, not the step).
    assert (pong.fit.batch_size, pong.fit.micro_batch) == (64, 8)
    assert pong.run_dir == "runs/ALE-Pong-v5-s0"
    plan = plan_run(pong)
    assert plan.preset.n_envs == 16 and plan.preset.policy == "CnnPolicy"
    assert plan.preset.label_rate_c == 5e6 and plan.preset.reward_std == 0.05
    assert plan.preset.segment_steps == 25
    minatar = config_from_args(parser.parse_args(["train", "--env", MINATAR, "--labels", "300"]))
    assert minatar.labels == 300 and minatar.algo == "ppo"
    assert plan_run(minatar).preset.reward_std == 0.3  # the games' own scale, not Atari's 0.05
    # Games are evaluated on the sampled policy (RL Baselines3 Zoo's way), MuJoCo's on the mean.
    assert not pong.eval_deterministic and not minatar.eval_deterministic
    greedy = parser.parse_args(["train", "--env", MINATAR, "--eval-policy", "deterministic"])
    assert config_from_args(greedy).eval_deterministic
    baseline = config_from_args(parser.parse_args(["train", "--env", PONG, "--reward", "true"]))
    assert baseline.reward == "true"
    mujoco = config_from_args(parser.parse_args(["train"]))
    assert (mujoco.env_id, mujoco.steps, mujoco.labels) == ("HalfCheetah-v5", 200_000, 700)
    assert mujoco.fit.micro_batch is None and mujoco.eval_deterministic


@pytest.mark.slow
def test_short_minatar_run_learns_a_reward_that_beats_chance(tmp_path: Path) -> None:
    # Few, short fits (a CNN fit step is the cost here), on the run's real segments.
    fit = RewardFitConfig(batch_size=16, max_steps_per_fit=15, pretrain_epochs=40)
    cfg = TrainConfig.for_env(
        MINATAR, steps=8_000, labels=120, initial_labels=60, run_dir=str(tmp_path / "run"),
        sync=True, progress=False, tensorboard=False, eval_every=100_000, final_eval_episodes=2,
        round_every=2_000, fit=fit,
    )  # fmt: skip
    summary = train(cfg)
    assert summary["labels_used"] == 120
    assert summary["reward_val_accuracy"] > 0.65, summary
    with Store(tmp_path / "run", create=False) as store:
        (seg,) = store.get_segments([store.labels()[0].segment_ids[0]])
    assert seg.obs.dtype == np.uint8 and seg.obs.shape == (25, 4, 10, 10)


@pytest.mark.slow
def test_short_pong_run_trains_a2c_on_the_cnn_reward(tmp_path: Path) -> None:
    fit = RewardFitConfig(pretrain_epochs=2, epochs_per_fit=1, max_steps_per_fit=1, batch_size=4)
    cfg = TrainConfig.for_env(
        PONG, steps=1_600, labels=8, initial_labels=6, run_dir=str(tmp_path / "pong"), sync=True,
        progress=False, tensorboard=False, eval_every=10**6, final_eval_episodes=1, fit=fit,
        pool_size=40, round_every=800,
    )  # fmt: skip
    summary = train(cfg)
    assert summary["algo"] == "a2c" and summary["env_steps"] == 1600
    assert summary["labels_used"] == 8 and summary["reward_model_version"] >= 2
    config = json.loads((tmp_path / "pong" / "config.json").read_text())
    assert config["label_window"] == 3000 and config["device"] == "auto"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--device", "tpu"], "unknown --device 'tpu'"),
        (["--pretrain-epochs", "0"], "--pretrain-epochs must be positive"),
        (["--label-window", "0"], "--label-window must be positive"),
        (["--initial-labels", "-1"], "--initial-labels must be non-negative"),
    ],
)
def test_bad_pixel_options_are_one_line_errors(args, message, tmp_path, capsys) -> None:
    from rlhp.cli import main

    run_dir = tmp_path / "run"
    assert main(["train", "--env", MINATAR, "--run-dir", str(run_dir), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not run_dir.exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the machine without a GPU")
def test_cuda_without_a_gpu_is_refused_before_the_run_directory(tmp_path, capsys) -> None:
    from rlhp.cli import main

    run_dir = tmp_path / "run"
    assert main(["train", "--env", MINATAR, "--device", "cuda", "--run-dir", str(run_dir)]) == 2
    assert "no CUDA GPU" in capsys.readouterr().err and not run_dir.exists()
    cfg = TrainConfig.for_env(MINATAR, run_dir=str(run_dir))
    from rlhp.agents.factory import resolve_device

    assert resolve_device(cfg.device, plan_run(cfg).preset) == "cpu", "auto: the CPU here"


def test_the_true_reward_baseline_sees_each_game_as_an_episode() -> None:
    # --reward true on endless play: RL as usual, a game over ends the agent's episode (with the
    # game's last frame), and the reward is the game's score; r̂'s agent never sees the end.
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rlhp.envs.reward_wrapper import LearnedRewardVecEnv

    def run(reward_fn, show_game_ends=False):
        venv = LearnedRewardVecEnv(
            DummyVecEnv([PRESETS[MINATAR].make_env]), reward_fn, 25, show_game_ends=show_game_ends
        )
        venv.seed(0)
        venv.reset()
        seen = []
        for _ in range(1990):  # inside the preset's 2,000-step horizon
            obs, rewards, dones, infos = venv.step(np.zeros(1, dtype=int))
            seen.append((obs[0], float(rewards[0]), bool(dones[0]), infos[0]))
        venv.close()
        return seen

    baseline = run(None)
    over = [s for s in baseline if s[3].get("game_over")]
    assert over and all(done for _, _, done, _ in over)
    assert not any(done for _, _, done, info in baseline if not info.get("game_over"))
    for obs, reward, _, info in over:
        assert reward == info["true_reward"] and info["TimeLimit.truncated"] is False
        assert info["terminal_observation"].shape == obs.shape
        assert not np.array_equal(info["terminal_observation"], obs), "the next game's start"

    def r_hat(obs, act):
        return np.full(len(obs), 0.25, dtype=np.float32)

    learned = run(r_hat)
    assert not any(done for _, _, done, _ in learned), "r̂'s agent plays on, endlessly"
    # --show-game-ends: r̂'s agent gets the baseline's episodes, and r̂ on every step of them.
    shown = run(r_hat, show_game_ends=True)
    assert [done for _, _, done, _ in shown] == [done for _, _, done, _ in baseline]
    assert all(reward == 0.25 for _, reward, _, _ in shown)
    for (_, _, _, info), (_, _, _, seen) in zip(shown, baseline, strict=True):
        if info.get("game_over"):
            assert np.array_equal(info["terminal_observation"], seen["terminal_observation"])
            assert info["TimeLimit.truncated"] is False


def test_show_game_ends_is_an_option_of_endless_learned_runs(tmp_path, capsys) -> None:
    from rlhp.cli import main

    cases = [
        (["--env", "Pendulum-v1"], "Pendulum-v1 has no endless play"),
        (["--env", MINATAR, "--reward", "true"], "a --reward true run always sees"),
    ]
    for args, message in cases:
        run_dir = tmp_path / "run"
        assert main(["train", *args, "--show-game-ends", "--run-dir", str(run_dir)]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1
        assert not run_dir.exists()
    cfg = TrainConfig.for_env(MINATAR, show_game_ends=True)
    assert plan_run(cfg).cfg.show_game_ends and not TrainConfig.for_env(MINATAR).show_game_ends


def test_end_penalty_is_an_option_of_the_games_only(tmp_path, capsys) -> None:
    from rlhp.cli import main

    cfg = TrainConfig.for_env(MINATAR, end_penalty=-1.0)
    wrap = cfg.preset().wrap
    assert wrap is not None and wrap.keywords["end_penalty"] == -1.0  # type: ignore[attr-defined]
    assert PRESETS[MINATAR].wrap.keywords["end_penalty"] == -10.0  # type: ignore[union-attr]
    run_dir = tmp_path / "run"
    args = ["train", "--env", "Pendulum-v1", "--end-penalty", "-1", "--run-dir", str(run_dir)]
    assert main(args) == 2
    assert "no game end to penalise" in capsys.readouterr().err and not run_dir.exists()
