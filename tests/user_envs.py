"""A user's own env for the tests: importing this module registers ``PointGoal-v0``.

A point in the plane moves towards a goal: action = velocity in [-1, 1]², reward = −distance,
observation = (position, goal). It never terminates; its time limit is 50 steps. Cheap to step.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

ENV_ID = "PointGoal-v0"
EPISODE_STEPS = 50


class PointGoal(gym.Env):
    """A 2-D point that should reach a goal drawn at each reset."""

    metadata = {"render_modes": []}
    dt = 0.1  # seconds per step: 1.5 s segments are 15 steps

    def __init__(self, render_mode: str | None = None) -> None:
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._pos = np.zeros(2)
        self._goal = np.zeros(2)

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._pos, self._goal]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-1.0, 1.0, size=2)
        self._goal = self.np_random.uniform(-1.0, 1.0, size=2)
        return self._obs(), {}

    def step(self, action):
        velocity = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self._pos = self._pos + self.dt * velocity
        reward = -float(np.linalg.norm(self._pos - self._goal))
        return self._obs(), reward, False, False, {}


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=f"{__name__}:PointGoal", max_episode_steps=EPISODE_STEPS)
