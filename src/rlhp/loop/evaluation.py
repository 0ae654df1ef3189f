"""Evaluation on the true reward, which is never used to train a learned-reward agent."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from rlhp.core.layout import ObsLayout
from rlhp.core.rng import seeded_draws
from rlhp.envs.observations import batch_size
from rlhp.envs.presets import EnvPreset
from rlhp.reward.fitting import pearson
from rlhp.store.rundir import RunDir

Policy = Callable[[np.ndarray], np.ndarray]
RewardFn = Callable[[Any, np.ndarray], np.ndarray]


def evaluate(preset: EnvPreset, policy: Policy, n_episodes: int, seed: int) -> np.ndarray:
    """True returns of ``n_episodes`` fixed-horizon episodes, run side by side.

    Where the env plays on after a game over (:class:`rlhp.envs.pixels.ContinuousPlay`, Atari and
    MinAtar), an episode's return is its first game's score (within the horizon).

    Args:
        preset: builds the env (fixed horizon, so every episode lasts ``preset.horizon`` steps).
        policy: maps a batch of raw observations ``(n, ...)`` to a batch of actions.
        n_episodes: episodes (one env each).
        seed: seeds the episodes' initial states and a sampling policy's draws
            (:func:`seeded_draws`).
    """
    return evaluate_episodes(preset, policy, n_episodes, seed)[0]


# Where an env says that an episode succeeded: Meta-World's ``info["success"]``,
# Gymnasium-Robotics' ``info["is_success"]`` (1.0 at each step the task is done).
SUCCESS_KEYS = ("success", "is_success")


@dataclass
class Episode:
    """What an evaluation episode did, for a behaviour measure (``rlhp evaluate --measure``).

    Attributes:
        env_id: the task.
        states: the simulator state before each step (MuJoCo: ``qpos ‖ qvel``), ``(T, ...)``;
            ``None`` for an env without one.
        actions: the action of each step, ``(T, ...)``.
        true_rewards: the env's reward of each step, ``(T,)``.
        dt: the simulated seconds between steps, where the env has them.
    """

    env_id: str
    states: np.ndarray | None
    actions: np.ndarray
    true_rewards: np.ndarray
    dt: float | None


def evaluate_episodes(
    preset: EnvPreset, policy: Policy, n_episodes: int, seed: int
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`evaluate`'s returns, and whether each episode succeeded at some step, for envs
    that say so in ``info`` (:data:`SUCCESS_KEYS`; ``None`` for the others)."""
    return play_episodes(preset, policy, n_episodes, seed)[:2]


def evaluate_reward(
    preset: EnvPreset,
    policy: Policy,
    n_episodes: int,
    seed: int,
    reward_fn: RewardFn,
    segment_steps: int,
) -> tuple[np.ndarray, float]:
    """:func:`evaluate`'s returns, and how well r̂ describes the states the policy visits now:
    the Pearson correlation of r̂'s and the true reward's sums over the episodes' consecutive
    ``segment_steps``-step pieces (NaN where either does not vary). Where the env plays on after
    a game over (Atari, MinAtar) the pieces run to the horizon, as the policy plays in training;
    the returns still count the first game. The paper's account of the
    offline reward model's failure (§3.3) is this number falling as the policy moves away from
    the states that were labelled. Where a policy earns nearly the same true reward in every
    piece (balanced on InvertedPendulum) the number says little, and is NaN where it is the same.
    ``reward_fn`` draws no random numbers, so the returns are :func:`evaluate`'s exactly."""
    venv = DummyVecEnv([preset.make_env for _ in range(n_episodes)])
    layout = ObsLayout.of(venv.observation_space)
    try:
        with seeded_draws(seed):
            returns, _, steps = _play(
                venv, policy, preset.horizon, seed, reward=(reward_fn, layout)
            )
    finally:
        venv.close()
    size = max(1, int(segment_steps))
    pieces: list[tuple[float, float]] = []
    for mine in steps:
        learned = np.array([r_hat for _, r_hat, _ in mine], dtype=np.float64)
        true = np.array([r for _, _, r in mine], dtype=np.float64)
        for start in range(0, len(mine) - size + 1, size):
            pieces.append((learned[start : start + size].sum(), true[start : start + size].sum()))
    pairs = np.array(pieces).reshape(-1, 2)
    return returns, pearson(pairs[:, 0], pairs[:, 1])


def play_episodes(
    preset: EnvPreset, policy: Policy, n_episodes: int, seed: int, record: bool = False
) -> tuple[np.ndarray, np.ndarray | None, list[Episode]]:
    """:func:`evaluate_episodes`, and with ``record`` each episode's states, actions and
    rewards (to its first game's end, as its return counts them)."""
    venv = DummyVecEnv([preset.make_env for _ in range(n_episodes)])
    try:
        with seeded_draws(seed):
            returns, success, steps = _play(venv, policy, preset.horizon, seed, record)
        if not record:
            return returns, success, []
        unwrapped = venv.envs[0].unwrapped
        dt = getattr(unwrapped, "dt", None)
        episodes = [
            Episode(
                env_id=preset.env_id,
                states=None
                if any(s is None for s, _, _ in mine)
                else np.stack([s for s, _, _ in mine]),
                actions=np.stack([a for _, a, _ in mine]),
                true_rewards=np.array([r for _, _, r in mine], dtype=np.float64),
                dt=None if dt is None else float(dt),
            )
            for mine in steps
        ]
        return returns, success, episodes
    finally:
        venv.close()


def _play(
    venv: DummyVecEnv,
    policy: Policy,
    horizon: int,
    seed: int,
    record: bool = False,
    reward: tuple[RewardFn, ObsLayout | None] | None = None,
) -> tuple[np.ndarray, np.ndarray | None, list[list[tuple[Any, Any, float]]]]:
    """Returns, success, and per env and step with ``record`` ``(render state, action, true
    reward)`` while its first game lasts, with ``reward`` ``(None, r̂, true reward)`` to the
    horizon."""
    venv.seed(seed)
    obs: Any = venv.reset()
    returns = np.zeros(venv.num_envs)
    playing = np.ones(venv.num_envs, dtype=bool)
    succeeded = np.zeros(venv.num_envs, dtype=bool)
    steps: list[list[tuple[Any, Any, float]]] = [[] for _ in range(venv.num_envs)]
    told = False
    reward_fn, layout = reward if reward is not None else (None, None)
    for _ in range(horizon):
        actions = policy(obs)
        if reward_fn is not None:
            rows = obs if layout is None else layout.flatten(obs)
            r_hat = np.asarray(reward_fn(rows, np.asarray(actions)), dtype=np.float64)
            r_hat = np.where(np.isfinite(r_hat), r_hat, 0.0)  # as the agent gets it
        obs, _, dones, infos = venv.step(actions)
        if reward_fn is not None:  # every step to the horizon: the policy plays on after a game
            for i, info in enumerate(infos):
                steps[i].append((None, float(r_hat[i]), float(info["true_reward"])))
        if record:
            for i, info in enumerate(infos):
                if playing[i]:
                    steps[i].append((info.get("render_state"), np.asarray(actions[i]),
                                     float(info["true_reward"])))  # fmt: skip
        returns += playing * np.array([info["true_reward"] for info in infos])
        for i, info in enumerate(infos):
            for key in SUCCESS_KEYS:
                value = info.get(key)
                if isinstance(value, (bool, int, float, np.bool_, np.number)):
                    told = True
                    succeeded[i] |= bool(playing[i] and float(value) >= 1.0)
        playing &= ~np.array([bool(info.get("game_over")) for info in infos])
        if dones.all() or (reward_fn is None and not playing.any()):
            break
    return returns, succeeded if told else None, steps


def random_policy(preset: EnvPreset, seed: int) -> Policy:
    space = preset.make_env().action_space
    space.seed(seed)
    return lambda obs: np.stack([space.sample() for _ in range(batch_size(obs))])


EVAL_FIELDS = [
    "env_steps",
    "labels_used",
    "true_return_mean",
    "true_return_std",
    "wall_seconds",
    "reward_true_correlation",
]


class EvalLog:
    """The learning curve: ``evaluations.csv`` (and the same rows in ``progress.jsonl``)."""

    def __init__(self, rundir: RunDir) -> None:
        self.csv = rundir.evaluations
        self.jsonl = rundir.progress

    def append(self, row: dict[str, float | int | None]) -> None:
        new = not self.csv.exists()
        fields = EVAL_FIELDS if new else self._header()
        with open(self.csv, "a", newline="") as fh:
            # A curve begun before a column was added keeps its own columns.
            writer = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow(row)
        with open(self.jsonl, "a") as fh:
            fh.write(json.dumps(row) + "\n")

    def _header(self) -> list[str]:
        with open(self.csv, newline="") as fh:
            return next(csv.reader(fh), None) or EVAL_FIELDS

    def reset(self) -> None:
        for path in (self.csv, self.jsonl):
            path.unlink(missing_ok=True)

    def drop_after(self, env_steps: int) -> int | None:
        """Drop rows logged after ``env_steps`` (they belong to a policy that no longer
        exists, after a resume from an earlier checkpoint); returns how many rows remain
        (``None`` if there is no curve yet)."""
        if not self.csv.exists():
            return None
        with open(self.csv, newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if int(r["env_steps"]) <= env_steps]
        fields = self._header()
        with open(self.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)
        return len(rows)
