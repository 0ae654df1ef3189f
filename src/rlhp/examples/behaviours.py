"""Measures of behaviours no reward in the env describes, for ``rlhp evaluate --measure``.

Hopper-v5 (:func:`backflips`) and HalfCheetah-v5 (:func:`one_leg`), as Christiano et al. 2017
(§3.2) taught them from a person's judgements. Each is a plain function of an evaluation
:class:`~rlhp.loop.evaluation.Episode`; it replays the episode's simulator states in an env of its
own to see what touches the ground. It is a measure, not a teacher: a teacher judges clips by
what it wants to see more of, a measure counts whether the behaviour happened at all.

    rlhp evaluate runs/hopper-backflip --measure rlhp.examples.behaviours:backflips
    rlhp evaluate runs/cheetah-one-leg --measure rlhp.examples.behaviours:one_leg
"""

from __future__ import annotations

import functools
import math
from typing import Any

import gymnasium as gym
import numpy as np

from rlhp.envs.wrappers import touching_ground

# A backflip: a backward turn of at least 330° while nothing touches the ground...
BACKFLIP_DEGREES = 330.0
# ... then the first touch by the foot alone, the torso within 45° of upright, and it stays so
# (only the foot down, upright) for this long.
UPRIGHT_DEGREES = 45.0
STAND_SECONDS = 0.2
# The Half-Cheetah's legs, by their geoms' names.
FRONT_LEG = frozenset({"fthigh", "fshin", "ffoot"})
BACK_LEG = frozenset({"bthigh", "bshin", "bfoot"})
# The Hopper's foot: a landing touches the ground with it and nothing else.
HOPPER_FOOT = frozenset({"foot_geom"})


@functools.cache
def _env(env_id: str) -> Any:
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    return env


def ground_contacts(env_id: str, states: np.ndarray) -> list[frozenset[str]]:
    """For each state (``qpos ‖ qvel``), the names of the geoms touching the floor."""
    env = _env(env_id)
    model, data = env.model, env.data
    out = []
    for state in np.asarray(states, dtype=np.float64):
        env.set_state(state[: model.nq], state[model.nq : model.nq + model.nv])
        out.append(frozenset(model.geom(g).name for g in touching_ground(model, data)))
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The maximal runs ``[start, stop)`` where ``mask`` is true."""
    runs, start = [], None
    for t, on in enumerate(mask):
        if on and start is None:
            start = t
        elif not on and start is not None:
            runs.append((start, t))
            start = None
    if start is not None:
        runs.append((start, len(mask)))
    return runs


def backflips(episode: Any) -> dict[str, float]:
    """Hopper-v5: landed backflips, and backward turns of 330° or more in the air.

    The torso's pitch is ``qpos[2]`` (positive leans forward); a backward turn lowers it. An
    airborne phase is a run of steps in which nothing touches the floor; its turn is the pitch
    at its start less the pitch at its end. A turn counts as a *landed* backflip when the first
    touch after it is by the foot alone, the torso within 45° of upright, and for 0.2 s after
    only the foot touches and the torso stays within 45° of upright. A roll on the ground never
    counts: something touches it.
    """
    if episode.states is None:
        raise ValueError("backflips needs the simulator states of the episode (a MuJoCo task)")
    states = np.asarray(episode.states, dtype=np.float64)
    touching = ground_contacts(episode.env_id, states)
    pitch = states[:, 2]
    airborne = np.array([not t for t in touching])
    stand = max(1, int(round(STAND_SECONDS / (episode.dt or 0.008))))
    turns = landed = 0
    best = 0.0
    for start, stop in _runs(airborne):
        before = pitch[max(start - 1, 0)]
        turned = math.degrees(before - pitch[stop - 1])
        best = max(best, turned)
        if turned < BACKFLIP_DEGREES:
            continue
        turns += 1
        after = range(stop, min(stop + stand, len(states)))
        if len(after) < stand:
            continue  # the episode ended before it could land

        def upright(t: int) -> bool:
            off = (pitch[t] + math.pi) % (2 * math.pi) - math.pi
            return abs(math.degrees(off)) <= UPRIGHT_DEGREES

        if all(touching[t] <= HOPPER_FOOT and upright(t) for t in after) and touching[stop]:
            landed += 1
    return {
        "landed_backflips": float(landed),
        "air_turns": float(turns),
        "largest_air_turn_degrees": best,
        "airborne_share": float(airborne.mean()) if len(airborne) else 0.0,
    }


def one_leg(episode: Any) -> dict[str, float]:
    """HalfCheetah-v5: forward speed (m/s, the root's mean x velocity) and how often each leg
    touches the floor; the *other* leg is the one that touches it less, and ``other_leg_share``
    the share of steps in which any part of it (thigh, shin, foot) does."""
    if episode.states is None:
        raise ValueError("one_leg needs the simulator states of the episode (a MuJoCo task)")
    states = np.asarray(episode.states, dtype=np.float64)
    touching = ground_contacts(episode.env_id, states)
    nq = _env(episode.env_id).model.nq
    back = np.mean([bool(t & BACK_LEG) for t in touching])
    front = np.mean([bool(t & FRONT_LEG) for t in touching])
    return {
        "speed": float(np.mean(states[:, nq])),
        "back_leg_share": float(back),
        "front_leg_share": float(front),
        "other_leg_share": float(min(back, front)),
    }
