"""Teachers that judge a behaviour as a person would: a backflip (Hopper-v5) and running on one
leg (HalfCheetah-v5), the paper's novel behaviours (Christiano et al. 2017, §3.2).

Each is a plain ``python:MODULE:FUNC`` teacher::

    rlhp train --env Hopper-v5 --teacher python:rlhp.examples.teachers:backflip
    rlhp train --env HalfCheetah-v5 --teacher python:rlhp.examples.teachers:one_leg

and reads only what a person watching the clip sees: the body's pose and motion (replayed from
the clip's simulator states) and what touches the ground. A person does not hold the first clips
to the finished behaviour: nothing a random policy does is a backflip, and "neither" teaches
nothing. They prefer what is closer *given what the agent can do now*, and raise the bar as it
improves. Each teacher keeps the clips it has seen and judges in stages set by them (numbered
from 1 here; ``stage()`` counts from 0):

*Backflip* (stage by the median backward turn in the air of the last clips seen; a turn counts
from a take-off within 45° of upright, as a backflip starts standing, and in a clip that begins
in the air, from its first frame):

1. nothing turns yet: the clip that jumps higher, then the one that leans back further in the
   air; one that falls over loses, and the longer it lies on the ground the more (a fall at
   once loses more than one at the clip's end, and getting up gains: counted only as "fell or
   not", every clip of a Hopper that had learned to lie still was as bad as every other, and it
   never got up);
2. clips turn in the air: the larger backward turn made *in the air* (a roll on the ground turns
   as far and is not it: something touches the ground), time on the ground loses more;
3. clips turn most of the way: only a landed turn (the first touch by the foot, upright) beats a
   larger one; a crash loses a full turn's worth.

*One leg* (either leg may carry: the *other* leg is the one that touches less in the clip;
stage by how often the other leg touched in the last clips):

1. the other leg is often down: the clip in which it touches less, then the faster one; a clip
   that runs backwards loses as if its other leg touched for a tenth more of it per m/s (the
   first rule alone taught a quick backward run with the front leg a third down), and the
   torso or head on the ground counts as the other leg down (the next run learned to creep
   along on its body, neither leg carrying);
2. it is mostly up: the faster clip, each tenth of the clip with the other leg down costing
   all of its speed (PPO on the true reward gallops with the other leg down in 7% of the
   steps; were a touch to cost only a third, the quicker gallop would still beat the run on
   one leg).

The judge first held the back leg to be the carrying one. Both runs with it galloped on both
legs, the front one down in 13-23% of the steps; a person asked for a run on one leg takes
either.

The answers are noisy as a person's are: B-Pref's stochastic teacher (the left clip chosen with
probability σ(difference / spread), the spread being the recent clips' standard deviation of
the score in use), and "equal" when the scores are within 5% of the spread.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlhp.examples.behaviours import (
    BACK_LEG,
    FRONT_LEG,
    HOPPER_FOOT,
    UPRIGHT_DEGREES,
    ground_contacts,
)

# How many recent clips set the stage and the spread.
MEMORY = 200
# Scores within this share of the spread are "equal".
EQUAL_SHARE = 0.05
# A turn in the air counts towards a backflip only from a take-off within this many degrees of
# upright. Counted from any take-off, the judge taught a Hopper to stand upside down on its foot
# and hop, turning back in each hop and forward again on the ground: half a turn in every hop,
# and no flip.
TAKEOFF_DEGREES = 45.0


@dataclass
class ClipView:
    """What a person sees in a clip of the Hopper or the Half-Cheetah."""

    air_turn: float  # the largest backward turn in one airborne stretch (degrees)
    air_lean: float  # the largest backward lean reached in the air (degrees from upright)
    height: float  # the highest the root rose above where it started (m)
    fell: bool  # something but the feet touched the ground
    landed: bool  # a turn of 330° or more in the air, then down on the foot, upright
    speed: float  # forward speed (m/s)
    front_share: float  # steps in which the front leg touched the ground (Half-Cheetah)
    body_share: float = 0.0  # steps in which the torso or head touched it (Half-Cheetah)
    back_share: float = 0.0  # steps in which the back leg touched it (Half-Cheetah)
    down_share: float = 0.0  # steps in which something but the foot touched it (Hopper)

    @property
    def other_share(self) -> float:
        """The share of the steps in which the leg that touches less touched (Half-Cheetah)."""
        return min(self.front_share, self.back_share)


def _pitch_off_upright(pitch: np.ndarray) -> np.ndarray:
    return (pitch + np.pi) % (2 * np.pi) - np.pi


def view(segment: Any, env_id: str) -> ClipView:
    """A clip as a person sees it (from its simulator states)."""
    states = np.asarray(segment.states, dtype=np.float64)
    touching = ground_contacts(env_id, states)
    nq = (states.shape[1]) // 2
    if env_id.startswith("HalfCheetah"):
        front = np.mean([bool(t & FRONT_LEG) for t in touching])
        back = np.mean([bool(t & BACK_LEG) for t in touching])
        body = np.mean([bool(t & {"torso", "head"}) for t in touching])
        speed = float(states[:, nq].mean())
        return ClipView(
            air_turn=0.0,
            air_lean=0.0,
            height=0.0,
            fell=False,
            landed=False,
            speed=speed,
            front_share=float(front),
            body_share=float(body),
            back_share=float(back),
        )
    pitch = states[:, 2]
    airborne = np.array([not t for t in touching])
    turn = lean = 0.0
    landed = False
    t = 0
    while t < len(states):
        if not airborne[t]:
            t += 1
            continue
        start = t
        while t < len(states) and airborne[t]:
            t += 1
        before = pitch[max(start - 1, 0)]
        if abs(math.degrees(_pitch_off_upright(before))) > TAKEOFF_DEGREES:
            continue  # it left the ground lying or upside down: no start of a backflip
        turned = math.degrees(before - pitch[t - 1])
        turn = max(turn, turned)
        lean = max(lean, float(np.degrees(-_pitch_off_upright(pitch[start:t])).max()))
        if turned >= 330 and t < len(states):
            rest = range(t, len(states))
            landed |= all(
                touching[k] <= HOPPER_FOOT
                and abs(math.degrees(_pitch_off_upright(pitch[k]))) <= UPRIGHT_DEGREES
                for k in rest
            )
    down = [bool(c - HOPPER_FOOT) for c in touching]
    height = float(states[:, 1].max() - states[0, 1])
    return ClipView(
        air_turn=turn,
        air_lean=max(lean, 0.0),
        height=height,
        fell=any(down),
        landed=landed,
        speed=0.0,
        front_share=0.0,
        down_share=float(np.mean(down)),
    )


@dataclass
class _Judge:
    """A person's judgement with a rising standard: ``stage_of`` reads the recent clips,
    ``score`` scores a clip in a stage."""

    env_id: str
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    seen: deque[ClipView] = field(default_factory=lambda: deque(maxlen=MEMORY))

    def stage(self) -> int:
        raise NotImplementedError

    def score(self, clip: ClipView, stage: int) -> float:
        raise NotImplementedError

    def assess(self, a: ClipView, b: ClipView) -> tuple[int, float | None]:
        """Remember two clips seen, and judge them without the noise: the stage, and the
        probability that a person picks ``a`` (``None``: too close to tell, "equal")."""
        self.seen.extend((a, b))
        stage = self.stage()
        scores = np.array([self.score(c, stage) for c in self.seen])
        spread = float(scores.std()) or 1.0
        difference = self.score(a, stage) - self.score(b, stage)
        if abs(difference) < EQUAL_SHARE * spread:
            return stage, None
        return stage, 1.0 / (1.0 + math.exp(-float(np.clip(difference / spread, -50, 50))))

    def __call__(self, left: Any, right: Any) -> str:
        _, p_left = self.assess(view(left, self.env_id), view(right, self.env_id))
        if p_left is None:
            return "equal"
        return "left" if self.rng.random() < p_left else "right"


class BackflipJudge(_Judge):
    def stage(self) -> int:
        turns = np.median([c.air_turn for c in self.seen]) if self.seen else 0.0
        return 0 if turns < 45 else 1 if turns < 240 else 2

    def score(self, clip: ClipView, stage: int) -> float:
        if stage == 0:  # jump, lean back in the air; do not fall, or not for long
            down = 40 * clip.fell + 60 * clip.down_share
            return 100 * clip.height + clip.air_lean + clip.air_turn - down
        if stage == 1:  # turn in the air; a fall costs 45°, and more the longer it lies
            return clip.air_turn + 20 * clip.height - 45 * clip.fell - 90 * clip.down_share
        return clip.air_turn + 360 * clip.landed - 360 * clip.fell  # land it


class OneLegJudge(_Judge):
    def stage(self) -> int:
        other = np.median([c.other_share for c in self.seen]) if self.seen else 1.0
        return 0 if other > 0.1 else 1

    def score(self, clip: ClipView, stage: int) -> float:
        # The body on the ground (flipped, or sitting) is no run on a leg: as bad as the other
        # leg down.
        down = clip.other_share + clip.body_share
        if stage == 0:  # keep one leg up, then go forward; running backwards is wrong
            return -10 * down + 0.1 * clip.speed + 3 * min(clip.speed, 0.0)
        return clip.speed - 10 * down * max(abs(clip.speed), 1.0)


_backflip = BackflipJudge("Hopper-v5")
_one_leg = OneLegJudge("HalfCheetah-v5")


def backflip(left: Any, right: Any) -> str:
    """``--teacher python:rlhp.examples.teachers:backflip`` (Hopper-v5)."""
    return _backflip(left, right)


def one_leg(left: Any, right: Any) -> str:
    """``--teacher python:rlhp.examples.teachers:one_leg`` (HalfCheetah-v5)."""
    return _one_leg(left, right)
