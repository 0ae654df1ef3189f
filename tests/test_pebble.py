"""Fewer labels (issue 13): state-entropy pre-training, relabelling, the critic reset, PEBBLE's
settings, and the few-seed statistics of the report."""

from __future__ import annotations

import sqlite3

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC

from rlhp.agents.exploration import StateEntropyReward, knn_distances
from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.feedback.schedule import LabelSchedule
from rlhp.loop.consumers import reset_critic
from rlhp.loop.parts import label_schedule
from rlhp.loop.plan import plan_run
from rlhp.loop.run import Run
from rlhp.reward import make_reward_model
from rlhp.reward.config import RewardFitConfig


def test_knn_distance_against_a_hand_computed_case():
    points = np.array([[0.0], [1.0], [3.0], [6.0], [10.0]])
    # From 4: distances 4, 3, 1, 2, 6 → sorted 1, 2, 3, 4, 6.
    np.testing.assert_allclose(knn_distances(np.array([[4.0]]), points, k=1), [1.0])
    np.testing.assert_allclose(knn_distances(np.array([[4.0]]), points, k=2), [2.0])
    np.testing.assert_allclose(knn_distances(np.array([[4.0]]), points, k=5), [6.0])
    # In 2-d: the 3-4-5 triangle.
    square = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [3.0, 4.0]])
    np.testing.assert_allclose(knn_distances(np.array([[0.0, 0.0]]), square, k=4), [5.0])
    with pytest.raises(ValueError):
        knn_distances(np.zeros((1, 1)), points, k=6)


def test_state_entropy_reward_pays_the_kth_neighbour_distance_over_its_running_std():
    reward = StateEntropyReward(obs_size=1, k=2)
    # Until two states are remembered nothing is paid.
    assert reward(np.array([[0.0]]), None).tolist() == [0.0]
    assert reward(np.array([[1.0]]), None).tolist() == [0.0]
    # Memory {0, 1}: from 3 the 2nd nearest is 0, distance 3; from 10, distance 10 (in one call
    # the two do not see each other). Running std of {3, 10} is 3.5.
    paid = reward(np.array([[3.0], [10.0]]), None)
    np.testing.assert_allclose(paid, [3.0 / 3.5, 10.0 / 3.5], rtol=1e-6)
    # Now memory {0, 1, 3, 10}: from 2 the 2nd nearest is 1 or 3, distance 1.
    paid = reward(np.array([[2.0]]), None)
    distances = np.array([3.0, 10.0, 1.0])
    np.testing.assert_allclose(paid, [1.0 / distances.std()], rtol=1e-6)
    # A state like those seen earns less than a new one.
    near, far = reward(np.array([[2.1]]), None)[0], reward(np.array([[50.0]]), None)[0]
    assert far > 10 * near


def test_state_entropy_refuses_pixels():
    with pytest.raises(RlhpError, match="pixels"):
        StateEntropyReward(obs_size=4 * 84 * 84)


@pytest.mark.parametrize("output", ["linear", "tanh"])
def test_the_fused_fast_path_matches_torch_for_both_outputs(output):
    env = gym.make("Pendulum-v1")
    fit = RewardFitConfig(hidden=(128, 128, 128), output=output)
    model = make_reward_model(env.observation_space, env.action_space, fit, seed=3)
    rng = np.random.default_rng(0)
    obs, act = rng.normal(size=(200, 3)), rng.normal(size=(200, 1))
    model.update_normalization(obs, act)
    fast, slow = model.predict(obs, act), model.predict_torch(obs, act)
    np.testing.assert_allclose(fast, slow, rtol=1e-4, atol=1e-5)
    if output == "tanh":
        raw = model.net(torch.as_tensor(rng.normal(size=(50, 4)) * 100, dtype=torch.float32))
        assert raw.abs().max() <= 1.0  # each member's raw output is bounded
    env.close()


def test_reset_critic_gives_new_weights_and_a_matching_target_and_keeps_the_actor():
    env = gym.make("Pendulum-v1")
    small = {"net_arch": [32, 32]}
    agent = SAC("MlpPolicy", env, learning_starts=100, batch_size=32, policy_kwargs=small,
                seed=0, device="cpu")  # fmt: skip
    agent.learn(150)  # a few gradient steps: critic and target have drifted apart
    before = [p.detach().clone() for p in agent.critic.parameters()]
    actor = [p.detach().clone() for p in agent.actor.parameters()]
    reset_critic(agent)
    after = list(agent.critic.parameters())
    assert all(not torch.equal(a, b) for a, b in zip(after, before, strict=True) if a.dim() > 1)
    for a, b in zip(agent.critic.parameters(), agent.critic_target.parameters(), strict=True):
        assert torch.equal(a, b)
    assert all(torch.equal(a, b) for a, b in zip(agent.actor.parameters(), actor, strict=True))
    assert agent.critic.optimizer.state == {} or not agent.critic.optimizer.state
    agent.learn(20, reset_num_timesteps=False)  # and it still trains
    env.close()


def test_uniform_schedule_spreads_the_labels_evenly():
    s = LabelSchedule(100, 10_000, initial_fraction=0.1, kind="uniform")
    assert [s.due(t) for t in (0, 2_500, 5_000, 10_000, 20_000)] == [10, 32, 55, 100, 100]


def test_initial_labels_as_a_number_or_a_share_of_the_budget(tmp_path, capsys):
    from rlhp.cli import build_parser, main
    from rlhp.cli.train import config_from_args
    from rlhp.envs.presets import PRESETS

    def initial(env, *extra):
        args = build_parser().parse_args(["train", "--env", env, *extra])
        cfg = config_from_args(args)
        cfg.validate()
        return label_schedule(cfg, PRESETS[env]).initial

    assert initial("Hopper-v5", "--labels", "200") == 50  # the paper's 25%
    assert initial("Hopper-v5", "--labels", "200", "--initial-labels", "50%") == 100
    assert initial("Hopper-v5", "--labels", "350", "--initial-labels", "50%") == 175
    assert initial("Hopper-v5", "--labels", "350", "--initial-labels", "120") == 120
    # Swimmer's and HalfCheetah's presets put half there; the paper's quarter stays one option
    # away, and a method's own share (PEBBLE's 10%) comes over the task's.
    assert initial("Swimmer-v5", "--labels", "700") == 350
    assert initial("Swimmer-v5", "--labels", "700", "--initial-labels", "25%") == 175
    assert initial("Swimmer-v5", "--labels", "700", "--method", "pebble") == 70
    assert initial("HalfCheetah-v5", "--labels", "700") == 350
    assert initial("HalfCheetah-v5", "--labels", "700", "--initial-labels", "25%") == 175
    assert initial("HalfCheetah-v5", "--labels", "700", "--method", "pebble") == 70
    # A share replaces a task's own number of first labels (Atari's 500 of 5,500).
    assert initial("ALE/Pong-v5") == 500
    assert initial("ALE/Pong-v5", "--initial-labels", "10%") == 550
    run_dir = tmp_path / "run"
    for bad, message in (
        ("150%", "must be 0% to 100% of --labels, got 150%"),
        ("half%", "N or P%"),
    ):
        argv = ["train", "--env", "Hopper-v5", "--run-dir", str(run_dir), "--initial-labels", bad]
        try:
            code = main(argv)
        except SystemExit as exit_:  # argparse's own refusal
            code = exit_.code
        assert code == 2
        err = capsys.readouterr().err
        assert message in err and not run_dir.exists()


def test_pebble_method_brings_its_settings_and_options_still_win():
    cfg = TrainConfig.for_env("HalfCheetah-v5", method="pebble")
    assert (cfg.algo, cfg.relabel_replay, cfg.reset_critic, cfg.segment_steps) == (
        "sac", True, True, 50,
    )  # fmt: skip
    assert cfg.fit.hidden == (128, 128, 128) and cfg.fit.output == "tanh"
    assert cfg.pretrain_steps == 9_000 and cfg.schedule == "uniform"
    mine = TrainConfig.for_env("HalfCheetah-v5", method="pebble", pretrain_steps=0)
    assert mine.pretrain_steps == 0
    paper = TrainConfig.for_env("HalfCheetah-v5")
    assert (paper.algo, paper.pretrain_steps, paper.fit.output) == ("ppo", 0, "linear")


def test_reward_net_options_override_the_method_one_setting_at_a_time(capsys):
    from rlhp.cli import build_parser
    from rlhp.cli.train import config_from_args

    def config(*extra):
        args = build_parser().parse_args(["train", "--env", "HalfCheetah-v5", *extra])
        return config_from_args(args)

    linear = config("--method", "pebble", "--reward-output", "linear")
    assert (linear.fit.output, linear.fit.hidden, linear.segment_steps) == (
        "linear", (128, 128, 128), 50,
    )  # fmt: skip
    small = config("--method", "pebble", "--reward-hidden", "64,64")
    assert (small.fit.output, small.fit.hidden) == ("tanh", (64, 64))
    for bad in (
        ["--reward-hidden", "64,0"],
        ["--reward-hidden", "wide"],
        ["--reward-output", "relu"],
    ):
        with pytest.raises(SystemExit) as exit_:
            config(*bad)
        assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "expected positive widths separated by commas" in err and "invalid choice: 'relu'" in err


def _query_steps(run_dir):
    con = sqlite3.connect(run_dir / "rlhp.sqlite")
    try:
        first = con.execute("SELECT MIN(env_step) FROM queries").fetchone()[0]
        starts = [
            r[0]
            for r in con.execute(
                "SELECT s.env_step FROM segments s JOIN query_segments q ON q.segment_id = s.id "
                "JOIN queries u ON u.id = q.query_id WHERE u.env_step = ?",
                (first,),
            )
        ]
    finally:
        con.close()
    return first, starts


@pytest.mark.slow
def test_pretraining_feeds_the_first_queries(tmp_path):
    """With --pretrain-steps the first queries are asked after the pre-training, over its
    segments (later than any the random policy would have made), and the agent had learned on
    the entropy reward by then."""
    common = dict(env_id="Pendulum-v1", steps=6_000, labels=20, sync=True, progress=False,
                  tensorboard=False, eval_every=100_000, final_eval_episodes=1)  # fmt: skip
    plain = TrainConfig(**common, run_dir=str(tmp_path / "plain"))
    pre = TrainConfig(**common, run_dir=str(tmp_path / "pre"), pretrain_steps=3_000)
    for cfg in (plain, pre):
        cfg.fit.pretrain_epochs = 5
    plain_run = Run(plan_run(plain))
    random_steps = plain_run._initial_steps()
    plain_run.execute()
    run = Run(plan_run(pre))
    run.execute()
    assert run.state.pretrain_done
    asked_plain, starts_plain = _query_steps(tmp_path / "plain")
    asked_pre, starts_pre = _query_steps(tmp_path / "pre")
    assert asked_plain == random_steps < 3_000
    assert asked_pre >= 3_000
    assert max(starts_plain) < random_steps
    assert np.mean(np.array(starts_pre) >= random_steps) > 0.5


@pytest.mark.slow
def test_the_return_scale_learnt_in_pretraining_is_not_kept_for_r_hat(tmp_path):
    """VecNormalize's return statistics after pre-training are r̂'s alone: they have counted
    only the steps after it."""
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = TrainConfig(env_id="InvertedPendulum-v5", steps=6_000, labels=20, sync=True,
                      progress=False, tensorboard=False, eval_every=100_000,
                      final_eval_episodes=1, pretrain_steps=4_000, run_dir=str(tmp_path / "r"))  # fmt: skip
    cfg.fit.pretrain_epochs = 5
    run = Run(plan_run(cfg))
    run.execute()
    assert isinstance(run.train_env, VecNormalize) and run.train_env.norm_reward
    # About 2,000 steps of RL after the 4,000 of pre-training (each ends on a whole rollout).
    counted = run.train_env.ret_rms.count
    assert 1_000 < counted < run.state.env_steps - 3_000


@pytest.mark.slow
def test_a_pebble_sac_run_ends_with_every_stored_transition_on_the_final_reward(tmp_path):
    cfg = TrainConfig.for_env(
        "Pendulum-v1", method="pebble", steps=2_000, labels=20, pretrain_steps=800,
        learning_starts=200, round_every=500, segment_steps=25, sync=True, progress=False,
        tensorboard=False, eval_every=100_000, final_eval_episodes=1, run_dir=str(tmp_path / "r"),
    )  # fmt: skip
    cfg.fit.pretrain_epochs = 5
    run = Run(plan_run(cfg))
    run.execute()
    assert run.consumer.relabels >= 2 and len(run.consumer.seconds) == run.consumer.relabels
    buf = run.agent.replay_buffer
    n, envs = buf.pos, buf.n_envs
    assert n * envs >= 1_900  # pre-training's transitions are in the buffer too
    obs = buf.observations[:n].reshape(n * envs, -1)
    actions = buf.actions[:n].reshape(n * envs, -1) * 2.0  # Pendulum's torque is in [-2, 2]
    expected = run.model.predict(obs, actions).reshape(n, envs)
    np.testing.assert_allclose(buf.rewards[:n], expected, rtol=1e-5, atol=1e-6)


def test_pretraining_options_are_checked(tmp_path):
    with pytest.raises(RlhpError, match="reset-critic"):
        TrainConfig(reset_critic=True).validate()
    with pytest.raises(RlhpError, match="leaves nothing"):
        TrainConfig(steps=1000, pretrain_steps=1000).validate()
    with pytest.raises(RlhpError, match="reward true"):
        TrainConfig(reward="true", pretrain_steps=10).validate()
    with pytest.raises(RlhpError, match="learning-starts"):
        TrainConfig(learning_starts=10).validate()
    with pytest.raises(RlhpError, match="method"):
        TrainConfig.for_env("HalfCheetah-v5", method="nope")
