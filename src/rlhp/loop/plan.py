"""A run's plan: its config checked and its task built, before the run directory is touched."""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

from rlhp.agents.exploration import check_obs_size
from rlhp.agents.factory import check_action_space, resolve_device
from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.envs.presets import EnvPreset, get_preset
from rlhp.feedback.demos import Demos
from rlhp.feedback.teachers import Crowd, Teacher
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


def _plays_endlessly(preset: EnvPreset) -> bool:
    # The pixel presets' wrappers (rlhp.envs.pixels) hide a game's end and penalise it for teachers.
    wrap = preset.wrap
    return isinstance(wrap, functools.partial) and "end_penalty" in wrap.keywords


def run_preset(cfg: TrainConfig) -> EnvPreset:
    """The env preset of a run: the task's, with the run's own choices put over it."""
    preset = get_preset(cfg.env_id)
    overrides: dict[str, Any] = {}
    n_envs = cfg.n_envs if cfg.n_envs is not None else preset.algo_n_envs.get(cfg.algo)
    if n_envs is not None:
        overrides["n_envs"] = n_envs
    if cfg.segment_steps is not None:
        overrides["segment_steps"] = cfg.segment_steps
    if cfg.label_rate_c is not None:
        overrides["label_rate_c"] = cfg.label_rate_c
    if cfg.learning_starts is not None:
        algos = dict(preset.algo_kwargs)
        algos[cfg.algo] = {**algos.get(cfg.algo, {}), "learning_starts": cfg.learning_starts}
        overrides["algo_kwargs"] = algos
    if cfg.show_game_ends and not _plays_endlessly(preset):
        raise RlhpError(f"--show-game-ends: {cfg.env_id} has no endless play whose ends to show")
    if cfg.end_penalty is not None:
        wrap = preset.wrap
        if not _plays_endlessly(preset):
            raise RlhpError(f"--end-penalty: {cfg.env_id} has no game end to penalise")
        assert isinstance(wrap, functools.partial)
        keywords = {**wrap.keywords, "end_penalty": float(cfg.end_penalty)}
        overrides["wrap"] = functools.partial(wrap.func, *wrap.args, **keywords)
    return preset.with_overrides(**overrides) if overrides else preset


def plan_run(cfg: TrainConfig, resume: bool = False) -> Plan:
    """Validate a run; raises :class:`RlhpError` before anything is written."""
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
        # Refuses a newer schema, changing nothing; migrates an older one (the run goes on).
        Store(rundir.root, create=False).close()
        cfg = TrainConfig.from_dict(saved)
        # Where the run is now (it may have been moved or copied since it was started).
        cfg.run_dir = str(rundir.root)
    elif rundir.is_run():
        seeded = seeded_env(rundir.root)  # `rlhp import` put labels there for a new run
        if seeded is None:
            raise RlhpError(
                f"{rundir.root} already holds a run; pass --resume to continue it or choose "
                "another --run-dir"
            )
        if seeded != cfg.env_id:
            raise RlhpError(f"{rundir.root} holds imported labels of {seeded}, not {cfg.env_id}")
    preset = run_preset(cfg)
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
                make_reward_model(env.observation_space, env.action_space, cfg.fit)
            except TypeError as exc:
                raise RlhpError(str(exc)) from None
        if cfg.pretrain_steps:
            check_obs_size(obs_size(env.observation_space))  # no pixels
        if cfg.demos:
            demos = Demos.open(cfg.demos)
            if demos.env_id != cfg.env_id:
                raise RlhpError(f"--demos {cfg.demos}: demonstrations of {demos.env_id}, "
                                f"not {cfg.env_id}")  # fmt: skip
    finally:
        env.close()
    teacher = run_teacher(cfg)  # a user's teacher function that cannot be imported stops here
    return Plan(cfg=cfg, preset=preset, run_dir=rundir.root, resume=resume, teacher=teacher)
