"""Composite observations (``Dict`` and ``Tuple`` spaces) as rlhp keeps them.

The agent sees the env's own ``Dict`` (Stable-Baselines3's ``MultiInputPolicy`` reads it). What
rlhp itself keeps of a step (segments, the store, exports, r̂'s input) is one flat float32 row per
observation, laid out by an :class:`ObsLayout`: each part's numbers in the order of the space's
keys, a ``Discrete`` part as its index (r̂ one-hot encodes it). The layout reads a row back into
the parts (:meth:`ObsLayout.unflatten`) and is kept beside the rows (the store's meta, the export's
manifest), so the rows stay the observations they were.

:func:`composite_obs` turns an env's composite space into the flat ``Dict`` of its parts that
both sides read: nested spaces are joined into ``outer/inner`` keys, a ``Tuple``'s members are
named by position (``"0"``, ``"1"``, ...), and parts that are not numbers (MiniGrid's mission
string, a ``Text`` space) are left out, since neither SB3's policies nor r̂ can read text.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from rlhp.core.errors import RlhpError
from rlhp.core.layout import ObsLayout, Part, is_pixels

# The leaf spaces rlhp reads; any other leaf (Text, MiniGrid's MissionSpace, Graph, Sequence) is
# left out of the observation.
_NUMERIC = (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiBinary, gym.spaces.MultiDiscrete)

__all__ = ["CompositeObs", "ObsLayout", "Part", "Rows", "batch_size", "composite_obs",
           "is_composite", "is_pixels", "normalised_keys", "one_batch"]  # fmt: skip


def is_composite(space: gym.Space) -> bool:
    return isinstance(space, (gym.spaces.Dict, gym.spaces.Tuple))


def _scalar(space: gym.Space) -> bool:
    """A Box of shape ``()`` (DeepMind Control's walker height): SB3's policies flatten each
    part from its second axis on, and a batch of scalars has none; such parts become ``(1,)``."""
    return isinstance(space, gym.spaces.Box) and space.shape == ()


def _leaves(space: gym.Space, prefix: str) -> list[tuple[str, gym.Space]]:
    if isinstance(space, gym.spaces.Dict):
        items = list(space.spaces.items())
    elif isinstance(space, gym.spaces.Tuple):
        items = [(str(i), s) for i, s in enumerate(space.spaces)]
    elif _scalar(space):
        assert isinstance(space, gym.spaces.Box)
        low, high = space.low.reshape(1), space.high.reshape(1)
        return [(prefix, gym.spaces.Box(low, high, (1,), space.dtype))]
    else:
        return [(prefix, space)] if isinstance(space, _NUMERIC) else []
    out: list[tuple[str, gym.Space]] = []
    for key, sub in items:
        out += _leaves(sub, f"{prefix}/{key}" if prefix else str(key))
    return out


def _leaf_values(obs: Any, space: gym.Space, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(space, gym.spaces.Dict):
        for key, sub in space.spaces.items():
            _leaf_values(obs[key], sub, f"{prefix}/{key}" if prefix else str(key), out)
    elif isinstance(space, gym.spaces.Tuple):
        for i, sub in enumerate(space.spaces):
            _leaf_values(obs[i], sub, f"{prefix}/{i}" if prefix else str(i), out)
    elif _scalar(space):
        out[prefix] = np.asarray(obs).reshape(*np.shape(obs), 1)
    elif isinstance(space, _NUMERIC):
        out[prefix] = obs


class CompositeObs(gym.ObservationWrapper):
    """A ``Dict`` or ``Tuple`` observation as the flat ``Dict`` of its numeric parts."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._inner = env.observation_space
        leaves = _leaves(self._inner, "")
        if not leaves:
            raise RlhpError(
                f"the observation space {self._inner} has no part rlhp can read "
                "(Box, Discrete, MultiBinary or MultiDiscrete)"
            )
        self.observation_space = gym.spaces.Dict(dict(leaves))

    def observation(self, observation: Any) -> dict[str, Any]:
        out: dict[str, Any] = {}
        _leaf_values(observation, self._inner, "", out)
        return out


class Rows:
    """Observations of any space as the rows rlhp keeps: a composite one's numeric parts
    flattened by their :class:`ObsLayout` (nested or not, a Tuple's too), any other as it is.
    For readers given an env of their own (:class:`rlhp.readers.api.LearnedReward`)."""

    def __init__(self, space: gym.Space) -> None:
        self.space = space
        self.layout = (
            ObsLayout.of(gym.spaces.Dict(dict(_leaves(space, "")))) if is_composite(space) else None
        )

    def shapes(self) -> Any:
        """What must agree between two envs for one r̂ to read both."""
        if self.layout is None:
            return self.space.shape
        return [(p.key, p.width) for p in self.layout.parts]

    def __call__(self, obs: Any) -> np.ndarray:
        if self.layout is None:
            return np.asarray(obs)
        parts: dict[str, Any] = {}
        _leaf_values(obs, self.space, "", parts)
        return self.layout.flatten(parts)


def composite_obs(env: gym.Env) -> gym.Env:
    """``env`` with a composite space wrapped in :class:`CompositeObs`; any other as it is.

    A ``Dict`` that is flat and all numeric already is left as it is too."""
    space = env.observation_space
    if not is_composite(space):
        return env
    if isinstance(space, gym.spaces.Dict) and all(
        isinstance(s, _NUMERIC) and not _scalar(s) and "/" not in k for k, s in space.spaces.items()
    ):
        return env
    return CompositeObs(env)


def batch_size(obs: Any) -> int:
    """Observations in a VecEnv's batch (a Dict's are a dict of batched arrays)."""
    if isinstance(obs, Mapping):
        return len(next(iter(obs.values())))
    if isinstance(obs, tuple):
        return len(obs[0])
    return len(obs)


def one_batch(obs: Any) -> Any:
    """One env's observation as a batch of one (a dict's parts each get the leading axis)."""
    if isinstance(obs, Mapping):
        return {key: np.asarray(value)[None] for key, value in obs.items()}
    return np.asarray(obs)[None]


def pictures_first(venv: Any) -> Any:
    """``venv`` with its Dict's channel-last pictures made channels-first, as SB3 would wrap it
    (``VecTransposeImage``), where it has such pictures; else ``venv`` itself. rlhp wraps it
    *under* ``VecNormalize``: SB3 wraps it above, and then stores the observations that
    ``VecNormalize`` keeps, untransposed, in a replay buffer made for transposed ones."""
    from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
    from stable_baselines3.common.vec_env import VecTransposeImage

    space = venv.observation_space
    parts: list[Any] = list(space.spaces.values()) if isinstance(space, gym.spaces.Dict) else []
    if any(is_image_space(s) and not is_image_space_channels_first(s) for s in parts):
        return VecTransposeImage(venv)
    return venv


def normalised_keys(space: gym.Space) -> list[str] | None:
    """The parts of a ``Dict`` that ``VecNormalize`` standardises: its Boxes that are not
    pictures (a Discrete cannot be, and SB3's CNN scales pictures itself); ``None`` for any
    other space (the whole observation)."""
    if not isinstance(space, gym.spaces.Dict):
        return None
    return [
        k for k, s in space.spaces.items() if isinstance(s, gym.spaces.Box) and not is_pixels(s)
    ]
