"""How r̂ reaches the agent: the seam between the reward model and the RL algorithm.

* :class:`PerStepReward` (every algorithm): :class:`~rlhp.envs.reward_wrapper.LearnedRewardVecEnv`
  computes r̂ at each env step from the current reward model; a new version applies from the
  next step (between rollouts, see :mod:`rlhp.loop.callbacks`).
* :class:`ReplayRelabel` (off-policy algorithms): in addition, when a new reward version arrives,
  every transition already in the replay buffer gets the new r̂ (PEBBLE, Lee et al. 2021), so
  the critic never learns from rewards of old versions.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from rlhp.core.layout import ObsLayout
from rlhp.reward import RewardModel

# Transitions relabelled per r̂ call: bounds the memory of one batch of features.
RELABEL_BATCH = 65_536


class RewardConsumer(Protocol):
    def on_new_version(self, model: RewardModel, agent: BaseAlgorithm) -> None:
        """A new reward-model version is in ``model``."""
        ...


class PerStepReward:
    """r̂ is computed per step by the reward wrapper; nothing else to update."""

    def on_new_version(self, model: RewardModel, agent: BaseAlgorithm) -> None:
        return None


class ReplayRelabel:
    """Give every stored transition of an off-policy agent the newest r̂.

    Args:
        reset_critic: at the first new version, also give the critic (and its target) fresh
            weights and optimiser state: PEBBLE does so after its unsupervised pre-training,
            whose Q-values are of another reward.
    """

    def __init__(self, reset_critic: bool = False) -> None:
        self.relabels = 0
        self.reset_critic = reset_critic
        self.seconds: list[float] = []  # wall time of each relabel

    def on_new_version(self, model: RewardModel, agent: BaseAlgorithm) -> None:
        if not isinstance(agent, OffPolicyAlgorithm):
            raise TypeError(f"{type(agent).__name__} has no replay buffer to relabel")
        started = time.perf_counter()
        relabel_buffer(agent, model)
        self.seconds.append(time.perf_counter() - started)
        if self.reset_critic and self.relabels == 0:
            reset_critic(agent)
        self.relabels += 1


def reset_critic(agent: OffPolicyAlgorithm) -> None:
    """New initial weights for an actor-critic agent's critic, its target a copy of them, and a
    fresh optimiser (SB3's SAC: ``critic``, ``critic_target``, ``critic.optimizer``)."""
    critic, target = getattr(agent, "critic", None), getattr(agent, "critic_target", None)
    if critic is None or target is None:
        raise TypeError(f"{type(agent).__name__} has no critic to reset")
    for module in critic.modules():
        if module is not critic and hasattr(module, "reset_parameters"):
            module.reset_parameters()
    target.load_state_dict(critic.state_dict())
    old = critic.optimizer
    critic.optimizer = type(old)(critic.parameters(), **old.defaults)


def relabel_buffer(agent: OffPolicyAlgorithm, model: RewardModel) -> int:
    """Recompute the rewards of every transition in ``agent``'s replay buffer; returns how many."""
    buf = agent.replay_buffer
    assert buf is not None, "the agent has no replay buffer"
    flat_obs, flat_act = buffered_steps(
        buf, getattr(getattr(model, "encoder", None), "layout", None)
    )
    if len(flat_obs) == 0:
        return 0
    rewards = np.empty(len(flat_obs), dtype=np.float32)
    for start in range(0, len(flat_obs), RELABEL_BATCH):
        stop = start + RELABEL_BATCH
        rewards[start:stop] = model.predict(flat_obs[start:stop], flat_act[start:stop])
    n = len(rewards) // buf.n_envs
    buf.rewards[:n] = rewards.reshape(n, buf.n_envs)
    return len(rewards)


def buffered_steps(
    buf: ReplayBuffer, layout: ObsLayout | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Every transition a replay buffer holds, as r̂ takes them: ``(n · n_envs, ...)``
    observations and actions, in the order of ``buf.rewards[:n].reshape(-1)``.

    The buffer holds the raw observations (SB3 keeps the un-normalised ones beside VecNormalize)
    and, for Box action spaces, actions scaled to [−1, 1]: they are unscaled, since r̂ was
    learned on the env's own actions.
    """
    n = buf.buffer_size if buf.full else buf.pos
    held: Any = buf.observations
    layout = layout or ObsLayout.of(buf.observation_space)
    if isinstance(held, dict) and layout is not None:
        # A DictReplayBuffer: its parts as the flat rows r̂ reads (``layout``, r̂'s: the env's).
        # SB3 keeps a Discrete part as shape (1,), and pictures channels first.
        parts = {}
        for p in layout.parts:
            part = held[p.key][:n]
            if p.kind == "discrete":
                part = part[..., 0]
            elif p.channels_last and part.shape[-3:] != p.shape:
                part = np.moveaxis(part, -3, -1)
            parts[p.key] = part
        obs = layout.flatten(parts)
    else:
        obs = held[:n]  # (n, n_envs, *obs_shape)
    actions = buf.actions[:n]
    space = buf.action_space
    if isinstance(space, gym.spaces.Box):
        low, high = space.low, space.high
        actions = low + (actions + 1.0) * 0.5 * (high - low)
    return obs.reshape(-1, *obs.shape[2:]), actions.reshape(-1, *actions.shape[2:])
