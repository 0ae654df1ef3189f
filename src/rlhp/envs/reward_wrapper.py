"""The VecEnv wrapper that puts r̂ in place of the reward and cuts segments from every step.

The agent is an unmodified Stable-Baselines3 algorithm: it only sees this wrapper (the plug-in
boundary of rl-teacher, without patching the agent).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from rlhp.core.layout import ObsLayout
from rlhp.core.segments import Segment, SegmentCutter

log = logging.getLogger(__name__)

RewardFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class LearnedRewardVecEnv(VecEnvWrapper):
    """Replace the env reward by ``reward_fn(obs, actions)`` and report finished segments.

    Args:
        venv: environments whose ``info["true_reward"]`` holds the task's reward (and
            ``info["label_reward"]``, where present, what synthetic teachers judge instead:
            Atari's score with a penalty for a lost game, paper A.2).
        reward_fn: batched r̂ for ``(n_envs, ...)`` observations and actions; ``None`` keeps the
            true reward (the ``--reward true`` baseline). The baseline is RL as it is usually
            done: where the env plays on after a game over (:class:`rlhp.envs.pixels.ContinuousPlay`,
            whose endless play hides the end from r̂'s agent), each game is an episode again
            (``done``, with the game's last frame as ``terminal_observation``). Measured on
            MinAtar: on endless play a true-reward agent has no reason to stay alive (a new
            game pays as well as the old one) and learned little. It can be swapped at any time with
            :meth:`set_reward_fn` (a new reward-model version).
        segment_steps: segment length; ``on_segments`` receives each batch of finished segments.
        show_game_ends: r̂'s agent, too, sees each game of endless play as an episode (as the
            baseline does; ``--show-game-ends``). Segments and what teachers judge are the
            same either way: clips still run on across a game's end, which costs the penalty.

    A non-finite r̂ (NaN or ±inf, say from an observation the reward model never saw the like
    of) never reaches the agent: it gets 0 for that step instead, counted in
    ``nonfinite_rewards`` and logged once. (Raising would stop a run of days over one step; one
    NaN reward would poison the agent's value estimates for good.)

    With ``per_rollout`` set (on-policy agents, whose r̂ changes only between rollouts; see
    :class:`rlhp.loop.callbacks.RolloutReward`), steps return 0 and keep their observations and
    actions; :meth:`rollout_rewards` then computes r̂ for the whole rollout in one pass, which
    the agent adds to what its rollout buffer holds (0, or SB3's bootstrap at a time limit).
    The rewards are the per-step ones: the same model on the same inputs, batched.

    Composite (``Dict``) observations reach the agent as they are; segments and r̂ get them as
    flat rows (:class:`rlhp.envs.observations.ObsLayout`).
    """

    def __init__(
        self,
        venv: VecEnv,
        reward_fn: RewardFn | None,
        segment_steps: int,
        on_segments: Callable[[list[Segment]], None] | None = None,
        show_game_ends: bool = False,
    ) -> None:
        super().__init__(venv)
        self.show_game_ends = show_game_ends
        self.reward_fn = reward_fn
        self.on_segments = on_segments
        self.cutter = SegmentCutter(venv.num_envs, segment_steps)
        self.layout = ObsLayout.of(venv.observation_space)
        self.env_steps = 0  # a resumed run sets it from its checkpoint
        self.nonfinite_rewards = 0  # steps whose r̂ was NaN or inf, given 0 instead
        self._obs: Any = None
        self._actions: np.ndarray | None = None
        self.per_rollout = False
        self._pending: list[tuple[Any, np.ndarray]] = []

    def set_reward_fn(self, reward_fn: RewardFn | None) -> None:
        self.reward_fn = reward_fn

    def discard_rollout(self) -> None:
        """Forget the steps kept for :meth:`rollout_rewards` (a rollout that did not finish)."""
        self._pending = []

    def rollout_rewards(self) -> np.ndarray | None:
        """r̂ of the steps since the last call, ``(steps, n_envs)``; ``None`` if none were kept."""
        if not self._pending:
            return None
        assert self.reward_fn is not None
        obs = np.concatenate([o for o, _ in self._pending])
        actions = np.concatenate([a for _, a in self._pending])
        rewards = self._checked(np.asarray(self.reward_fn(obs, actions), dtype=np.float32))
        self._pending = []
        return rewards.reshape(-1, self.num_envs)

    def _checked(self, rewards: np.ndarray) -> np.ndarray:
        bad = ~np.isfinite(rewards)
        if bad.any():
            rewards = np.where(bad, np.float32(0.0), rewards)
            if self.nonfinite_rewards == 0:
                log.warning("r̂ is not finite (NaN or inf) for a step; the agent gets 0")
            self.nonfinite_rewards += int(bad.sum())
        return rewards

    def _rows(self, obs: Any) -> Any:
        return obs if self.layout is None else self.layout.flatten(obs)

    def reset(self) -> Any:
        obs = self.venv.reset()
        self._obs = self._rows(obs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        assert self._obs is not None and self._actions is not None, "step before reset"
        true = np.array(
            [info.get("label_reward", info["true_reward"]) for info in infos], dtype=np.float32
        )
        if self.on_segments is not None:
            states = [info.get("render_state") for info in infos]
            done = self.cutter.add(self._obs, self._actions, true, dones, self.env_steps, states)
            if done:
                self.on_segments(done)
        if self.reward_fn is None or self.show_game_ends:
            dones = self._game_ends(dones, infos)
        if self.per_rollout and self.reward_fn is not None:
            self._pending.append((self._obs, self._actions))
            rewards = np.zeros(self.num_envs, dtype=np.float32)
        elif self.reward_fn is not None:
            # One batched forward pass for the whole VecEnv step.
            rewards = np.asarray(self.reward_fn(self._obs, self._actions), dtype=np.float32)
            assert rewards.shape == (self.num_envs,), f"r̂ has shape {rewards.shape}"
            rewards = self._checked(rewards)
        self._obs = self._rows(obs)
        self.env_steps += self.num_envs
        return obs, rewards, dones, infos

    @staticmethod
    def _game_ends(dones: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        """A game over of endless play as the episode end it is for RL on the true reward."""
        over = np.array([bool(info.get("game_over")) for info in infos])
        if not over.any():
            return dones
        for i in np.flatnonzero(over & ~dones):
            info = infos[i]
            info["terminal_observation"] = info["final_obs"]
            # Lost: the value after it is 0. Cut by the emulator's frame cap: bootstrapped.
            info["TimeLimit.truncated"] = not info.get("game_terminated", True)
        return dones | over
