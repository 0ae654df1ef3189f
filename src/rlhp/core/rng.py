"""Every random stream and seed of a run, named in one place.

A run's seed gives each consumer of randomness a stream of its own (NumPy's ``SeedSequence``
of ``[seed, stream]``), so that adding draws to one (more queries, a longer fit) leaves the
others as they were. Evaluations and videos play episodes on seeds apart from the training
envs' (``seed``, ``seed + 1``, ...).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch

# The streams of numpy.random.default_rng([seed, STREAM, ...]).
TEACHER_STREAM = 1  # a synthetic teacher's noise (B-Pref's stochastic, mistaken, ... teachers)
QUERY_STREAM = 2  # candidate pairs drawn for queries, and the random selector's picks
FIT_STREAM = 5  # the reward fitter's bootstrap resamples and minibatch order

# Evaluation k plays episodes seeded from seed + EVAL_SEED_OFFSET + EVAL_SEED_STRIDE * k.
EVAL_SEED_OFFSET = 100_000
EVAL_SEED_STRIDE = 1000
# Episodes that a run never saw (rlhp evaluate, rlhp video, --video-every) start here.
FRESH_SEED_OFFSET = 10_000_000


def stream(seed: int, which: int, *more: int) -> np.random.Generator:
    """The generator of stream ``which`` of a run seeded ``seed`` (``more`` splits it further:
    a restarted worker adds its start time, so it does not repeat its earlier draws)."""
    return np.random.default_rng([seed, which, *more])


def eval_seed(run_seed: int, index: int) -> int:
    """The episodes' seed of a run's evaluation number ``index`` (0 for the first): apart from
    the training envs' seeds, and another for each evaluation."""
    return run_seed + EVAL_SEED_OFFSET + EVAL_SEED_STRIDE * index


def fresh_seed(run_seed: int) -> int:
    """The first seed of episodes the run never saw (episode ``k`` gets this + ``k``)."""
    return run_seed + FRESH_SEED_OFFSET


@contextlib.contextmanager
def seeded_draws(seed: int) -> Iterator[None]:
    """Torch's generator seeded with ``seed`` inside, restored after: a policy that samples its
    actions (``eval_deterministic`` off) draws the same actions for the same seed, and playing
    it leaves the run's own stream of draws as it was."""
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        yield
