"""Real segments for tests: a real env stepped with random actions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from rlhp.core.segments import Segment


def step_segment(
    env: gym.Env, steps: int, env_step: int = 0, segment_id: int | None = None
) -> Segment:
    """The next ``steps`` steps of ``env`` (already reset) as a segment, render states kept."""
    obs, actions, rewards, states = [], [], [], []
    for _ in range(steps):
        action = env.action_space.sample()
        o, r, _, _, info = env.step(action)
        obs.append(o)
        actions.append(action)
        rewards.append(r)
        states.append(info.get("render_state"))
    stacked = np.asarray(obs)
    if np.issubdtype(stacked.dtype, np.floating):  # frames keep their dtype, as in a run
        stacked = stacked.astype(np.float32)
    return Segment(
        obs=stacked,
        actions=np.asarray(actions),
        true_rewards=np.asarray(rewards, dtype=np.float32),
        states=None if states[0] is None else np.asarray(states),
        env_step=env_step,
        id=segment_id,
    )
