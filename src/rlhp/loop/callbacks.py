"""The run's work between agent steps, as Stable-Baselines3 callbacks (composed in a list).

Each callback is given only what it uses, as SB3's own are (``EvalCallback(eval_env,
eval_freq)``): the run's state it advances, the reward wrapper it reads, and the run's actions
(evaluate, checkpoint, record a clip) as plain callables. :meth:`rlhp.loop.run.Run.callbacks`
composes them.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

from rlhp.core.errors import RlhpError
from rlhp.envs.reward_wrapper import LearnedRewardVecEnv
from rlhp.loop.checkpoints import RunState
from rlhp.loop.coordination import Coordinator
from rlhp.loop.progress_bar import ProgressBar


class TrackSteps(BaseCallback):
    """The run state and the progress bar follow the env steps."""

    def __init__(self, state: RunState, reward_env: LearnedRewardVecEnv, bar: ProgressBar) -> None:
        super().__init__()
        self.state, self.reward_env, self.bar = state, reward_env, bar

    def _on_step(self) -> bool:
        self.state.env_steps = self.reward_env.env_steps
        self.bar.steps(self.state.env_steps)
        return True


class Coordinate(BaseCallback):
    """r̂ changes only at a rollout's start: PPO, A2C and TRPO compute a rollout's advantages
    from its rewards, which must all come from one reward model. (SAC starts a "rollout" every
    step, so it takes each new version at once.) Between, the policy hands over its segments."""

    def __init__(
        self, state: RunState, reward_env: LearnedRewardVecEnv, coordinator: Coordinator
    ) -> None:
        super().__init__()
        self.state, self.reward_env, self.coordinator = state, reward_env, coordinator

    def _on_rollout_start(self) -> None:
        if self.state.initial_done:
            self.coordinator.before_rollout(self.reward_env.env_steps)

    def _on_step(self) -> bool:
        self.coordinator.on_step(self.reward_env.env_steps)
        return True


class RolloutReward(BaseCallback):
    """r̂ for a whole rollout in one pass at its end (on-policy agents; the reward wrapper's
    ``per_rollout``): added to the rollout buffer's rewards, then the returns and advantages
    are computed again. One batch of ``n_steps × n_envs`` inputs costs a fraction of as many
    small ones (MinAtar: 1,024 frames against 128 calls of 8).

    ``reward_fn`` is r̂ itself (not PEBBLE's state-entropy reward, which remembers the states
    it saw); ``scaled`` says that something between the wrapper and the agent rescales the
    rewards step by step (VecNormalize), which a rollout's rewards added at its end would miss.
    """

    def __init__(
        self,
        reward_env: LearnedRewardVecEnv,
        reward_fn: Callable[..., np.ndarray] | None,
        scaled: bool,
    ) -> None:
        super().__init__()
        self.reward_env, self.reward_fn, self.scaled = reward_env, reward_fn, scaled

    def _on_training_start(self) -> None:
        env = self.reward_env
        env.per_rollout = (
            isinstance(self.model, OnPolicyAlgorithm)
            and self.reward_fn is not None
            and env.reward_fn == self.reward_fn
            and not self.scaled
        )

    def _on_training_end(self) -> None:
        self.reward_env.per_rollout = False
        self.reward_env.discard_rollout()

    def _on_rollout_start(self) -> None:
        self.reward_env.discard_rollout()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        rewards = self.reward_env.rollout_rewards()
        if rewards is None:
            return
        assert isinstance(self.model, OnPolicyAlgorithm)
        buffer = self.model.rollout_buffer
        assert rewards.shape == buffer.rewards.shape, (rewards.shape, buffer.rewards.shape)
        buffer.rewards += rewards
        buffer.compute_returns_and_advantage(
            last_values=self.locals["values"], dones=self.locals["dones"]
        )


class Evaluate(BaseCallback):
    """``evaluate()`` on the true reward every ``every`` env steps; the final one comes after
    the last step, from the run itself."""

    def __init__(
        self,
        state: RunState,
        every: int,
        evaluate: Callable[[], object],
        at_last_step: Callable[[], bool],
    ) -> None:
        super().__init__()
        self.state, self.every, self.evaluate, self.at_last_step = (
            state,
            every,
            evaluate,
            at_last_step,
        )

    def _on_step(self) -> bool:
        if self.state.env_steps >= self.state.next_eval and not self.at_last_step():
            self.evaluate()
            self.state.next_eval += self.every
        return True


class Checkpoint(BaseCallback):
    """``checkpoint()`` every ``every`` env steps."""

    def __init__(self, state: RunState, every: int, checkpoint: Callable[[], None]) -> None:
        super().__init__()
        self.state, self.every, self.checkpoint = state, every, checkpoint

    def _on_step(self) -> bool:
        if self.state.env_steps >= self.state.next_checkpoint:
            self.checkpoint()
            self.state.next_checkpoint += self.every
        return True


class RecordVideo(BaseCallback):
    """A short clip of the current policy every ``every`` env steps: ``clip(steps, logger)``
    writes ``videos/step-N.mp4`` and TensorBoard's images. A clip that cannot be rendered here
    (no OpenGL) warns once and ends the clips, not the run."""

    def __init__(
        self, state: RunState, every: int | None, clip: Callable[[int, object], object]
    ) -> None:
        super().__init__()
        self.state, self.every, self.clip = state, every, clip

    def _init_callback(self) -> None:
        every = self.every
        self.next_clip = None if every is None else (self.state.env_steps // every + 1) * every

    def _on_step(self) -> bool:
        every, steps = self.every, self.state.env_steps
        if every is None or self.next_clip is None or steps < self.next_clip:
            return True
        try:
            self.clip(steps, self.model.logger)
        except RlhpError as exc:  # no renderer here: the run matters more than its clips
            warnings.warn(f"--video-every: {exc}; no more clips in this run", stacklevel=1)
            self.next_clip = None
            return True
        self.next_clip = (steps // every + 1) * every
        return True


class StepBudget(BaseCallback):
    """Stop before a step that would overshoot the budget."""

    def __init__(self, at_last_step: Callable[[], bool]) -> None:
        super().__init__()
        self.at_last_step = at_last_step

    def _on_step(self) -> bool:
        return not self.at_last_step()
