"""The parts of a run that both modes build alike, each from the run's config in one place.

The one-process mode (:class:`rlhp.loop.coordination.SyncCoordinator`) and the worker processes
(:mod:`rlhp.loop.workers`) ask and fit with the same parts, built here: the label schedule, the
teacher, the asking step (query maker, selector and teacher together) and the reward fitter.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from rlhp.config import TrainConfig
from rlhp.core.judgements import parse_feedback
from rlhp.core.rng import QUERY_STREAM, TEACHER_STREAM, stream
from rlhp.core.segments import Segment
from rlhp.envs.presets import EnvPreset
from rlhp.feedback.asking import Asker
from rlhp.feedback.demos import Demos
from rlhp.feedback.queries import QueryMaker
from rlhp.feedback.schedule import LabelSchedule
from rlhp.feedback.selection import make_selector
from rlhp.feedback.teachers import Crowd, SimulatedTeacher, Teacher, make_teacher
from rlhp.reward import RewardModel
from rlhp.reward.fitting import RewardFitter
from rlhp.store import Store


def label_schedule(cfg: TrainConfig, preset: EnvPreset) -> LabelSchedule:
    """The schedule of a run: its budget, the task's rate constant (2·10⁶ on MuJoCo, 5·10⁶
    on Atari) and its first labels (a fraction, or a number such as Atari's 500)."""
    return LabelSchedule(
        cfg.labels, cfg.steps, cfg.initial_fraction(), preset.label_rate_c, cfg.schedule
    )


def run_teacher(cfg: TrainConfig, *more: int) -> Teacher | Crowd | None:
    """The run's synthetic or scripted teacher on its own random stream; ``None`` where people
    answer on the page (``--teacher human``) or no labels are asked (``--reward true``)."""
    if cfg.reward != "learned" or cfg.teacher == "human":
        return None
    teacher = make_teacher(cfg.teacher, stream(cfg.seed, TEACHER_STREAM, *more))
    if "corrections" in parse_feedback(cfg.feedback):  # it tries actions in the task's own env
        for member in teacher.members if isinstance(teacher, Crowd) else [teacher]:
            if isinstance(member, SimulatedTeacher):
                member.world = cfg.preset().make_env
    return teacher


def make_asker(
    cfg: TrainConfig,
    store: Store,
    schedule: LabelSchedule,
    teacher: Teacher | Crowd | None,
    rng: np.random.Generator | None = None,
) -> Asker:
    """The asking step: the schedule's labels as queries chosen by the run's selector (drawing
    from ``rng``, by default the run's query stream), answered by ``teacher`` (``None``: people,
    through the page)."""
    maker = QueryMaker(
        store,
        make_selector(cfg.selection),
        cfg.candidate_factor,
        cfg.pool_size,
        rng if rng is not None else stream(cfg.seed, QUERY_STREAM),
        cfg.clips_per_query,
        cfg.answers_per_query,
        parse_feedback(cfg.feedback),
    )
    return Asker(store, maker, schedule, cfg.labels, cfg.pool_size, teacher, cfg.ask_ahead)


def make_fitter(
    cfg: TrainConfig, preset: EnvPreset, store: Store, model: RewardModel, models_dir: Path
) -> RewardFitter:
    """The fitter of a run as its config says (window, ε, demonstrations)."""
    demos: list[Segment] | None = None
    if cfg.demos:
        demos = Demos.open(cfg.demos).segments(preset.segment_steps)
    return RewardFitter(
        store,
        model,
        models_dir,
        cfg.fit.val_fraction,
        cfg.label_window,
        base_error_rate=cfg.fit.random_answer_prob,
        labeller_weights=cfg.fit.labeller_weights,
        demo_segments=demos,
        demo_pairs=round(cfg.labels * cfg.initial_fraction()),
        seed=cfg.seed,
        action_space=_action_space(preset)
        if "corrections" in parse_feedback(cfg.feedback)
        else None,
    )


def _action_space(preset: EnvPreset) -> gym.Space:
    """The task's action space (from an env made for it and closed again)."""
    env = preset.make_env()
    try:
        return env.action_space
    finally:
        env.close()
