"""The run's work between agent steps, as Stable-Baselines3 callbacks (composed in a list)."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

from rlhp.errors import RlhpError

if TYPE_CHECKING:
    from rlhp.training import Run


class _RunCallback(BaseCallback):
    def __init__(self, run: Run) -> None:
        super().__init__()
        self.run = run


class TrackSteps(_RunCallback):
    """The run state and the progress bar follow the env steps."""

    def _on_step(self) -> bool:
        self.run.state.env_steps = self.run.reward_env.env_steps
        self.run.status.steps(self.run.state.env_steps)
        return True


class Coordinate(_RunCallback):
    """r̂ changes only at a rollout's start: PPO, A2C and TRPO compute a rollout's advantages
    from its rewards, which must all come from one reward model. (SAC starts a "rollout" every
    step, so it takes each new version at once.) Between, the policy hands over its segments."""

    def _on_rollout_start(self) -> None:
        if self.run.state.initial_done and self.run.coordinator is not None:
            self.run.coordinator.before_rollout(self.run.reward_env.env_steps)

    def _on_step(self) -> bool:
        if self.run.coordinator is not None:
            self.run.coordinator.on_step(self.run.reward_env.env_steps)
        return True


class RolloutReward(_RunCallback):
    """r̂ for a whole rollout in one pass at its end (on-policy agents; the reward wrapper's
    ``per_rollout``): added to the rollout buffer's rewards, then the returns and advantages
    are computed again. One batch of ``n_steps × n_envs`` inputs costs a fraction of as many
    small ones (MinAtar: 1,024 frames against 128 calls of 8)."""

    def _on_training_start(self) -> None:
        run = self.run
        # Only r̂ itself (not PEBBLE's state-entropy reward, which remembers the states it
        # saw), and only where the agent sees the wrapper's rewards as they are: VecNormalize
        # scales them step by step.
        run.reward_env.per_rollout = (
            isinstance(self.model, OnPolicyAlgorithm)
            and run.model is not None
            and run.reward_env.reward_fn == run.model.predict
            and run.train_env is run.reward_env
        )

    def _on_training_end(self) -> None:
        self.run.reward_env.per_rollout = False
        self.run.reward_env.discard_rollout()

    def _on_rollout_start(self) -> None:
        self.run.reward_env.discard_rollout()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        rewards = self.run.reward_env.rollout_rewards()
        if rewards is None:
            return
        assert isinstance(self.model, OnPolicyAlgorithm)
        buffer = self.model.rollout_buffer
        assert rewards.shape == buffer.rewards.shape, (rewards.shape, buffer.rewards.shape)
        buffer.rewards += rewards
        buffer.compute_returns_and_advantage(
            last_values=self.locals["values"], dones=self.locals["dones"]
        )


class Evaluate(_RunCallback):
    """Evaluate on the true reward every ``eval_every`` steps (the final one comes after)."""

    def _on_step(self) -> bool:
        state = self.run.state
        if state.env_steps >= state.next_eval and not self.run.at_last_step():
            self.run.evaluate(self.run.cfg.eval_episodes)
            state.next_eval += self.run.cfg.eval_every
        return True


class RecordVideo(_RunCallback):
    """A short clip of the current policy every ``video_every`` env steps: ``videos/step-N.mp4``
    and TensorBoard's images. Its env is its own, seeded apart from the run's, and the same at
    every clip (so the clips show the behaviour change, not new start states); the policy acts
    deterministically. The run draws nothing from its own generators for it."""

    def _init_callback(self) -> None:
        every = self.run.cfg.video_every
        self.next_clip = None if every is None else (self.run.state.env_steps // every + 1) * every

    def _on_step(self) -> bool:
        every, steps = self.run.cfg.video_every, self.run.state.env_steps
        if every is None or self.next_clip is None or steps < self.next_clip:
            return True
        from rlhp.api import fresh_seed
        from rlhp.video import training_clip

        run = self.run
        path = run.rundir.videos / f"step-{steps:010d}.mp4"
        reward_fn = run.model.predict if run.model is not None else None
        try:
            training_clip(
                run.preset, run._act, reward_fn, path, fresh_seed(run.cfg), self.model.logger, steps
            )
        except RlhpError as exc:  # no renderer here: the run matters more than its clips
            warnings.warn(f"--video-every: {exc}; no more clips in this run", stacklevel=1)
            self.next_clip = None
            return True
        self.next_clip = (steps // every + 1) * every
        return True


class Checkpoint(_RunCallback):
    def _on_step(self) -> bool:
        state = self.run.state
        if state.env_steps >= state.next_checkpoint:
            self.run.checkpoint()
            state.next_checkpoint += self.run.cfg.checkpoint_every
        return True


class StepBudget(_RunCallback):
    """Stop before a step that would overshoot the budget."""

    def _on_step(self) -> bool:
        return not self.run.at_last_step()


def run_callbacks(run: Run) -> CallbackList:
    """In this order: steps, r̂ per rollout, asking and fitting, evaluation, video, checkpoint,
    budget."""
    return CallbackList(
        [
            TrackSteps(run),
            RolloutReward(run),
            Coordinate(run),
            Evaluate(run),
            RecordVideo(run),
            Checkpoint(run),
            StepBudget(run),
        ]
    )
