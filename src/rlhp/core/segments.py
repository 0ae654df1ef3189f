"""Segments: fixed-length pieces of the policy's own behaviour (paper §2.1, "trajectory segments").

A segment owns copies of its arrays, never views into a rollout buffer or a trajectory, so the
bounded pool of recent segments (kept in the store, see :mod:`rlhp.store`) holds a bounded amount
of memory (a known leak of earlier implementations, DESIGN.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Segment:
    """``length`` consecutive steps of one environment, inside one episode.

    Attributes:
        obs: observations ``o_t`` the actions were taken in, shape ``(L, *obs_shape)``.
        actions: actions ``a_t``, shape ``(L, *act_shape)`` (``(L,)`` for discrete actions).
        true_rewards: the environment's own reward, kept aside for synthetic teachers and for
            evaluation only; never shown to the agent in a learned-reward run.
        states: simulator state before each step (MuJoCo ``qpos ‖ qvel``), used to render clips
            for people; ``None`` where the environment has no replayable state.
        env_step: global environment step at which the segment started.
        id: the store's id once the segment is stored.
    """

    obs: np.ndarray
    actions: np.ndarray
    true_rewards: np.ndarray
    states: np.ndarray | None = None
    env_step: int = 0
    id: int | None = None

    def __post_init__(self) -> None:
        n = len(self.obs)
        if len(self.actions) != n or len(self.true_rewards) != n:
            raise ValueError(
                f"segment arrays disagree in length: obs {n}, actions {len(self.actions)}, "
                f"true_rewards {len(self.true_rewards)}"
            )
        if self.states is not None and len(self.states) != n:
            raise ValueError(f"segment states have length {len(self.states)}, expected {n}")

    def __len__(self) -> int:
        return len(self.obs)

    @property
    def true_return(self) -> float:
        return float(np.sum(self.true_rewards))


def _stored_obs(obs: np.ndarray) -> np.ndarray:
    """Observations as a segment keeps them: the env's dtype, floats as float32.

    Integer and boolean observations (uint8 frames, MinAtar's bool grids) keep their dtype, a
    quarter of float32's space or less; the reward model casts them at its input. Floating ones
    (MuJoCo's are float64) are stored as float32, the precision the reward model computes in.
    Stacked frames are held once each (:func:`compact_frames`).
    """
    if np.issubdtype(obs.dtype, np.floating):
        return obs.astype(np.float32, copy=False)
    return compact_frames(obs)


def stacked_frames(obs: np.ndarray) -> np.ndarray | None:
    """The distinct frames of consecutive frame-stacked observations, else ``None``.

    ``obs`` is ``(L, S, H, W)``: step ``t`` shows frames ``t .. t+S−1`` of a sequence when every
    step's last ``S−1`` frames are the next step's first (Atari's 4 stacked frames, inside one
    game). Then the ``L+S−1`` frames ``(L+S−1, H, W)`` hold the same content as the ``L·S``.
    Integer and boolean frames only (exact comparison).
    """
    if obs.ndim < 4 or obs.dtype.kind not in "uib" or len(obs) < 2 or obs.shape[1] < 2:
        return None
    if not np.array_equal(obs[1:, :-1], obs[:-1, 1:]):
        return None
    return np.concatenate([obs[0], obs[1:, -1]])


def frames_view(frames: np.ndarray, stack: int) -> np.ndarray:
    """``(L+S−1, H, W)`` frames as the ``(L, S, H, W)`` stacked observations, without a copy
    (a read-only view)."""
    view = np.lib.stride_tricks.sliding_window_view(frames, stack, axis=0)  # (L, H, W, S)
    return np.moveaxis(view, -1, 1)


def compact_frames(obs: np.ndarray) -> np.ndarray:
    """``obs`` as a view over its distinct frames where it is frame-stacked (a quarter of the
    memory with 4 stacked frames), else ``obs`` itself."""
    frames = stacked_frames(obs)
    return obs if frames is None else frames_view(frames, obs.shape[1])


@dataclass
class _Partial:
    obs: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    states: list[np.ndarray] = field(default_factory=list)
    start_step: int = 0


class SegmentCutter:
    """Cuts the steps of ``n_envs`` parallel environments into segments of ``length`` steps.

    Steps are fed one vectorised step at a time; a segment never crosses an episode boundary (the
    unfinished piece is dropped when an episode ends).
    """

    def __init__(self, n_envs: int, length: int) -> None:
        if length < 1:
            raise ValueError(f"segment length must be at least 1, got {length}")
        self.n_envs = n_envs
        self.length = length
        self._partials = [_Partial() for _ in range(n_envs)]

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        true_rewards: np.ndarray,
        dones: np.ndarray,
        env_step: int,
        states: Sequence[np.ndarray | None] | None = None,
    ) -> list[Segment]:
        """Add one vectorised step; returns the segments completed by it."""
        finished: list[Segment] = []
        for i, part in enumerate(self._partials):
            if not part.obs:
                part.start_step = env_step
            part.obs.append(np.array(obs[i], copy=True))
            part.actions.append(np.array(actions[i], copy=True))
            part.rewards.append(float(true_rewards[i]))
            state = None if states is None else states[i]
            if state is not None:
                part.states.append(np.asarray(state, dtype=np.float64).copy())
            if len(part.obs) == self.length:
                finished.append(
                    Segment(
                        obs=_stored_obs(np.stack(part.obs)),
                        actions=np.stack(part.actions),
                        true_rewards=np.asarray(part.rewards, dtype=np.float32),
                        states=np.stack(part.states) if len(part.states) == self.length else None,
                        env_step=part.start_step,
                    )
                )
                self._partials[i] = _Partial()
            elif dones[i]:
                self._partials[i] = _Partial()
        return finished
