"""Demonstrations with preferences (Ibarz et al. 2018): ``rlhp demos`` and ``--demos PATH``.

A demonstration file holds whole episodes of someone acting well: a saved rlhp policy's
(``rlhp demos RUN_DIR --episodes N``), or a Minari dataset (``--demos minari:DATASET_ID``, one
installed where Minari keeps its datasets; ``pip install "minari[hdf5]"``). A run given
``--demos`` uses them twice:

1. **Behaviour cloning** before RL: the policy is trained to give the demonstrated actions high
   probability (``--bc-epochs`` passes of maximum likelihood), so RL starts near the
   demonstrator instead of at random.
2. **Auto-labelled preferences**: clips cut from the demonstrations are preferred to clips of
   the initial policy, as many pairs as the run's first labels, on top of the usual queries
   (they cost no label of the budget and are not in the store: they follow from the file).

Format (``.npz``, NumPy's zip of arrays): ``env_id``, ``episodes`` (a count), and per episode
``k``: ``obs_k`` ``(T+1, ...)`` (the last is the final observation), ``actions_k`` ``(T, ...)``,
``rewards_k`` ``(T,)`` (the true reward) and, where the env has one, ``states_k`` ``(T, ...)``
(the simulator state before each step, for clips).
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd

from rlhp.core.errors import RlhpError
from rlhp.core.segments import Segment

# ``--demos minari:DATASET_ID``: a Minari dataset instead of a file.
MINARI_PREFIX = "minari:"


@dataclass
class Episode:
    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    states: np.ndarray | None

    @property
    def true_return(self) -> float:
        return float(self.rewards.sum())


@dataclass
class Demos:
    env_id: str
    episodes: list[Episode]

    def save(self, path: str | Path) -> None:
        arrays: dict[str, Any] = {"env_id": np.array(self.env_id), "episodes": len(self.episodes)}
        for k, ep in enumerate(self.episodes):
            arrays[f"obs_{k}"] = ep.obs
            arrays[f"actions_{k}"] = ep.actions
            arrays[f"rewards_{k}"] = ep.rewards
            if ep.states is not None:
                arrays[f"states_{k}"] = ep.states
        # Through a file of our own: given a name, NumPy would add ".npz" to it.
        with open(path, "wb") as f:
            np.savez_compressed(f, **arrays)

    def check(self, where: str) -> Demos:
        """Raise :class:`RlhpError` with one line unless every episode is as the format says:
        at least one episode, ``T + 1`` observations for ``T ≥ 1`` actions and rewards (and
        states), numbers only, every observation, action and reward finite."""
        if not self.episodes:
            raise RlhpError(f"--demos {where}: no episodes")
        for k, ep in enumerate(self.episodes):
            t = len(ep.actions)
            arrays = {"obs": ep.obs, "actions": ep.actions, "rewards": ep.rewards}
            if ep.states is not None:
                arrays["states"] = ep.states
            for name, a in arrays.items():
                if a.dtype.kind not in "biuf" or a.ndim < 1:
                    raise RlhpError(f"--demos {where}: episode {k}'s {name} are not numbers")
                if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
                    raise RlhpError(f"--demos {where}: episode {k}'s {name} are not all finite")
            if t < 1 or len(ep.obs) != t + 1 or len(ep.rewards) != t:
                raise RlhpError(
                    f"--demos {where}: episode {k} has {len(ep.obs)} observations, {t} actions "
                    f"and {len(ep.rewards)} rewards (T + 1, T and T, T ≥ 1)"
                )
            if ep.states is not None and len(ep.states) != t:
                raise RlhpError(
                    f"--demos {where}: episode {k} has {len(ep.states)} states for {t} steps"
                )
        return self

    @classmethod
    def open(cls, spec: str | Path) -> Demos:
        """``--demos``' demonstrations: a file of :meth:`save`, or ``minari:DATASET_ID``."""
        if str(spec).startswith(MINARI_PREFIX):
            return cls.from_minari(str(spec).removeprefix(MINARI_PREFIX))
        return cls.load(spec)

    @classmethod
    def from_minari(cls, dataset_id: str) -> Demos:
        """The episodes of a local Minari dataset (observations, actions, rewards; Minari keeps
        no simulator states, so these clips are used for fitting, never shown)."""
        try:
            import minari
        except ImportError:
            raise RlhpError(
                f"--demos minari:{dataset_id} needs Minari: pip install 'minari[hdf5]'"
            ) from None
        try:
            dataset = minari.load_dataset(dataset_id)
        except Exception as exc:  # Minari raises several kinds for a missing or bad dataset
            raise RlhpError(f"--demos minari:{dataset_id}: cannot load it ({exc})") from None
        episodes = []
        for ep in dataset.iterate_episodes():
            if not isinstance(ep.observations, np.ndarray) or not isinstance(
                ep.actions, np.ndarray
            ):
                raise RlhpError(
                    f"--demos minari:{dataset_id}: dict or tuple spaces are not supported"
                )
            episodes.append(
                Episode(ep.observations, ep.actions, np.asarray(ep.rewards, np.float32), None)
            )
        spec = dataset.env_spec
        if spec is None:
            raise RlhpError(f"--demos minari:{dataset_id}: the dataset names no environment")
        return cls(spec.id, episodes).check(f"minari:{dataset_id}")

    @classmethod
    def load(cls, path: str | Path) -> Demos:
        try:
            with np.load(path, allow_pickle=False) as data:
                n = int(data["episodes"])
                if not 0 <= n <= len(data.files):
                    raise ValueError(f"{n} episodes in a file of {len(data.files)} arrays")
                episodes = [
                    Episode(
                        data[f"obs_{k}"],
                        data[f"actions_{k}"],
                        data[f"rewards_{k}"].astype(np.float32),
                        data[f"states_{k}"] if f"states_{k}" in data.files else None,
                    )
                    for k in range(n)
                ]
                demos = cls(str(data["env_id"]), episodes)
        except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile) as exc:
            raise RlhpError(f"--demos {path}: not an rlhp demonstration file ({exc})") from None
        return demos.check(str(path))

    def transitions(self) -> tuple[np.ndarray, np.ndarray]:
        """Every (observation, action) pair of every episode."""
        obs = np.concatenate([ep.obs[: len(ep.actions)] for ep in self.episodes])
        actions = np.concatenate([ep.actions for ep in self.episodes])
        return obs, actions

    def segments(self, length: int) -> list[Segment]:
        """Non-overlapping clips of ``length`` steps cut from the episodes."""
        out = []
        for ep in self.episodes:
            for start in range(0, len(ep.actions) - length + 1, length):
                stop = start + length
                out.append(
                    Segment(
                        obs=ep.obs[start:stop],
                        actions=ep.actions[start:stop],
                        true_rewards=ep.rewards[start:stop],
                        states=None if ep.states is None else ep.states[start:stop],
                        env_step=0,
                    )
                )
        return out


def behaviour_cloning(
    agent: Any,
    demos: Demos,
    normalizer: Any,
    epochs: int,
    seed: int,
    progress: Callable[[int, int], None] | None = None,
) -> float:
    """Maximum-likelihood training of ``agent``'s policy on the demonstrated actions; returns
    the last epoch's mean negative log-likelihood. PPO, A2C, TRPO (their policy's
    ``evaluate_actions``) and SAC (its actor's squashed Gaussian) are supported.

    With a ``normalizer`` (a ``VecNormalize``), the observations are normalised with the
    demonstrations' statistics, which then stay fixed for the rest of the run (the rewards'
    statistics still run). The clone is a function of the normalised observations: statistics
    that move with the agent's own states change what it sees. Measured on HalfCheetah-v5 (a
    clone at 3,800): PPO on the true reward kept 2,700–3,800 over 25,000 steps with them fixed
    and fell to 30–80 within 5,000 with them running, as the stochastic clone's first falls
    moved the variance of one coordinate 6.5× in 1,024 steps."""
    import torch
    from stable_baselines3.common.utils import obs_as_tensor

    obs, actions = demos.transitions()
    if normalizer is not None:  # the policy sees normalised observations: the demos'
        normalizer.obs_rms.update(obs)
        normalizer.obs_rms = FixedStats.of(normalizer.obs_rms)
        obs = normalizer.normalize_obs(obs)
    policy = agent.policy
    rng = np.random.default_rng(seed)
    batch = 256
    nll = float("nan")
    policy.set_training_mode(True)
    actor = getattr(agent, "actor", None)
    optimizer = actor.optimizer if actor is not None else policy.optimizer
    for epoch in range(epochs):
        if progress is not None:
            progress(epoch, epochs)
        order = rng.permutation(len(obs))
        losses = []
        for start in range(0, len(obs), batch):
            idx = order[start : start + batch]
            o = obs_as_tensor(obs[idx], agent.device)
            a = torch.as_tensor(actions[idx], device=agent.device)
            if actor is not None:  # SAC: the actor's tanh-squashed Gaussian, on scaled actions
                mean, log_std, _ = actor.get_action_dist_params(o)
                dist = actor.action_dist.proba_distribution(mean, log_std)
                scaled = torch.as_tensor(policy.scale_action(actions[idx]), device=agent.device)
                log_prob = dist.log_prob(scaled.clamp(-1 + 1e-6, 1 - 1e-6))
            else:
                _, log_prob, _ = policy.evaluate_actions(o, a)
            loss = -log_prob.mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))
        nll = float(np.mean(losses))
    policy.set_training_mode(False)
    return nll


class FixedStats(RunningMeanStd):
    """Running mean and variance that no longer run: ``update`` keeps them as they are."""

    @classmethod
    def of(cls, stats: RunningMeanStd) -> FixedStats:
        fixed = cls(shape=stats.mean.shape)
        fixed.mean, fixed.var, fixed.count = stats.mean.copy(), stats.var.copy(), stats.count
        return fixed

    def update(self, arr: np.ndarray) -> None:
        return None
