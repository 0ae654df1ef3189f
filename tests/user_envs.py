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


DICT_ENV_ID = "DictGoal-v0"
VIEW = 8  # the camera's pixels a side


class DictGoal(PointGoal):
    """:class:`PointGoal` with a ``Dict`` observation, as goal-conditioned suites give one:
    ``observation`` (the point), ``achieved_goal`` (the point), ``desired_goal``, a ``near``
    flag (Discrete) and ``view``, a small camera picture (uint8) with the point in red and the
    goal in green. It renders that picture, larger, and restores its state for clips."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, render_mode: str | None = None) -> None:
        super().__init__(render_mode)
        box = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": box,
                "achieved_goal": box,
                "desired_goal": box,
                "near": gym.spaces.Discrete(2),
                "view": gym.spaces.Box(0, 255, (VIEW, VIEW, 3), np.uint8),
            }
        )

    def _view(self) -> np.ndarray:
        pic = np.zeros((VIEW, VIEW, 3), np.uint8)
        for where, channel in ((self._goal, 1), (self._pos, 0)):
            i, j = np.clip(((np.asarray(where) + 2) / 4 * VIEW).astype(int), 0, VIEW - 1)
            pic[i, j, channel] = 255
        return pic

    def _obs(self) -> dict[str, Any]:  # type: ignore[override]
        pos = self._pos.astype(np.float32)
        near = int(np.linalg.norm(self._pos - self._goal) < 0.3)
        return {"observation": pos, "achieved_goal": pos, "desired_goal": self._goal.astype(np.float32),
                "near": near, "view": self._view()}  # fmt: skip

    def render(self) -> np.ndarray:
        return np.repeat(np.repeat(self._view(), 8, axis=0), 8, axis=1)

    def get_render_state(self) -> np.ndarray:
        return np.concatenate([self._pos, self._goal])

    def set_render_state(self, state: np.ndarray) -> None:
        self._pos, self._goal = np.array(state[:2]), np.array(state[2:4])


if DICT_ENV_ID not in gym.registry:
    gym.register(DICT_ENV_ID, entry_point=f"{__name__}:DictGoal", max_episode_steps=EPISODE_STEPS)
