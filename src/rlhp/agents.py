"""Agents: Stable-Baselines3 algorithms, built from a preset's tuned hyperparameters."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from stable_baselines3 import A2C, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from rlhp.errors import RlhpError
from rlhp.presets import EnvPreset


def _trpo() -> type[BaseAlgorithm]:
    from sb3_contrib import TRPO

    return TRPO


ALGORITHMS = {"ppo": lambda: PPO, "a2c": lambda: A2C, "trpo": _trpo, "sac": lambda: SAC}

# Action spaces each algorithm can act in (Stable-Baselines3's documented support).
_SUPPORTED = {
    "ppo": (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete, gym.spaces.MultiBinary),
    "a2c": (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete, gym.spaces.MultiBinary),
    "trpo": (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete, gym.spaces.MultiBinary),
    "sac": (gym.spaces.Box,),
}

_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}


def check_action_space(algo: str, action_space: gym.Space, env_id: str) -> None:
    if not isinstance(action_space, _SUPPORTED[algo]):
        raise RlhpError(
            f"{algo} cannot act in the {type(action_space).__name__} action space of {env_id}"
        )


def algo_class(algo: str) -> type[BaseAlgorithm]:
    return ALGORITHMS[algo]()


def hyperparameters(algo: str, preset: EnvPreset) -> dict[str, Any]:
    """The preset's tuned values for ``algo`` as keyword arguments of the SB3 class."""
    kwargs = dict(preset.algo_kwargs.get(algo, {}))
    policy_kwargs = dict(kwargs.pop("policy_kwargs", {}))
    if "activation_fn" in policy_kwargs:
        policy_kwargs["activation_fn"] = _ACTIVATIONS[policy_kwargs["activation_fn"]]
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


def make_agent(
    algo: str,
    venv: VecEnv,
    preset: EnvPreset,
    seed: int,
    tensorboard_log: str | None = None,
) -> BaseAlgorithm:
    """A fresh agent on ``venv`` with the preset's hyperparameters."""
    check_action_space(algo, venv.action_space, preset.env_id)
    cls = algo_class(algo)
    return cls(
        "MlpPolicy",
        venv,
        seed=seed,
        device="cpu",
        verbose=0,
        tensorboard_log=tensorboard_log,
        **hyperparameters(algo, preset),
    )
