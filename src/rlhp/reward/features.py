"""Features: observations and actions from Gymnasium spaces as the reward networks' input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F


class FeatureEncoder:
    """Turns observations and actions into flat float32 features ``obs ‖ action``.

    Observations of any dtype (float, or uint8/bool frames) are cast to float32 here, at the
    network's input, and nowhere before: segments keep the env's dtype. Discrete actions are
    one-hot.
    """

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        if observation_space.shape is None:
            raise TypeError(
                f"unsupported observation space for the reward model: {observation_space}"
            )
        self.obs_shape = tuple(observation_space.shape)
        self.obs_dim = int(np.prod(self.obs_shape))
        if isinstance(action_space, gym.spaces.Discrete):
            self.n_actions: int | None = int(action_space.n)
            self.act_dim = self.n_actions
        elif isinstance(action_space, gym.spaces.Box):
            self.n_actions = None
            self.act_dim = int(np.prod(action_space.shape))
        else:
            raise TypeError(f"unsupported action space for the reward model: {action_space}")
        self.dim = self.obs_dim + self.act_dim

    def numpy(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The same features as :meth:`__call__`, as a NumPy array (the per-step fast path)."""
        obs = np.asarray(obs, dtype=np.float32)
        lead = obs.shape[: obs.ndim - len(self.obs_shape)]
        o = obs.reshape(*lead, self.obs_dim)
        if self.n_actions is not None:
            a = np.eye(self.n_actions, dtype=np.float32)[np.asarray(actions, dtype=np.int64)]
        else:
            a = np.asarray(actions, dtype=np.float32)
        return np.concatenate([o, a.reshape(*lead, self.act_dim)], axis=-1)

    def __call__(self, obs: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        """``obs (..., *obs_shape)``, ``actions (..., *act_shape)`` → ``(..., dim)`` float32."""
        obs = np.asarray(obs, dtype=np.float32)
        lead = obs.shape[: obs.ndim - len(self.obs_shape)]
        o = torch.as_tensor(obs).reshape(*lead, self.obs_dim)
        if self.n_actions is not None:
            a = F.one_hot(torch.as_tensor(np.asarray(actions, dtype=np.int64)), self.n_actions)
            a = a.reshape(*lead, self.n_actions).float()
        else:
            a = torch.as_tensor(np.asarray(actions, dtype=np.float32)).reshape(*lead, self.act_dim)
        return torch.cat([o, a], dim=-1)
