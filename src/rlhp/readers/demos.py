"""Recording demonstrations (``rlhp demos``): episodes of a saved run's policy, for ``--demos``."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from rlhp.core.errors import RlhpError
from rlhp.feedback.demos import Demos, Episode
from rlhp.readers.api import load


def record_demos(run_dir: str | Path, episodes: int, seed: int, trust: bool = False) -> Demos:
    """Episodes of a saved run's policy (deterministic), on the true reward, with states.

    ``trust``: as for :func:`rlhp.load`.
    """
    loaded = load(run_dir, trust=trust)
    env = loaded.preset.make_env()
    if isinstance(env.observation_space, gym.spaces.Dict):
        env.close()
        raise RlhpError(f"rlhp demos: demonstrations are kept for Box observations only; "
                        f"{loaded.config.env_id}'s are a Dict")  # fmt: skip
    out = []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            observations, actions, rewards, states = [obs], [], [], []
            done = False
            while not done:
                action = loaded.predict(obs[None], deterministic=True)[0]
                obs, reward, terminated, truncated, info = env.step(action)
                observations.append(obs)
                actions.append(action)
                rewards.append(info.get("true_reward", reward))
                states.append(info.get("render_state"))
                done = terminated or truncated
            out.append(
                Episode(
                    np.asarray(observations),
                    np.asarray(actions),
                    np.asarray(rewards, dtype=np.float32),
                    None if states[0] is None else np.asarray(states),
                )
            )
    finally:
        env.close()
    return Demos(loaded.config.env_id, out)
