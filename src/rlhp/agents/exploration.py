"""Unsupervised pre-training: an intrinsic reward for visiting new states (PEBBLE, Lee et al. 2021).

Before the first query the agent learns for ``--pretrain-steps`` env steps on a particle-based
estimate of its state entropy instead of r̂: each new state is paid its distance to the k-th
nearest neighbour among the states seen recently (k = 5, PEBBLE's value). A policy that spreads
out over the state space earns more, so the segments the first queries are drawn from show more
kinds of behaviour than uniform random actions do (which, on MuJoCo, mostly twitch in place).

The reward is divided by the running standard deviation of its own values: its scale then does
not depend on the task's units (joint angles against velocities), and it stays positive.
"""

from __future__ import annotations

import numpy as np

from rlhp.core.errors import RlhpError

# PEBBLE's k for the k-nearest-neighbour entropy estimate.
KNN_K = 5
# States the estimate compares against: the most recent this many (a ring buffer).
MEMORY = 10_000
# Beyond this many numbers per observation a k-NN over raw observations costs more than the
# env step it rewards (an 84×84×4 Atari frame stack is 28,224).
MAX_OBS_SIZE = 4096


def knn_distances(queries: np.ndarray, points: np.ndarray, k: int) -> np.ndarray:
    """The Euclidean distance from each query ``(n, d)`` to its k-th nearest of ``points (m, d)``.

    A query is not its own neighbour unless it is also among ``points``. Needs ``m >= k``.
    """
    if len(points) < k:
        raise ValueError(f"need at least k={k} points, got {len(points)}")
    q = queries.astype(np.float64, copy=False)
    p = points.astype(np.float64, copy=False)
    # |q − p|² = |q|² − 2 q·p + |p|²: one matrix product instead of an (n, m, d) difference.
    sq = (q * q).sum(1)[:, None] - 2.0 * q @ p.T + (p * p).sum(1)[None, :]
    kth = np.partition(np.maximum(sq, 0.0), k - 1, axis=1)[:, k - 1]
    return np.sqrt(kth)


def check_obs_size(obs_size: int) -> None:
    """:class:`RlhpError` for observations too large to compare raw (pixels)."""
    if obs_size > MAX_OBS_SIZE:
        raise RlhpError(
            f"--pretrain-steps: the state-entropy reward compares raw observations, and "
            f"{obs_size} numbers each are too many (at most {MAX_OBS_SIZE}; pixels are not "
            "supported)"
        )


class StateEntropyReward:
    """The intrinsic reward of unsupervised pre-training, as a batched ``reward_fn(obs, actions)``.

    Each call pays every env's new observation its k-th-nearest-neighbour distance to the states
    of earlier calls (the last ``memory`` of them), divided by the running standard deviation of
    all distances paid so far; then the observations join the memory. Until the memory holds k
    states the reward is 0.

    Args:
        obs_size: numbers per observation (observations are flattened).
        k: which neighbour's distance (PEBBLE: 5).
        memory: how many recent states to compare against.
    """

    def __init__(self, obs_size: int, k: int = KNN_K, memory: int = MEMORY) -> None:
        check_obs_size(obs_size)
        self.k = k
        self._states = np.zeros((memory, obs_size), dtype=np.float32)
        self._size = 0
        self._next = 0
        # Running moments of the distances paid (Chan et al.'s parallel update).
        self._count = 0
        self._mean = 0.0
        self._m2 = 0.0

    @property
    def std(self) -> float:
        """The running standard deviation the distances are divided by (1 until there are two)."""
        if self._count < 2:
            return 1.0
        return max(float(np.sqrt(self._m2 / self._count)), 1e-8)

    def __call__(self, obs: np.ndarray, actions: np.ndarray | None = None) -> np.ndarray:
        flat = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        if self._size >= self.k:
            dist = knn_distances(flat, self._states[: self._size], self.k)
            self._update_moments(dist)
            rewards = (dist / self.std).astype(np.float32)
        else:
            rewards = np.zeros(len(flat), dtype=np.float32)
        self._remember(flat)
        return rewards

    def _remember(self, flat: np.ndarray) -> None:
        cap = len(self._states)
        for row in flat[-cap:]:
            self._states[self._next] = row
            self._next = (self._next + 1) % cap
            self._size = min(self._size + 1, cap)

    def _update_moments(self, x: np.ndarray) -> None:
        n, mean = len(x), float(x.mean())
        m2 = float(((x - mean) ** 2).sum())
        total = self._count + n
        delta = mean - self._mean
        self._mean += delta * n / total
        self._m2 += m2 + delta * delta * self._count * n / total
        self._count = total
