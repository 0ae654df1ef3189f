"""A run's plan: its config checked and its task built, before the run directory is touched."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

from rlhp.agents.exploration import check_obs_size
from rlhp.agents.factory import check_action_space, resolve_device
from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.core.judgements import parse_feedback
from rlhp.core.layout import LAYOUT_KEY, ObsLayout
from rlhp.envs.presets import EnvPreset
from rlhp.envs.wrappers import physics_state
from rlhp.feedback.demos import Demos
from rlhp.feedback.teachers import Crowd, Teacher
from rlhp.loop.checkpoints import Checkpoints
from rlhp.loop.parts import run_teacher
from rlhp.loop.warmup import obs_size
from rlhp.reward import make_reward_model
from rlhp.store import Store
from rlhp.store.rundir import RunDir
from rlhp.store.transfer import seeded_env


@dataclass
class Plan:
    """Everything checked before the run directory is touched."""

    cfg: TrainConfig
    preset: EnvPreset
    run_dir: Path
    resume: bool
    teacher: Teacher | Crowd | None
    trust: bool = False  # a checkpoint in pickle files (an earlier rlhp's) may be loaded


def _check_corrections(cfg: TrainConfig, env: gym.Env, model: Any) -> None:
    """Corrections say which action was better: r̂ must see the action, and a simulated
    teacher must be able to replay a clip's steps to try other actions."""
    if not getattr(getattr(model, "encoder", None), "with_actions", False):
        raise RlhpError(
            "--feedback corrections: r̂ must see the action to learn which one was better "
            "(--reward-inputs obs+action)"
        )
    if not isinstance(env.action_space, gym.spaces.Discrete | gym.spaces.Box):
        raise RlhpError(f"--feedback corrections: cannot correct actions of {env.action_space}")
    simulated = not (cfg.teacher == "human" or cfg.teacher.startswith("python:"))
    if simulated and physics_state(env) is None:
        raise RlhpError(
            f"--feedback corrections: the simulated teachers replay a clip's steps from the "
            f"simulator's state, which {cfg.env_id} does not give; correct on the page "
            "(--teacher human) or with a python:MODULE:FUNC teacher"
        )


def _absolute_teacher(spec: str) -> str:
    """``python:FILE.py:FUNC`` with FILE absolute (other teachers as they are)."""
    parts = spec.split(":")
    if len(parts) == 3 and parts[0] == "python" and parts[1].endswith(".py"):
        parts[1] = str(Path(parts[1]).expanduser().resolve())
    return ":".join(parts)


def _check_layout(rundir: RunDir, space: gym.Space, env_id: str) -> None:
    """A store that holds segments of composite observations (a resumed run, or labels
    imported from an export) must hold them in this env's layout: rows of another layout
    would be read as if they were this one's. Segments of a vector observation must be as wide
    as this env's."""
    if not rundir.db.exists():
        return
    mine = ObsLayout.of(space)
    vector = mine is None and isinstance(space, gym.spaces.Box) and len(space.shape) == 1
    with Store(rundir.root, create=False) as store:
        stored = store.get_meta(LAYOUT_KEY)
        held = store.recent_segments(1) if vector else []
    try:
        theirs = ObsLayout.from_json(stored) if stored is not None else None
    except ValueError as exc:
        raise RlhpError(f"{rundir.db}: its {LAYOUT_KEY} does not read ({exc})") from None
    if theirs is not None and theirs != mine:
        raise RlhpError(
            f"{rundir.root}'s segments hold observations laid out as {theirs}; {env_id}'s are "
            f"{mine if mine is not None else 'one array'}"
        )
    if held and held[0].obs.shape[1:] != space.shape:
        raise RlhpError(
            f"{rundir.root}'s segments hold observations of shape {held[0].obs.shape[1:]}; "
            f"{env_id}'s here are {space.shape}{_CONTACTS_HINT}"
        )


# The one option that changes a task's vector observation (so a run's, for the same env id).
_CONTACTS_HINT = " (recorded with another --observe-contacts?)"


def plan_run(cfg: TrainConfig, resume: bool = False, trust: bool = False) -> Plan:
    """Validate a run; raises :class:`RlhpError` before anything is written.

    ``trust``: a resume may load a checkpoint that an earlier rlhp wrote as pickle files (which
    run their writer's code when loaded); without it such a run is refused.
    """
    cfg.validate()
    cfg.apply_ablation()  # idempotent: a resumed run's saved config already has it applied
    rundir = RunDir(cfg.run_dir)
    if rundir.root.exists() and not rundir.root.is_dir():
        raise RlhpError(f"--run-dir {rundir.root} exists and is not a directory")
    if resume:
        if not rundir.is_run():
            raise RlhpError(f"cannot resume: {rundir.root} is not an rlhp run directory")
        saved = json.loads(rundir.config.read_text())
        if saved["env_id"] != cfg.env_id:
            raise RlhpError(
                f"cannot resume: {rundir.root} is a run on {saved['env_id']}, not {cfg.env_id}"
            )
        newest = Checkpoints(rundir).newest()
        if newest is not None and Checkpoints.pickled(newest):
            Checkpoints.check_trusted(newest, trust)
        # Refuses a newer schema, changing nothing; migrates an older one (the run goes on).
        Store(rundir.root, create=False).close()
        cfg = TrainConfig.from_dict(saved)
        # Where the run is now (it may have been moved or copied since it was started).
        cfg.run_dir = str(rundir.root)
        if cfg.teacher.startswith("python:") and cfg.reward == "learned":
            # Resuming imports code named by the run directory: say whose.
            print(f"rlhp: resuming with the run's teacher {cfg.teacher} (its code is imported)",
                  file=sys.stderr)  # fmt: skip
    else:
        # A teacher given as a file is kept by its absolute path, so that the run resumes
        # with the same file from any directory.
        cfg.teacher = _absolute_teacher(cfg.teacher)
    if not resume and rundir.is_run():
        seeded = seeded_env(rundir.root)  # `rlhp import` put labels there for a new run
        if seeded is None:
            raise RlhpError(
                f"{rundir.root} already holds a run; pass --resume to continue it or choose "
                "another --run-dir"
            )
        if seeded != cfg.env_id:
            raise RlhpError(f"{rundir.root} holds imported labels of {seeded}, not {cfg.env_id}")
    preset = cfg.preset()
    resolve_device(cfg.device, preset)  # --device cuda without a GPU: refused here, not later
    if preset.segment_steps > preset.horizon:
        raise RlhpError(
            f"segments of {preset.segment_steps} steps do not fit in {cfg.env_id}'s "
            f"{preset.horizon}-step episodes"
        )
    try:
        env = preset.make_env()
    except gym.error.DependencyNotInstalled as exc:
        raise RlhpError(f"{cfg.env_id}: {exc}") from None
    try:
        check_action_space(cfg.algo, env.action_space, cfg.env_id)
        if cfg.reward == "learned":
            try:
                model = make_reward_model(env.observation_space, env.action_space, cfg.fit)
            except TypeError as exc:
                raise RlhpError(str(exc)) from None
            if "corrections" in parse_feedback(cfg.feedback):
                _check_corrections(cfg, env, model)
        if cfg.pretrain_steps:
            check_obs_size(obs_size(env.observation_space))  # no pixels
        _check_layout(rundir, env.observation_space, cfg.env_id)
        if cfg.demos and isinstance(env.observation_space, gym.spaces.Dict):
            raise RlhpError(f"--demos: demonstrations are read for Box observations only; "
                            f"{cfg.env_id}'s are a Dict")  # fmt: skip
        if cfg.demos:
            demos = Demos.open(cfg.demos)
            if demos.env_id != cfg.env_id:
                raise RlhpError(f"--demos {cfg.demos}: demonstrations of {demos.env_id}, "
                                f"not {cfg.env_id}")  # fmt: skip
            shape = demos.episodes[0].obs.shape[1:]
            vector = len(env.observation_space.shape or ()) == 1
            if vector and shape != env.observation_space.shape:
                raise RlhpError(f"--demos {cfg.demos}: observations of shape {shape}; "
                                f"{cfg.env_id}'s here are {env.observation_space.shape}"
                                f"{_CONTACTS_HINT}")  # fmt: skip
    finally:
        env.close()
    teacher = run_teacher(cfg)  # a user's teacher function that cannot be imported stops here
    return Plan(cfg=cfg, preset=preset, run_dir=rundir.root, resume=resume, teacher=teacher,
                trust=trust)  # fmt: skip
