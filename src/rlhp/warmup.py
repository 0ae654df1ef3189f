"""What comes before RL on r̂: the first segments, the first labels and the reward pre-training.

Paper A.1: the first labels compare segments of the random initial policy, and the reward model
is pre-trained on them. With ``--demos`` the policy is first a behaviour clone of the demonstrations (Ibarz et al.
2018). PEBBLE (Lee et al. 2021) puts a phase before the first labels: the agent learns on
a state-entropy reward (:mod:`rlhp.exploration`) for ``--pretrain-steps``, and the first labels
compare that policy's segments instead.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rlhp.callbacks import run_callbacks
from rlhp.evaluation import random_policy
from rlhp.exploration import StateEntropyReward

if TYPE_CHECKING:
    import gymnasium as gym

    from rlhp.coordination import Coordinator
    from rlhp.training import Run


def obs_size(space: gym.Space) -> int:
    """Numbers per observation (what the state-entropy reward compares)."""
    return int(np.prod(space.shape)) if space.shape else 1


def initial_steps(run: Run) -> int:
    """Env steps whose segments the first labels are drawn from."""
    assert run.coordinator is not None
    n0 = run.coordinator.schedule.initial
    seg, n = run.preset.segment_steps, run.preset.n_envs
    steps = min(max(2 * n0 * seg, 4 * seg * n), run.cfg.steps // 10)
    # Enough segments that n0 distinct pairs exist: S (S − 1) / 2 ≥ n0.
    segments = math.ceil((1 + math.sqrt(1 + 8 * n0)) / 2) + 1
    steps = max(steps, min(math.ceil(segments / n) * seg * n, run.cfg.steps // 2))
    return max(n, steps - steps % n)


def pretrain(run: Run) -> None:
    """PEBBLE: learn on a state-entropy reward first, handing the segments over as usual, so
    that the first labels compare a policy's varied behaviour instead of random actions' (for
    at least as many steps as the random policy would have taken). A resumed run continues
    the phase where its checkpoint left it (with a fresh memory of states)."""
    assert run.model is not None
    run.reward_env.set_reward_fn(StateEntropyReward(obs_size(run.reward_env.observation_space)))
    try:
        remaining = max(run.cfg.pretrain_steps, initial_steps(run)) - run.reward_env.env_steps
        if remaining >= run.preset.n_envs:
            run.agent.learn(
                total_timesteps=remaining,
                callback=run_callbacks(run),
                reset_num_timesteps=run.agent.num_timesteps == 0,
                tb_log_name="rlhp",
            )
    finally:
        run.reward_env.set_reward_fn(run.model.predict)
        forget_return_scale(run.train_env)
    run.state.env_steps = run.reward_env.env_steps
    run.state.pretrain_done = True


def forget_return_scale(env: Any) -> None:
    """Under ``VecNormalize`` the agent's rewards are divided by the running std of its
    discounted return, and that running estimate weighs every step it has seen alike. Learnt on
    the state-entropy reward (positive, about 1 a step), it would keep r̂ (std 0.05 a step)
    scaled down for the rest of the run, and the policy would hardly learn from it (on Hopper
    with TRPO its action std grew instead of shrinking). r̂'s scale is learnt afresh."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    if isinstance(env, VecNormalize):
        env.ret_rms = RunningMeanStd(shape=())
        env.returns = np.zeros(env.num_envs)


def clone_demonstrations(run: Run) -> float:
    """Ibarz et al. 2018: the policy starts as a behaviour clone of ``--demos``; returns the
    last pass's negative log-likelihood of the demonstrated actions."""
    from stable_baselines3.common.vec_env import VecNormalize

    from rlhp.demos import Demos, behaviour_cloning

    normalizer = run.train_env if isinstance(run.train_env, VecNormalize) else None
    demos = Demos.open(run.cfg.demos or "")
    return behaviour_cloning(run.agent, demos, normalizer, run.cfg.bc_epochs, run.cfg.seed)


def initial_labels(run: Run, coordinator: Coordinator) -> None:
    """Paper A.1: the first labels come from the random initial policy (after ``pretrain``:
    from the pre-trained policy's segments), then the reward model's pre-training."""
    steps, n = initial_steps(run), run.preset.n_envs
    env = run.reward_env
    if env.env_steps + n <= steps:
        act = random_policy(run.preset, run.cfg.seed)
        obs: Any = env.reset()
        while env.env_steps + n <= steps:
            obs, _, _, _ = env.step(act(obs))
    run.state.env_steps = env.env_steps
    run.status.steps(run.state.env_steps)
    coordinator.initial(run.state.env_steps)
    run.state.initial_done = True
    run.state.next_round = env.env_steps + coordinator.round_every
