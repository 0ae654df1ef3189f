"""What a finished run gives back: videos, evaluation, status, and its r̂ for other agents."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import rlhp
from rlhp.agents.factory import hyperparameters
from rlhp.cli import main
from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.envs.presets import get_preset
from rlhp.envs.reward_wrapper import LearnedRewardVecEnv
from rlhp.loop.evaluation import EVAL_FIELDS, EvalLog, evaluate, evaluate_reward, random_policy
from rlhp.loop.run import train
from rlhp.reward import make_reward_model
from rlhp.store import Store
from rlhp.store.rundir import RunDir

# Measured: at 4,000 steps and 20 labels r̂ was too weak for a fresh PPO to beat a random policy
# in 16k steps (-1227 vs -1146); at 12,000 steps and 60 labels it beats it by ~400 (-738).
PENDULUM = dict(env_id="Pendulum-v1", steps=12_000, labels=60, sync=True, eval_every=4000,
                checkpoint_every=4000, progress=False)  # fmt: skip


def rlhp_cli(*args: str, env: dict[str, str] | None = None, timeout: float = 300):
    return subprocess.run(
        [sys.executable, "-m", "rlhp.cli", *args],
        capture_output=True, text=True, timeout=timeout, env=env,
    )  # fmt: skip


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, pattern: str) -> None:
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.startswith("rlhp: error:")]
    assert len(lines) == 1, err
    assert pattern in lines[0], lines[0]
    assert "Traceback" not in err


def decoded_frames(path: Path) -> tuple[int, float, tuple[int, ...]]:
    """Decode the whole file: the frame count, the frame rate and a frame's shape."""
    reader = imageio.get_reader(str(path), format="FFMPEG")
    try:
        fps = float(reader.get_meta_data()["fps"])
        n, shape = 0, ()
        for frame in reader:
            n, shape = n + 1, frame.shape
    finally:
        reader.close()
    return n, fps, shape


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("runs") / "pendulum"
    train(TrainConfig(run_dir=str(run_dir), **PENDULUM))
    return run_dir


@pytest.fixture(scope="module")
def inverted_pendulum(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("runs") / "inverted"
    train(
        TrainConfig(env_id="InvertedPendulum-v5", steps=1000, labels=10, sync=True,
                    eval_every=10**6, checkpoint_every=10**6, final_eval_episodes=2,
                    run_dir=str(run_dir), progress=False)
    )  # fmt: skip
    return run_dir


# -- video --------------------------------------------------------------------------------------


@pytest.mark.slow
def test_video_of_a_classic_control_task_has_one_frame_per_step(pendulum, tmp_path, capsys):
    one = tmp_path / "one-episode.mp4"
    code, out, err = run_main(capsys, "video", str(pendulum), "--episodes", "1", "--out", str(one))
    assert code == 0, err
    assert decoded_frames(one)[:2] == (200, 20.0)  # Pendulum: 200-step episodes, dt = 0.05 s
    assert "r̂" in out  # the run learned a reward: its return is reported (and drawn)

    short = tmp_path / "short.mp4"
    code, _, err = run_main(capsys, "video", str(pendulum), "--seconds", "3", "--out", str(short))
    assert code == 0, err
    n, fps, shape = decoded_frames(short)
    assert (n, fps) == (60, 20.0)
    assert shape[0] % 16 == 0 and shape[1] % 16 == 0 and shape[0] > 500  # frame + text panel

    # Two episodes, cut at 12 s: the second episode goes on across the horizon, then stops.
    both = tmp_path / "both.mp4"
    args = ("--episodes", "2", "--seconds", "12", "--out", str(both))
    code, _, err = run_main(capsys, "video", str(pendulum), *args)
    assert code == 0, err
    assert decoded_frames(both)[0] == 240


@pytest.mark.slow
def test_video_of_a_mujoco_task_and_of_an_older_checkpoint(
    inverted_pendulum, pendulum, tmp_path, capsys
):
    out = tmp_path / "inverted.mp4"
    code, _, err = run_main(
        capsys, "video", str(inverted_pendulum), "--seconds", "2", "--out", str(out)
    )
    assert code == 0, err
    n, fps, shape = decoded_frames(out)
    assert (n, fps) == (50, 25.0)  # InvertedPendulum: dt = 0.04 s
    frame = imageio.get_reader(str(out), format="FFMPEG").get_data(10)
    assert frame[:480].std() > 5  # the scene was rendered, not a blank frame

    # Default output path, an older checkpoint of the other run.
    code, text, err = run_main(
        capsys, "video", str(pendulum), "--checkpoint", "8000", "--seconds", "1"
    )
    assert code == 0, err
    written = pendulum / "videos" / "policy-step-0000008000.mp4"
    assert str(written) in text and decoded_frames(written)[0] == 20


def test_gif_is_small_and_loops(pendulum, tmp_path, capsys):
    out = tmp_path / "clip.gif"
    code, _, err = run_main(
        capsys, "video", str(pendulum), "--gif", "--seconds", "2", "--out", str(out)
    )
    assert code == 0, err
    with Image.open(out) as gif:
        # 40 steps at 20 steps/s, every second frame (at most 15 frames/s), 320 px wide.
        assert gif.n_frames == 20 and gif.width == 320
        assert gif.info.get("loop") == 0 and gif.info.get("duration") == 100


# -- evaluate -----------------------------------------------------------------------------------


def test_evaluate_reproduces_the_final_evaluation(pendulum, capsys):
    summary = json.loads((pendulum / "summary.json").read_text())
    code, out, err = run_main(capsys, "evaluate", str(pendulum), "--as-final", "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["true_return"] == summary["true_return"]
    assert result["true_return_std"] == summary["true_return_std"]
    assert result["env_steps"] == 12_000 and len(result["episodes"]) == 10

    # The same by hand: the k-th evaluation has seed + 100,000 + 1,000 k; the final one is last.
    with open(pendulum / "evaluations.csv") as fh:
        evals = list(csv.DictReader(fh))
    seed = 0 + 100_000 + 1000 * (len(evals) - 1)
    code, out, err = run_main(
        capsys, "evaluate", str(pendulum), "--seed", str(seed), "--episodes", "10", "--json"
    )
    assert code == 0, err
    assert json.loads(out)["true_return"] == float(evals[-1]["true_return_mean"])

    # Fresh seeds by default: other episodes, and a table.
    code, out, err = run_main(capsys, "evaluate", str(pendulum), "--episodes", "3")
    assert code == 0, err
    assert "mean" in out and len(out.strip().splitlines()) == 2 + 3 + 1


@pytest.mark.slow
def test_a_longer_run_is_the_same_run_up_to_the_shorter_runs_end(tmp_path):
    # Hopper with PPO (VecNormalize's statistics included): a run of 1,024 steps and one of
    # 2,048 that evaluates on another schedule hold the same policy at step 1,024. So runs of
    # different lengths differ at equal steps only in their evaluations' episodes (the k-th
    # evaluation's seeds), never in what was learned.
    def run(name: str, steps: int, eval_every: int) -> Path:
        cfg = TrainConfig.for_env(
            "Hopper-v5", algo="ppo", reward="true", steps=steps, eval_every=eval_every,
            checkpoint_every=1024, eval_episodes=1, final_eval_episodes=1, sync=True,
            progress=False, run_dir=str(tmp_path / name),
        )  # fmt: skip
        train(cfg)
        return tmp_path / name / "checkpoints" / "step-0000001024"

    short, long = run("short", 1024, 512), run("long", 2048, 1024)
    import torch

    weights = [torch.load(d / "agent.pt", weights_only=True)["params"] for d in (short, long)]
    for name, tensor in weights[0]["policy"].items():
        assert torch.equal(tensor, weights[1]["policy"][name]), name  # the weights, bit for bit
    stats = [dict(np.load(d / "normalizer.npz")) for d in (short, long)]
    assert stats[0].keys() == stats[1].keys()
    for name, array in stats[0].items():
        np.testing.assert_array_equal(array, stats[1][name], err_msg=name)


def test_evaluate_an_older_checkpoint(pendulum, capsys):
    code, out, err = run_main(
        capsys, "evaluate", str(pendulum), "--checkpoint", "8000", "--episodes", "2", "--json"
    )
    assert code == 0, err
    result = json.loads(out)
    assert result["checkpoint"] == "step-0000008000" and result["env_steps"] == 8000


def test_evaluate_a_sampled_policy_reproducibly(pendulum, capsys):
    args = ("evaluate", str(pendulum), "--seed", "7", "--episodes", "3", "--json")
    runs = []
    for policy in ("sampled", "sampled", "deterministic"):
        code, out, err = run_main(capsys, *args, "--eval-policy", policy)
        assert code == 0, err
        runs.append(json.loads(out))
    sampled, again, deterministic = ([e["true_return"] for e in r["episodes"]] for r in runs)
    assert runs[0]["policy"] == "sampled" and runs[2]["policy"] == "deterministic"
    assert sampled == again  # the draws are seeded by the evaluation's seed
    assert sampled != deterministic  # and they are draws: Pendulum's Gaussian actions
    with pytest.raises(SystemExit) as exit_:
        main([*args, "--eval-policy", "greedy"])
    assert exit_.value.code == 2 and "invalid choice: 'greedy'" in capsys.readouterr().err


def test_a_sampled_evaluation_leaves_the_runs_own_draws_alone(pendulum):
    import torch

    run = rlhp.load(pendulum)
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    evaluate(run.preset, lambda obs: run.predict(obs, deterministic=False), 2, 5)
    assert torch.equal(torch.rand(3), expected)


def pendulum_reward(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Pendulum-v1's own reward, read from the observation before the step and the action."""
    theta = np.arctan2(obs[:, 1], obs[:, 0])
    torque = np.clip(actions[:, 0], -2.0, 2.0)
    return -(theta**2 + 0.1 * obs[:, 2] ** 2 + 0.001 * torque**2)


def test_the_reward_correlation_on_the_policys_states_reads_r_hat_against_the_true_reward():
    preset = get_preset("Pendulum-v1")
    policy = random_policy(preset, 3)
    returns, same = evaluate_reward(preset, policy, 3, 7, pendulum_reward, 25)
    assert same > 0.999  # r̂ is the true reward
    # r̂ draws nothing: the returns are evaluate's, episode for episode.
    assert np.array_equal(returns, evaluate(preset, random_policy(preset, 3), 3, 7))
    _, opposite = evaluate_reward(
        preset, random_policy(preset, 3), 3, 7, lambda o, a: -pendulum_reward(o, a), 25
    )
    assert opposite < -0.999
    _, flat = evaluate_reward(
        preset, random_policy(preset, 3), 3, 7, lambda o, a: np.zeros(len(a)), 25
    )
    assert np.isnan(flat)


def test_a_reward_model_read_at_evaluation_leaves_a_sampling_policys_draws_alone():
    import torch

    preset = get_preset("Pendulum-v1")
    env = preset.make_env()
    model = make_reward_model(env.observation_space, env.action_space, TrainConfig().fit)
    env.close()

    def sampling(obs: np.ndarray) -> np.ndarray:  # draws from torch, as a sampled policy does
        return (torch.rand(len(obs), 1) * 4 - 2).numpy()

    expected = evaluate(preset, sampling, 2, 5)
    returns, r = evaluate_reward(preset, sampling, 2, 5, model.predict, 25)
    assert np.array_equal(returns, expected) and -1.0 <= r <= 1.0

    def drawing(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:  # what must not happen
        return torch.rand(len(obs)).numpy()

    assert not np.array_equal(evaluate_reward(preset, sampling, 2, 5, drawing, 25)[0], expected)


def test_a_learned_runs_curve_has_its_rewards_correlation_at_each_evaluation(pendulum):
    with open(pendulum / "evaluations.csv") as fh:
        rows = list(csv.DictReader(fh))
    values = [float(r["reward_true_correlation"]) for r in rows]
    assert len(values) == 3 and all(-1.0 <= v <= 1.0 for v in values)
    # A fit on 60 labels of Pendulum reads the true reward well on the policy's states.
    assert values[-1] > 0.5
    lines = (pendulum / "progress.jsonl").read_text().splitlines()
    curve = [json.loads(line) for line in lines if '"true_return_mean"' in line]
    assert [c["reward_true_correlation"] for c in curve][-3:] == values


def test_a_curve_begun_before_the_correlation_column_keeps_its_columns(tmp_path):
    rundir = RunDir(tmp_path)
    old = EVAL_FIELDS[:5]
    rundir.evaluations.write_text(",".join(old) + "\n" + "1000,5,-10.0,1.0,3.0\n")
    log = EvalLog(rundir)
    log.append({"env_steps": 2000, "labels_used": 9, "true_return_mean": -8.0,
                "true_return_std": 0.5, "wall_seconds": 6.0, "reward_true_correlation": 0.7})  # fmt: skip
    with open(rundir.evaluations) as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == old and [r["true_return_mean"] for r in rows] == ["-10.0", "-8.0"]
    assert log.drop_after(1000) == 1
    assert rundir.evaluations.read_text().splitlines() == [",".join(old), "1000,5,-10.0,1.0,3.0"]


# -- status -------------------------------------------------------------------------------------


def test_status_of_a_finished_run(pendulum, capsys):
    code, out, err = run_main(capsys, "status", str(pendulum), "--json")
    assert code == 0, err
    status = json.loads(out)
    assert status["state"] == "finished"
    assert (status["env_steps"], status["steps_budget"]) == (12_000, 12_000)
    assert (status["labels_given"], status["labels_budget"]) == (60, 60)
    assert status["reward_version"] is not None and status["reward_val_accuracy"] is not None
    assert [int(e["env_steps"]) for e in status["evaluations"]] == [4000, 8000, 12_000]
    assert status["checkpoints"] == [8000, 12_000]
    code, out, err = run_main(capsys, "status", str(pendulum))
    assert code == 0, err
    assert "60 given" in out and "finished" in out


def test_status_of_an_unfinished_true_reward_run_counts_its_evaluated_steps(tmp_path, capsys):
    run_dir = tmp_path / "true"
    train(TrainConfig(env_id="Pendulum-v1", steps=2000, reward="true", eval_every=1000,
                      checkpoint_every=10_000, progress=False, run_dir=str(run_dir)))  # fmt: skip
    (run_dir / "summary.json").unlink()  # as if it had been stopped after its last evaluation
    code, out, err = run_main(capsys, "status", str(run_dir), "--json")
    assert code == 0, err
    status = json.loads(out)
    assert status["state"] != "finished" and status["env_steps"] == 2000
    assert status["steps_per_second"] > 0


@pytest.mark.slow
def test_status_of_a_live_run_shows_its_label_count(tmp_path, capsys):
    run_dir = tmp_path / "live"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", "train", "--env", "Pendulum-v1", "--steps", "200000",
         "--labels", "300", "--run-dir", str(run_dir), "--no-progress"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    watch = None
    try:
        deadline = time.time() + 240
        store = None
        while time.time() < deadline:
            assert proc.poll() is None, "the run ended early"
            if store is None and (run_dir / "rlhp.sqlite").exists():
                store = Store(run_dir, create=False)
            if watch is None and store is not None:
                code, _, _ = run_main(capsys, "status", str(run_dir), "--json")
                if code == 0:
                    # `status --watch` of the live run, started as soon as the run has a status:
                    # its start-up overlaps the wait for the first label (read further down).
                    # SIGINT as a terminal's.
                    watch = subprocess.Popen(
                        [sys.executable, "-m", "rlhp.cli", "status", str(run_dir), "--watch"],
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                    )  # fmt: skip
            if store is not None and store.count_labels() > 0:
                break
            time.sleep(0.5)
        assert store is not None and store.count_labels() > 0, "no label within 240 s"
        # Labels keep coming: compare with the store's count when it held still around status.
        for _ in range(100):
            before = store.count_labels()
            code, out, err = run_main(capsys, "status", str(run_dir), "--json")
            assert code == 0, err
            status = json.loads(out)
            if store.count_labels() == before:
                break
            time.sleep(0.1)
        else:
            pytest.fail("the label count never held still around a status call")
        assert status["labels_given"] == before > 0
        assert status["state"] == "running" and status["writer_pid"] == proc.pid
        assert status["labels_asked"] >= status["labels_given"]
        assert 0 < status["env_steps"] < 200_000 and status["mode"] == "async"

        assert watch is not None and watch.stdout is not None
        refreshes = 0
        for line in watch.stdout:  # until it has shown the run twice
            refreshes += line.startswith("env steps")
            if refreshes == 2:
                break
        watch.send_signal(signal.SIGINT)
        _, err = watch.communicate(timeout=60)
        assert refreshes == 2 and watch.returncode == 0, err
        store.close()
    finally:
        if watch is not None and watch.poll() is None:
            watch.kill()
            watch.wait(30)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)


@pytest.mark.slow
def test_status_follows_a_sync_runs_steps_before_its_first_labels(tmp_path, capsys):
    # Pre-training comes before the first round: the steps must show without one (and before
    # the first evaluation or checkpoint, which also tell how far a run has come).
    run_dir = tmp_path / "pretraining"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", "train", "--env", "Pendulum-v1", "--steps", "200000",
         "--labels", "50", "--pretrain-steps", "100000", "--sync", "--eval-every", "100000",
         "--checkpoint-every", "100000", "--run-dir", str(run_dir), "--no-progress"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        deadline, status = time.time() + 240, None
        while time.time() < deadline:
            assert proc.poll() is None, "the run ended early"
            if (run_dir / "rlhp.sqlite").exists():
                code, out, err = run_main(capsys, "status", str(run_dir), "--json")
                if code == 0:
                    status = json.loads(out)
                    if status["env_steps"] > 0:
                        break
            time.sleep(0.5)
        assert status is not None and status["env_steps"] > 0, "no steps shown within 240 s"
        assert status["labels_given"] == 0 and status["mode"] == "sync"
        assert status["evaluations"] == [] and status["checkpoints"] == []
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)


# -- Python API ---------------------------------------------------------------------------------


def test_load_gives_the_agent_that_the_run_evaluated(pendulum):
    run = rlhp.load(pendulum)
    assert run.env_steps == 12_000 and run.checkpoint.name == "step-0000012000"
    assert run.normalizer is None  # Pendulum's preset trains PPO without VecNormalize
    assert run.reward_model is not None and run.config.env_id == "Pendulum-v1"
    summary = json.loads((pendulum / "summary.json").read_text())
    with open(pendulum / "evaluations.csv") as fh:
        n_evals = len(list(csv.DictReader(fh)))
    returns = evaluate(run.preset, run.predict, 10, 100_000 + 1000 * (n_evals - 1))
    assert float(returns.mean()) == summary["true_return"]
    obs, _ = run.preset.make_env().reset(seed=0)
    assert run.predict(obs).shape == (1,)  # one observation in, one action out
    assert rlhp.load(pendulum, checkpoint=8000).env_steps == 8000


def test_load_of_a_normalised_mujoco_run(inverted_pendulum):
    run = rlhp.load(inverted_pendulum)
    assert run.normalizer is not None and not run.normalizer.training
    obs, _ = run.preset.make_env().reset(seed=0)
    normalised = run.agent.predict(run.normalizer.normalize_obs(obs), deterministic=True)[0]
    assert np.array_equal(run.predict(obs), normalised)
    assert not np.allclose(run.normalizer.normalize_obs(obs), obs)  # it does normalise


def test_learned_reward_gives_the_r_hat_of_the_runs_own_wrapper(pendulum):
    cfg = TrainConfig.from_dict(json.loads((pendulum / "config.json").read_text()))
    preset = get_preset("Pendulum-v1")
    with Store(pendulum, create=False) as store:
        latest = store.latest_model()
    assert latest is not None
    env = preset.make_env()
    model = make_reward_model(env.observation_space, env.action_space, cfg.fit,
                              preset.reward_std, cfg.seed)  # fmt: skip
    model.load(pendulum / "models" / latest["path"])
    venv = LearnedRewardVecEnv(DummyVecEnv([lambda: env]), model.predict, preset.segment_steps)
    venv.seed(7)
    venv.reset()
    wrapped = rlhp.LearnedReward(preset.make_env(), pendulum)
    wrapped.reset(seed=7)
    rng = np.random.default_rng(0)
    r_run, r_wrapper, true_run, true_wrapper = [], [], [], []
    for _ in range(450):  # over two episode ends (200 steps each)
        action = rng.uniform(-2, 2, size=(1, 1)).astype(np.float32)
        _, reward, _, infos = venv.step(action)
        _, r_hat, terminated, truncated, info = wrapped.step(action[0])
        if terminated or truncated:
            wrapped.reset()
        r_run.append(reward[0])
        r_wrapper.append(r_hat)
        true_run.append(infos[0]["true_reward"])
        true_wrapper.append(info["true_reward"])
    assert np.array_equal(np.float32(r_wrapper), np.float32(r_run))
    assert true_wrapper == true_run
    assert not np.allclose(r_wrapper, true_wrapper)  # r̂ really replaced the reward


def test_learned_reward_gives_0_for_a_non_finite_r_hat_as_the_run_did(pendulum, monkeypatch):
    env = rlhp.LearnedReward(get_preset("Pendulum-v1").make_env(), pendulum)
    monkeypatch.setattr(env.reward_model, "predict", lambda o, a: np.array([np.nan], np.float32))
    env.reset(seed=0)
    _, r_hat, _, _, info = env.step(np.zeros(1, np.float32))
    assert r_hat == 0.0 and env.nonfinite_rewards == 1 and np.isfinite(info["true_reward"])


def test_load_reward_model_gives_one_saved_version_of_the_runs_r_hat(pendulum, tmp_path):
    from rlhp.readers.api import load_reward_model

    versions = sorted((pendulum / "models").glob("reward-v*.pt"))
    assert len(versions) >= 2
    obs = np.random.default_rng(0).normal(size=(64, 3)).astype(np.float32)
    actions = np.random.default_rng(1).uniform(-2, 2, size=(64, 1)).astype(np.float32)
    newest = rlhp.LearnedReward(get_preset("Pendulum-v1").make_env(), pendulum).reward_model
    want = newest.predict(obs, actions)
    assert np.array_equal(load_reward_model(pendulum).predict(obs, actions), want)
    first = load_reward_model(pendulum, versions[0]).predict(obs, actions)
    assert not np.allclose(first, want)  # another version is another r̂
    with pytest.raises(RlhpError):
        load_reward_model(tmp_path)


@pytest.mark.slow
def test_ppo_trained_on_the_learned_reward_beats_a_random_policy(pendulum):
    preset = get_preset("Pendulum-v1")
    venv = DummyVecEnv([lambda: rlhp.LearnedReward(preset.make_env(), pendulum)] * 4)
    venv.seed(1)
    agent = PPO("MlpPolicy", venv, seed=1, device="cpu", **hyperparameters("ppo", preset))
    agent.learn(16_384)

    def policy(obs: np.ndarray) -> np.ndarray:
        return agent.predict(obs, deterministic=True)[0]

    trained = evaluate(preset, policy, 10, 555).mean()
    random = evaluate(preset, random_policy(preset, 3), 10, 555).mean()
    # Measured: -738 against -1146; a wrong or constant r̂ leaves PPO no better than random.
    assert trained > random + 200, (trained, random)


def test_import_rlhp_stays_cheap():
    code = (
        "import sys, rlhp\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
        "assert callable(rlhp.load) and 'torch' in sys.modules\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


# -- --video-every ------------------------------------------------------------------------------


@pytest.mark.slow
def test_video_every_writes_clips_and_changes_nothing_else(pendulum, tmp_path):
    run_dir = tmp_path / "with-videos"
    summary = train(TrainConfig(run_dir=str(run_dir), video_every=6000, **PENDULUM))
    clips = sorted(p.name for p in (run_dir / "videos").iterdir())
    assert clips == ["step-0000006000.mp4", "step-0000012000.mp4"]
    assert decoded_frames(run_dir / "videos" / clips[0])[:2] == (200, 20.0)  # 10 s at 20 steps/s

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (events,) = {p.parent for p in (run_dir / "tb").rglob("events.out.tfevents.*")}
    acc = EventAccumulator(str(events), size_guidance={"images": 0}).Reload()
    assert [e.step for e in acc.Images("policy/video")] == [6000, 12_000]

    # The same run without clips: the same labels, reward model and returns.
    plain = json.loads((pendulum / "summary.json").read_text())
    for key in ("true_return", "labels_used", "reward_val_accuracy", "reward_true_correlation"):
        assert summary[key] == plain[key], key

    def curve(d: Path) -> list[str]:
        with open(d / "evaluations.csv") as fh:
            return [row["true_return_mean"] for row in csv.DictReader(fh)]

    assert curve(run_dir) == curve(pendulum)


@pytest.mark.slow
def test_video_every_without_a_renderer_warns_and_the_run_goes_on(tmp_path, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "disable")  # Gymnasium reads it when it first renders
    cfg = TrainConfig(env_id="InvertedPendulum-v5", steps=1000, labels=10, sync=True,
                      eval_every=10**6, checkpoint_every=10**6, final_eval_episodes=1,
                      video_every=400, run_dir=str(tmp_path / "run"), progress=False)  # fmt: skip
    with pytest.warns(UserWarning, match="--video-every: cannot render InvertedPendulum-v5"):
        summary = train(cfg)
    assert summary["env_steps"] == 1000
    assert not (tmp_path / "run" / "videos").exists()


# -- bad input ----------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("command", ["video", "evaluate", "status"])
def test_not_a_run_directory(tmp_path, command):
    proc = rlhp_cli(command, str(tmp_path))
    assert_one_line_error(proc.returncode, proc.stderr, "is not an rlhp run directory")


@pytest.mark.parametrize(
    "args, message",
    [
        (["video", "--checkpoint", "123"], "no checkpoint at step 123 (it has: 8000, 12000)"),
        (["evaluate", "--checkpoint", "123"], "no checkpoint at step 123"),
        (["video", "--episodes", "0"], "--episodes must be positive"),
        (["video", "--seconds", "-1"], "--seconds must be positive"),
        (["evaluate", "--episodes", "0"], "--episodes must be positive"),
        (["evaluate", "--as-final", "--seed", "3"], "--as-final sets the seeds"),
    ],
)
def test_bad_input_is_one_line(pendulum, capsys, args, message):
    command, *rest = args
    code, _, err = run_main(capsys, command, str(pendulum), *rest)
    assert_one_line_error(code, err, message)


def test_a_run_without_checkpoints(pendulum, tmp_path, capsys):
    copy = tmp_path / "no-checkpoints"
    shutil.copytree(pendulum, copy)
    shutil.rmtree(copy / "checkpoints")
    for command in ("video", "evaluate"):
        code, _, err = run_main(capsys, command, str(copy))
        assert_one_line_error(code, err, "has no checkpoint yet")
    code, _, err = run_main(capsys, "evaluate", str(copy), "--as-final")
    assert_one_line_error(code, err, "has no checkpoint yet")


@pytest.mark.parametrize(
    "gl, message",
    [("disable", "cannot render InvertedPendulum-v5"), ("no-such-gl", "cannot render: ")],
)
@pytest.mark.slow
def test_no_renderer(inverted_pendulum, tmp_path, gl, message):
    env = dict(os.environ, MUJOCO_GL=gl)
    proc = rlhp_cli("video", str(inverted_pendulum), "--out", str(tmp_path / "x.mp4"), env=env)
    assert_one_line_error(proc.returncode, proc.stderr, message)
    assert not list(tmp_path.iterdir())  # not even a half-written file


def test_learned_reward_refuses_another_task(pendulum):
    with pytest.raises(RlhpError, match="reward model takes observations"):
        rlhp.LearnedReward(gym.make("CartPole-v1"), pendulum)


def test_the_writer_is_alive_while_it_holds_the_lock_and_a_reused_pid_is_not(tmp_path):
    # The answer is the run's lock itself, not the pid written in it.
    import socket

    from rlhp.readers.inspection import RunStatus, _writer, format_status
    from rlhp.store.rundir import RunDir, RunLock

    rundir = RunDir(tmp_path / "run")
    with RunLock(rundir) as lock:
        lock.announce()
        assert _writer(rundir.lock) == (os.getpid(), True)
        with pytest.raises(RlhpError, match="is in use"):  # asking did not open the lock
            RunLock(rundir).acquire()
    # Released, the lock file still names this pid, which is alive: only a reused pid now.
    assert json.loads(rundir.lock.read_text())["pid"] == os.getpid()
    assert _writer(rundir.lock) == (os.getpid(), False)
    # Another process holds it (a writer in another process, here not yet announced).
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import fcntl, sys, time; f = open(sys.argv[1], 'a+'); "
         "fcntl.flock(f.fileno(), fcntl.LOCK_EX); print('held', flush=True); time.sleep(60)",
         str(rundir.lock)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    ended = subprocess.Popen([sys.executable, "-c", "pass"])
    ended.wait()
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        assert _writer(rundir.lock)[1] is True
        # A resume that holds the lock before it writes its pid: the pid written there is a
        # crashed writer's, gone, and is not shown as the live writer.
        written = rundir.lock.read_text()
        gone = {"pid": ended.pid, "host": socket.gethostname(), "since": time.time() - 60}
        rundir.lock.write_text(json.dumps(gone))
        assert _writer(rundir.lock) == (None, True)
        rundir.lock.write_text("")  # a new run's writer, before it writes anything
        assert _writer(rundir.lock) == (None, True)
        rundir.lock.write_text(written)
    finally:
        holder.kill()
        holder.wait()
    assert _writer(rundir.lock) == (os.getpid(), False)
    rundir.lock.write_text("")
    assert _writer(rundir.lock) == (None, None)  # nothing written, nobody holds it
    shown = RunStatus("r", "Hopper-v5", "sac", "learned", "sync", "running", 0, 10)
    shown.writer_alive = True
    assert "; rlhp train starting" in format_status(shown).splitlines()[1]
    shown.writer_pid = 7
    assert "; rlhp train pid 7 alive" in format_status(shown).splitlines()[1]
    rundir.lock.write_text(json.dumps({"pid": 1, "host": socket.gethostname() + "-x", "since": 0}))
    assert _writer(rundir.lock) == (1, None)  # another machine's process: cannot tell


def test_a_writer_starting_while_status_asks_is_not_refused(tmp_path):
    # `rlhp status` takes the lock shared for a moment; a train starting then waits it out.
    import fcntl
    import threading

    from rlhp.store.rundir import RunDir, RunLock

    rundir = RunDir(tmp_path / "run")
    rundir.root.mkdir()
    rundir.lock.touch()
    fd = os.open(rundir.lock, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_SH)  # a status that asks for longer than any does
    threading.Timer(0.08, lambda: os.close(fd)).start()
    lock = RunLock(rundir).acquire()
    assert lock.held
    lock.release()


def test_where_the_lock_cannot_be_asked_the_writer_is_judged_by_its_start_time(
    tmp_path, monkeypatch
):
    # Start times are boot time + uptime, and the boot time moves when the clock is stepped:
    # on a 2-hour run the live writer once seemed to have started 13 s after its lock's "since".
    import socket

    import psutil

    from rlhp.readers import inspection
    from rlhp.readers.inspection import _writer

    monkeypatch.setattr(inspection, "lock_held", lambda path: None)  # e.g. an unreadable lock

    me = psutil.Process()
    lock = tmp_path / "lock"

    def since(seconds_before_start: float) -> tuple[int | None, bool | None]:
        holder = {"pid": me.pid, "host": socket.gethostname()}
        lock.write_text(json.dumps({**holder, "since": me.create_time() - seconds_before_start}))
        return _writer(lock)

    assert since(-5.0) == (me.pid, True)  # announced just after it started, as usual
    assert since(13.0) == (me.pid, True)  # the clock stepped forward since
    assert since(3600.0) == (me.pid, False)  # started an hour after the lock: a reused pid


@pytest.mark.slow
def test_evaluate_as_final_reproduces_a_mujoco_runs_evaluation_exactly(tmp_path, capsys):
    """HalfCheetah's 1,000 steps amplify any difference in the policy's arithmetic: rlhp
    evaluate must compute as the run did (its torch threads), or --as-final is off."""
    cfg = TrainConfig(env_id="HalfCheetah-v5", reward="true", steps=1024, eval_every=100_000,
                      final_eval_episodes=10, progress=False, tensorboard=False,
                      run_dir=str(tmp_path / "run"))  # fmt: skip
    summary = train(cfg)
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    done = subprocess.run(  # a process of its own, as a user's rlhp evaluate is
        [sys.executable, "-m", "rlhp.cli", "evaluate", str(tmp_path / "run"), "--as-final",
         "--json"], capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout)["true_return"] == summary["true_return"]
