"""Agents: Stable-Baselines3 algorithms, built from a preset's tuned hyperparameters.

:data:`ALGORITHMS` is the one list of the algorithms rlhp runs. Importing this module is cheap:
SB3, sb3-contrib, torch and Gymnasium are imported only when an agent is built or checked.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol

from rlhp.core.errors import RlhpError

if TYPE_CHECKING:
    import gymnasium as gym
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv


class AgentSpec(Protocol):
    """What an agent is built from: a task's policy class and tuned values per algorithm
    (:class:`rlhp.envs.presets.EnvPreset` is one)."""

    @property
    def env_id(self) -> str: ...

    @property
    def policy(self) -> str: ...

    @property
    def algo_kwargs(self) -> Mapping[str, Mapping[str, Any]]: ...


# Where each algorithm's class lives (TRPO is in sb3-contrib).
_CLASSES = {
    "ppo": ("stable_baselines3", "PPO"),
    "a2c": ("stable_baselines3", "A2C"),
    "trpo": ("sb3_contrib", "TRPO"),
    "sac": ("stable_baselines3", "SAC"),
}
ALGORITHMS: tuple[str, ...] = tuple(_CLASSES)

# Action spaces each algorithm can act in (Stable-Baselines3's documented support).
_ON_POLICY_SPACES = ("Box", "Discrete", "MultiDiscrete", "MultiBinary")
_SUPPORTED = {"ppo": _ON_POLICY_SPACES, "a2c": _ON_POLICY_SPACES, "trpo": _ON_POLICY_SPACES,
              "sac": ("Box",)}  # fmt: skip

# Presets name activation functions by these short names (their data stays plain strings).
_ACTIVATIONS = {"relu": "ReLU", "tanh": "Tanh", "elu": "ELU", "leaky_relu": "LeakyReLU"}


def check_action_space(algo: str, action_space: gym.Space, env_id: str) -> None:
    """Raise :class:`RlhpError` if ``algo`` cannot act in ``action_space``."""
    from gymnasium import spaces

    if not isinstance(action_space, tuple(getattr(spaces, n) for n in _SUPPORTED[algo])):
        raise RlhpError(
            f"{algo} cannot act in the {type(action_space).__name__} action space of {env_id}"
        )


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 class of ``algo`` (one of :data:`ALGORITHMS`)."""
    module, name = _CLASSES[algo]
    return getattr(importlib.import_module(module), name)


def hyperparameters(algo: str, preset: AgentSpec) -> dict[str, Any]:
    """The preset's tuned values for ``algo`` as keyword arguments of the SB3 class.

    An ``activation_fn`` given by short name (``"relu"``) becomes the ``torch.nn`` class; one
    given as a class (rl-baselines3-zoo's values, :mod:`rlhp.envs.zoo`) is passed as it is.
    """
    kwargs = dict(preset.algo_kwargs.get(algo, {}))
    policy_kwargs = dict(kwargs.pop("policy_kwargs", {}))
    activation = policy_kwargs.get("activation_fn")
    if isinstance(activation, str):
        from torch import nn

        policy_kwargs["activation_fn"] = getattr(nn, _ACTIVATIONS[activation])
    extractor = policy_kwargs.get("features_extractor_class")
    if isinstance(extractor, str):  # "module:Class", so that presets stay plain data
        module, _, name = extractor.partition(":")
        policy_kwargs["features_extractor_class"] = getattr(importlib.import_module(module), name)
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


def make_agent(
    algo: str,
    venv: VecEnv,
    preset: AgentSpec,
    seed: int,
    tensorboard_log: str | None = None,
    device: str = "cpu",
) -> BaseAlgorithm:
    """A fresh agent on ``venv`` with the preset's policy and hyperparameters (SB3's
    ``MultiInputPolicy`` where the observations are a ``Dict``)."""
    from gymnasium import spaces

    check_action_space(algo, venv.action_space, preset.env_id)
    cls = algo_class(algo)
    # Composite observations (a Dict of parts): SB3's policy for them, one extractor a part.
    dict_obs = isinstance(venv.observation_space, spaces.Dict)
    kwargs = hyperparameters(algo, preset)
    if dict_obs:
        from rlhp.agents.policies import PartsExtractor, needs_parts_extractor

        if needs_parts_extractor(venv.observation_space):
            policy_kwargs = kwargs.setdefault("policy_kwargs", {})
            policy_kwargs.setdefault("features_extractor_class", PartsExtractor)
    return cls(
        "MultiInputPolicy" if dict_obs else preset.policy,
        venv,
        seed=seed,
        device=device,
        verbose=0,
        tensorboard_log=tensorboard_log,
        **kwargs,
    )


def resolve_device(device: str, preset: AgentSpec) -> str:
    """``--device``: ``auto`` is CUDA for pixel tasks (a CNN policy) when a GPU is there, else
    the CPU (an MLP of MuJoCo's size runs faster on the CPU than through a GPU's launches)."""
    if device == "auto":
        import torch

        return "cuda" if preset.policy == "CnnPolicy" and torch.cuda.is_available() else "cpu"
    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise RlhpError("--device cuda: no CUDA GPU is available to torch here")
    return device
