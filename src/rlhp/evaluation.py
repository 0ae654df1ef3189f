"""Evaluation on the true reward, which is never used to train a learned-reward agent."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from rlhp.presets import EnvPreset

Policy = Callable[[np.ndarray], np.ndarray]


def evaluate(preset: EnvPreset, policy: Policy, n_episodes: int, seed: int) -> np.ndarray:
    """True returns of ``n_episodes`` fixed-horizon episodes, run side by side.

    Args:
        preset: builds the env (fixed horizon, so every episode lasts ``preset.horizon`` steps).
        policy: maps a batch of raw observations ``(n, ...)`` to a batch of actions.
        n_episodes: episodes (one env each).
        seed: seeds the episodes' initial states.
    """
    venv = DummyVecEnv([preset.make_env for _ in range(n_episodes)])
    try:
        venv.seed(seed)
        obs = venv.reset()
        returns = np.zeros(n_episodes)
        for _ in range(preset.horizon):
            obs, _, dones, infos = venv.step(policy(obs))
            returns += [info["true_reward"] for info in infos]
            if dones.all():
                break
        return returns
    finally:
        venv.close()


def random_policy(preset: EnvPreset, seed: int) -> Policy:
    space = preset.make_env().action_space
    space.seed(seed)
    return lambda obs: np.stack([space.sample() for _ in range(len(obs))])
