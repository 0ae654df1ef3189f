"""What a run learned, from Python: its agent and reward model, and r̂ as a Gymnasium wrapper.

:func:`load` gives a run's policy (the SB3 model of a checkpoint, with the observation normaliser
it trained under) and its reward model; :class:`LearnedReward` puts the run's r̂ in place of any
env's reward, so that another agent or another library can train on what the teacher taught.

Example:
    >>> import gymnasium as gym
    >>> import rlhp
    >>> run = rlhp.load("runs/pendulum")  # doctest: +SKIP
    >>> env = run.preset.make_env()  # doctest: +SKIP
    >>> obs, _ = env.reset(seed=0)  # doctest: +SKIP
    >>> action = run.predict(obs)  # doctest: +SKIP
    >>> env = rlhp.LearnedReward(gym.make("Pendulum-v1"), "runs/pendulum")  # doctest: +SKIP
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from rlhp.agents.factory import make_agent
from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.envs.observations import Rows
from rlhp.envs.presets import EnvPreset
from rlhp.loop.checkpoints import Checkpoints, RunState
from rlhp.reward import RewardModel, make_reward_model
from rlhp.store import Store
from rlhp.store.rundir import RunDir

log = logging.getLogger(__name__)

# A complete checkpoint's directory (``.tmp`` and ``.old`` ones are being written or replaced).
_CHECKPOINT = re.compile(r"step-(\d{10})")


# Seeds that no run uses (its envs use seed + i, its evaluations seed + 100,000 + 1,000 k): where
# ``rlhp evaluate``, ``rlhp video`` and the clips of --video-every start their episodes.
def open_run(run_dir: str | Path) -> tuple[RunDir, TrainConfig]:
    """The run directory and its saved config; :class:`RlhpError` if it is not a run. A run
    kept without its store (its config and checkpoints: an archived policy) is one too, for
    what needs no store (``rlhp evaluate``, ``rlhp video``, :func:`load`)."""
    rundir = RunDir(run_dir)
    kept = rundir.is_run() or rundir.checkpoints.is_dir()
    if not rundir.root.is_dir() or not kept or not rundir.config.exists():
        raise RlhpError(f"{rundir.root} is not an rlhp run directory")
    try:
        cfg = TrainConfig.from_dict(json.loads(rundir.config.read_text()))
    except (ValueError, TypeError) as exc:
        raise RlhpError(f"cannot read {rundir.config}: {exc}") from None
    cfg.run_dir = str(rundir.root)  # where the run is now (it may have been moved)
    return rundir, cfg


def list_checkpoints(run_dir: str | Path) -> dict[int, Path]:
    """The run's checkpoints that hold a policy, by env step, oldest first."""
    root = RunDir(run_dir).checkpoints
    if not root.is_dir():
        return {}
    found = {}
    for path in root.iterdir():
        match = _CHECKPOINT.fullmatch(path.name)
        if match and any(
            (path / name).is_file() for name in (Checkpoints.AGENT, Checkpoints.POLICY)
        ):
            found[int(match.group(1))] = path
    return dict(sorted(found.items()))


def find_checkpoint(run_dir: str | Path, step: int | None = None) -> Path:
    """The newest checkpoint, or the one at env step ``step``; :class:`RlhpError` if none."""
    found = list_checkpoints(run_dir)
    if not found:
        raise RlhpError(f"{run_dir} has no checkpoint yet")
    if step is None:
        return found[max(found)]
    if step not in found:
        have = ", ".join(str(s) for s in found)
        raise RlhpError(f"{run_dir} has no checkpoint at step {step} (it has: {have})")
    return found[step]


def _reward_model(
    cfg: TrainConfig, preset: EnvPreset, obs_space: gym.Space, act_space: gym.Space, path: Path
) -> RewardModel:
    # make_reward_model seeds torch's global generator (the members' initial weights), which
    # the caller's own process may rely on: the weights are replaced by the file's anyway.
    with torch.random.fork_rng(devices=[]):
        try:
            model = make_reward_model(obs_space, act_space, cfg.fit, preset.reward_std, cfg.seed)
        except TypeError as exc:
            raise RlhpError(str(exc)) from None
    try:
        model.load(path)
    except (OSError, RuntimeError, KeyError) as exc:
        raise RlhpError(f"cannot load the reward model {path}: {exc}") from None
    return model


def latest_reward_path(run_dir: str | Path) -> Path:
    """The file of the run's newest published reward version (``models/reward-vNNNNN.pt``)."""
    return _latest_reward_path(*open_run(run_dir))


def _latest_reward_path(rundir: RunDir, cfg: TrainConfig) -> Path:
    if cfg.reward != "learned":
        raise RlhpError(f"{rundir.root} trained on the true reward: it has no learned reward")
    with Store(rundir.root, create=False) as store:
        latest = store.latest_model()
    if latest is None:
        raise RlhpError(f"{rundir.root} has no reward model yet (no fit has been published)")
    return rundir.models / latest["path"]


def load_reward_model(run_dir: str | Path, model_path: str | Path | None = None) -> RewardModel:
    """A run's reward model: one saved reward version, without the agent or a checkpoint.

    Args:
        run_dir: a learned-reward run directory.
        model_path: a reward-version file (``models/reward-vNNNNN.pt``); the newest published
            version by default. :meth:`RewardModel.load` swaps in another version later.

    Raises:
        RlhpError: not a run directory, a true-reward run, or a file that does not load.
    """
    rundir, cfg = open_run(run_dir)
    path = Path(model_path) if model_path is not None else _latest_reward_path(rundir, cfg)
    return _run_reward_model(cfg, cfg.preset(), path)


def _run_reward_model(cfg: TrainConfig, preset: EnvPreset, path: Path) -> RewardModel:
    # The model for the run's own env's spaces (LearnedReward builds one for the user's env).
    env = preset.make_env()
    try:
        spaces = (env.observation_space, env.action_space)
    finally:
        env.close()
    return _reward_model(cfg, preset, *spaces, path)


@dataclass
class LoadedRun:
    """A run's policy and reward model, as of one checkpoint (see :func:`load`).

    Attributes:
        config: the run's configuration (``config.json``).
        preset: how the run built its env; ``preset.make_env()`` gives one like it.
        agent: the SB3 model (no env attached: ``agent.set_env(...)`` to train it on).
        normalizer: the observation normaliser it trained under (``VecNormalize``, frozen:
            ``training=False``, rewards not normalised), or ``None``.
        reward_model: the reward model saved with the checkpoint (the r̂ the policy had learned
            on by then), or ``None`` for a run on the true reward.
        checkpoint: the checkpoint directory.
        env_steps: the env steps the run had taken at that checkpoint.
    """

    config: TrainConfig
    preset: EnvPreset
    agent: BaseAlgorithm
    normalizer: VecNormalize | None
    reward_model: RewardModel | None
    checkpoint: Path
    env_steps: int

    def predict(self, obs: Any, deterministic: bool | None = None) -> np.ndarray:
        """The policy's action for raw observations: one, or a batch ``(n, ...)``.

        Observations are normalised as in training first, so this is the policy that the run
        evaluated: deterministic or sampled as its evaluations were (the config's
        ``eval_deterministic``) unless told otherwise.
        """
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        if deterministic is None:
            deterministic = self.config.eval_deterministic
        return self.agent.predict(obs, deterministic=deterministic)[0]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """A batched policy, as :func:`rlhp.loop.evaluation.evaluate` takes one."""
        return self.predict(obs)


def load(run_dir: str | Path, checkpoint: int | None = None, trust: bool = False) -> LoadedRun:
    """Load a run's agent, normaliser and reward model from a checkpoint.

    Loading runs none of the run directory's code: the agent is built from its config and the
    saved tensors and arrays are put into it.

    Args:
        run_dir: the run directory (finished, interrupted or still running).
        checkpoint: the env step of the checkpoint (``checkpoints/step-NNNNNNNNNN``); the newest
            by default.
        trust: load a checkpoint that an earlier rlhp wrote as pickle files (which runs any code
            their writer put in them); refused without it.

    Raises:
        RlhpError: not a run directory, no such checkpoint, a pickled checkpoint without
            ``trust``, or saved files that do not fit the run's agent.
    """
    rundir, cfg = open_run(run_dir)
    ckpt = find_checkpoint(rundir.root, checkpoint)
    preset = cfg.preset()
    try:
        state = RunState.from_json((ckpt / Checkpoints.STATE).read_text())
        env_steps = state.env_steps
    except (OSError, ValueError):
        env_steps = int(ckpt.name.split("-")[1])
    if Checkpoints.pickled(ckpt):
        Checkpoints.check_trusted(ckpt, trust)  # before anything is built
    # An env to build the agent and the normaliser on; neither keeps it.
    venv = DummyVecEnv([preset.make_env])
    try:
        agent = Checkpoints.agent(
            ckpt,
            cfg.algo,
            lambda: make_agent(cfg.algo, venv, preset, cfg.seed),
            trust,
            replay=False,  # for acting; a resume takes the buffer back
            device="cpu",
        )
        agent.env = None
        normalizer = Checkpoints.normalizer(ckpt, venv, trust)
        if normalizer is not None:  # used here only to normalise
            normalizer.training = False
            normalizer.norm_reward = False
    finally:
        venv.close()
    reward_model = None
    if cfg.reward == "learned" and (ckpt / Checkpoints.REWARD).exists():
        reward_model = _run_reward_model(cfg, preset, ckpt / Checkpoints.REWARD)
    return LoadedRun(cfg, preset, agent, normalizer, reward_model, ckpt, env_steps)


class LearnedReward(gym.Wrapper):
    """An env whose reward is a run's learned r̂; the env's own reward goes to ``info``.

    r̂ of a step is the reward model's normalised prediction for the observation before the step
    and the action taken, exactly as :class:`~rlhp.envs.reward_wrapper.LearnedRewardVecEnv` gave it
    to the run's agent (a non-finite r̂ included: it becomes 0). ``info["true_reward"]`` keeps
    the task's reward (the value an rlhp preset env puts there, else the env's own reward).

    Args:
        env: an env with the run's observation and action spaces.
        run_dir: the run directory.
        model_path: a reward-model file to use instead of the run's newest published version.

    Raises:
        RlhpError: not a run directory, a run without a learned reward, or other spaces.
    """

    def __init__(
        self, env: gym.Env, run_dir: str | Path, model_path: str | Path | None = None
    ) -> None:
        super().__init__(env)
        rundir, cfg = open_run(run_dir)
        path = Path(model_path) if model_path is not None else _latest_reward_path(rundir, cfg)
        preset = cfg.preset()
        self._rows = Rows(env.observation_space)
        run_space = self._expect_spaces(preset, env, self._rows)
        self.reward_model = _reward_model(cfg, preset, run_space, env.action_space, path)
        self.model_path = path
        self.nonfinite_rewards = 0  # steps whose r̂ was NaN or inf, given 0 instead
        self._obs: Any = None

    @staticmethod
    def _expect_spaces(preset: EnvPreset, env: gym.Env, rows: Rows) -> gym.Space:
        """The run's observation space, once ``env``'s observations give the same rows."""
        run_env = preset.make_env()
        try:
            run_space = run_env.observation_space
            want = (Rows(run_space).shapes(), run_env.action_space)
        finally:
            run_env.close()
        got = (rows.shapes(), env.action_space)
        if want[0] != got[0] or type(want[1]) is not type(got[1]):
            raise RlhpError(
                f"the run's reward model takes observations {want[0]} and actions {want[1]}, "
                f"this env has {got[0]} and {got[1]}"
            )
        return run_space

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("LearnedReward: step before reset")
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info.setdefault("true_reward", float(reward))
        batch = (self._rows(self._obs)[None], np.asarray(action)[None])
        r_hat = float(self.reward_model.predict(*batch)[0])
        if not math.isfinite(r_hat):  # as the run's wrapper does: 0, never a NaN to the agent
            if self.nonfinite_rewards == 0:
                log.warning("r̂ is not finite (NaN or inf) for a step; it is given as 0")
            self.nonfinite_rewards += 1
            r_hat = 0.0
        self._obs = obs
        return obs, r_hat, terminated, truncated, info
