"""What comes before RL on r̂: the first segments, and PEBBLE's unsupervised pre-training.

Paper A.1: the first labels compare segments of the random initial policy, and the reward model
is pre-trained on them. PEBBLE (Lee et al. 2021) puts a phase before the first labels: the agent
learns on a state-entropy reward (:mod:`rlhp.agents.exploration`) for ``--pretrain-steps``, and the
first labels compare that policy's segments instead. :class:`rlhp.loop.run.Run` runs these
phases; the numbers and the env work they need are here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

from rlhp.core.layout import ObsLayout
from rlhp.envs.reward_wrapper import LearnedRewardVecEnv


def obs_size(space: gym.Space) -> int:
    """Numbers per observation (what the state-entropy reward compares; a composite one's flat
    row, :class:`rlhp.envs.observations.ObsLayout`)."""
    layout = ObsLayout.of(space)
    if layout is not None:
        return layout.size
    return int(np.prod(space.shape)) if space.shape else 1


def initial_steps(first_labels: int, segment_steps: int, n_envs: int, total_steps: int) -> int:
    """Env steps whose segments the first ``first_labels`` labels are drawn from."""
    n0, seg, n = first_labels, segment_steps, n_envs
    steps = min(max(2 * n0 * seg, 4 * seg * n), total_steps // 10)
    # Enough segments that n0 distinct pairs exist: S (S − 1) / 2 ≥ n0.
    segments = math.ceil((1 + math.sqrt(1 + 8 * n0)) / 2) + 1
    steps = max(steps, min(math.ceil(segments / n) * seg * n, total_steps // 2))
    return max(n, steps - steps % n)


def play(env: LearnedRewardVecEnv, act: Callable[[Any], np.ndarray], until: int) -> None:
    """Step ``env`` with ``act`` while one more vectorised step stays within ``until`` env
    steps (the reward wrapper hands the segments over as usual)."""
    obs: Any = env.reset()
    while env.env_steps + env.num_envs <= until:
        obs, _, _, _ = env.step(act(obs))


def forget_return_scale(env: Any) -> None:
    """Under ``VecNormalize`` the agent's rewards are divided by the running std of its
    discounted return, and that running estimate weighs every step it has seen alike. Learnt on
    the state-entropy reward (positive, about 1 a step), it would keep r̂ (std 0.05 a step)
    scaled down for the rest of the run, and the policy would hardly learn from it (on Hopper
    with TRPO its action std grew instead of shrinking). r̂'s scale is learnt afresh."""
    if isinstance(env, VecNormalize):
        env.ret_rms = RunningMeanStd(shape=())
        env.returns = np.zeros(env.num_envs)
