"""Teachers: who judges a pair of segments.

* :class:`SimulatedTeacher` covers the synthetic oracle of the paper (§3.1: prefers the segment
  with the higher true return) and the B-Pref simulated teachers (Lee et al. 2021, "B-Pref:
  Benchmarking Preference-Based Reinforcement Learning"): rationality β, myopia γ, mistake ε and
  the skip / equal thresholds, with the six named presets of that paper.
* :class:`CallableTeacher` wraps a user's Python function (scripted preferences, for behaviours
  that have no reward function, like the paper's "backflip" of §3.2).
* The human teacher is the web page (:mod:`rlhp.web`); it answers through the store.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rlhp.errors import RlhpError
from rlhp.segments import Segment


class Teacher(Protocol):
    """Judges a pair of segments: ``"left"``, ``"right"``, ``"equal"`` or ``"incomparable"``."""

    name: str

    def judge(self, left: Segment, right: Segment) -> str: ...


@dataclass
class SimulatedTeacher:
    """A synthetic teacher that judges by the true reward.

    Args:
        beta: rationality; ``P(left) = sigmoid(β (R_left − R_right))``; ``inf`` answers
            deterministically (the paper's oracle).
        gamma: myopia; step ``t`` of a segment of length ``L`` weighs ``γ^(L−1−t)``.
        eps: probability of flipping the answer (a mistake).
        skip_threshold: skip (answer "incomparable") when neither segment's return exceeds this
            fraction of the typical segment return.
        equal_threshold: answer "equal" when the returns differ by less than this fraction of the
            typical segment return.
        rng: the teacher's own random generator.

    B-Pref scales its thresholds by the average return of a segment; here that scale is the
    running mean of ``|R|`` over the segments this teacher has seen.
    """

    name: str = "oracle"
    beta: float = math.inf
    gamma: float = 1.0
    eps: float = 0.0
    skip_threshold: float = 0.0
    equal_threshold: float = 0.0
    rng: np.random.Generator | None = None

    def __post_init__(self) -> None:
        if self.rng is None:
            self.rng = np.random.default_rng()
        self._scale_sum = 0.0
        self._scale_n = 0

    def _return(self, seg: Segment) -> float:
        r = np.asarray(seg.true_rewards, dtype=np.float64)
        if self.gamma == 1.0:
            return float(r.sum())
        weights = self.gamma ** np.arange(len(r) - 1, -1, -1)
        return float(np.dot(weights, r))

    def judge(self, left: Segment, right: Segment) -> str:
        r1, r2 = self._return(left), self._return(right)
        self._scale_sum += abs(r1) + abs(r2)
        self._scale_n += 2
        scale = self._scale_sum / self._scale_n
        if self.skip_threshold > 0 and max(r1, r2) < self.skip_threshold * scale:
            return "incomparable"
        if self.equal_threshold > 0 and abs(r1 - r2) < self.equal_threshold * scale:
            return "equal"
        if math.isinf(self.beta):
            if r1 == r2:
                return "equal"
            answer = "left" if r1 > r2 else "right"
        else:
            z = float(np.clip(self.beta * (r1 - r2), -50, 50))
            p_left = 1.0 / (1.0 + math.exp(-z))
            answer = "left" if self.rng.random() < p_left else "right"
        if self.eps > 0 and self.rng.random() < self.eps:
            answer = "right" if answer == "left" else "left"
        return answer


# B-Pref (Lee et al. 2021, §4): the six simulated teachers.
SIMULATED_TEACHERS: dict[str, dict[str, float]] = {
    "oracle": {},
    "stoc": {"beta": 1.0},
    "mistake": {"eps": 0.1},
    "skip": {"skip_threshold": 0.1},
    "equal": {"equal_threshold": 0.1},
    "myopic": {"gamma": 0.9},
}


class TeacherError(RlhpError):
    """A teacher failed to judge (for example, a user callable raised)."""


class CallableTeacher:
    """A user function ``f(left: Segment, right: Segment)`` as a teacher.

    The function returns ``"left"``/``"right"``/``"equal"``/``"incomparable"``, or a number:
    positive for left, negative for right, zero for equal, ``None`` for incomparable.
    """

    def __init__(self, fn: Callable[[Segment, Segment], object], name: str) -> None:
        self.fn = fn
        self.name = name

    def judge(self, left: Segment, right: Segment) -> str:
        try:
            answer = self.fn(left, right)
        except Exception as exc:
            raise TeacherError(f"teacher {self.name} raised {type(exc).__name__}: {exc}") from exc
        if answer is None:
            return "incomparable"
        if isinstance(answer, str):
            if answer not in ("left", "right", "equal", "incomparable"):
                raise TeacherError(
                    f"teacher {self.name} returned {answer!r}; expected left, right, equal or "
                    "incomparable"
                )
            return answer
        if isinstance(answer, int | float | np.number):
            value = float(answer)
            return "left" if value > 0 else "right" if value < 0 else "equal"
        raise TeacherError(f"teacher {self.name} returned a {type(answer).__name__}")


def load_callable(spec: str) -> Callable[[Segment, Segment], object]:
    """Resolve ``python:MODULE:FUNC`` (MODULE importable, or a path to a .py file)."""
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] != "python" or not parts[1] or not parts[2]:
        raise RlhpError(f"teacher {spec!r} must look like python:MODULE:FUNC")
    module_name, func_name = parts[1], parts[2]
    try:
        if module_name.endswith(".py"):
            loader_spec = importlib.util.spec_from_file_location("rlhp_user_teacher", module_name)
            if loader_spec is None or loader_spec.loader is None:
                raise ImportError(f"cannot load {module_name}")
            module = importlib.util.module_from_spec(loader_spec)
            loader_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except Exception as exc:
        raise RlhpError(f"cannot import teacher module {module_name!r}: {exc}") from None
    fn = getattr(module, func_name, None)
    if not callable(fn):
        raise RlhpError(f"teacher module {module_name!r} has no function {func_name!r}")
    return fn


def make_teacher(spec: str, rng: np.random.Generator) -> Teacher:
    """Build a teacher from its command-line name (``oracle``, ``stoc``, ``python:M:F`` …)."""
    if spec in SIMULATED_TEACHERS:
        return SimulatedTeacher(name=spec, rng=rng, **SIMULATED_TEACHERS[spec])
    if spec.startswith("python:"):
        return CallableTeacher(load_callable(spec), name=spec)
    raise RlhpError(f"teacher {spec!r} cannot judge synchronously")
