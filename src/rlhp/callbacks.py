"""The run's work between agent steps, as Stable-Baselines3 callbacks (composed in a list)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from stable_baselines3.common.callbacks import BaseCallback, CallbackList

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


class Evaluate(_RunCallback):
    """Evaluate on the true reward every ``eval_every`` steps (the final one comes after)."""

    def _on_step(self) -> bool:
        state = self.run.state
        if state.env_steps >= state.next_eval and not self.run.at_last_step():
            self.run.evaluate(self.run.cfg.eval_episodes)
            state.next_eval += self.run.cfg.eval_every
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
    """In this order: steps, asking and fitting, evaluation, checkpoint, budget."""
    return CallbackList(
        [TrackSteps(run), Coordinate(run), Evaluate(run), Checkpoint(run), StepBudget(run)]
    )
