"""A training run: the policy, the queries and the reward fitting (paper §2.2).

The loop, in one place (:meth:`Run.execute`): the random policy's first segments are labelled
and the reward model pre-trained on them; then the agent learns on r̂, handing its segments over
as it goes, while the coordinator asks for labels and refits r̂ between rollouts (``--sync``) or
in worker processes beside it (the default); at the end the rest of the label budget is asked
for, and the policy evaluated on the true reward. The run directory's layout is
:class:`rlhp.rundir.RunDir`; everything a run needs to continue lives there.
"""

from __future__ import annotations

import functools
import json
import os
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from rlhp import warmup
from rlhp.agents import algo_class, check_action_space, make_agent, resolve_device
from rlhp.callbacks import run_callbacks
from rlhp.checkpoints import Checkpoints, RunState
from rlhp.config import TrainConfig
from rlhp.consumers import PerStepReward, ReplayRelabel, RewardConsumer
from rlhp.coordination import AsyncCoordinator, Coordinator, SyncCoordinator
from rlhp.durable import DISK_ERRNOS, atomic_write_text, disk_error_message
from rlhp.errors import RlhpError, Terminated
from rlhp.evaluation import EvalLog, eval_seed, evaluate, random_policy
from rlhp.exploration import check_obs_size
from rlhp.presets import EnvPreset, get_preset
from rlhp.progress import Board, RunInfo
from rlhp.reward import RewardModel, make_reward_model
from rlhp.reward_wrapper import LearnedRewardVecEnv
from rlhp.rundir import RunDir, RunLock
from rlhp.schedule import LabelSchedule
from rlhp.status import StatusLine
from rlhp.store import Store
from rlhp.store.backup import scheduled_backup
from rlhp.store.transfer import seeded_env
from rlhp.summary import build_summary
from rlhp.teachers import Crowd, Teacher, make_teacher


@dataclass
class Plan:
    """Everything checked before the run directory is touched."""

    cfg: TrainConfig
    preset: EnvPreset
    run_dir: Path
    resume: bool
    teacher: Teacher | Crowd | None


def _plays_endlessly(preset: EnvPreset) -> bool:
    # The pixel presets' wrappers (rlhp.pixels) hide a game's end and penalise it for teachers.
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
            check_obs_size(warmup.obs_size(env.observation_space))  # no pixels
        if cfg.demos:
            from rlhp.demos import Demos

            demos = Demos.open(cfg.demos)
            if demos.env_id != cfg.env_id:
                raise RlhpError(f"--demos {cfg.demos}: demonstrations of {demos.env_id}, "
                                f"not {cfg.env_id}")  # fmt: skip
    finally:
        env.close()
    teacher = None
    if cfg.reward == "learned" and cfg.teacher != "human":
        teacher = make_teacher(cfg.teacher, np.random.default_rng([cfg.seed, 1]))
    return Plan(cfg=cfg, preset=preset, run_dir=rundir.root, resume=resume, teacher=teacher)


def _on_sigterm(signum: int, frame: object) -> None:
    # Once: a second SIGTERM must not cut short the checkpoint the first one asked for.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated()


def _catch_sigterm() -> Any:
    """Have SIGTERM raise :class:`Terminated` in the main thread; returns the old handler."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _on_sigterm)


class Run:
    """One training run; build it with :func:`train` or from a :class:`Plan`."""

    def __init__(self, plan: Plan, host: str = "127.0.0.1", port: int = 0) -> None:
        self.plan = plan
        self.cfg = cfg = plan.cfg
        self.preset = preset = plan.preset
        self.rundir = RunDir(plan.run_dir)
        self.learned = cfg.reward == "learned"
        torch.set_num_threads(int(os.environ.get("RLHP_TORCH_THREADS", "1")))
        torch.manual_seed(cfg.seed)
        self.device = resolve_device(cfg.device, preset)

        self.rundir.models.mkdir(parents=True, exist_ok=True)
        self.store = Store(self.rundir.root)
        if not plan.resume:
            cfg.save(self.rundir.config)
            Board(self.store).write_info(RunInfo(cfg.env_id, cfg.labels if self.learned else 0))
        self.state = RunState(next_eval=cfg.eval_every, next_checkpoint=cfg.checkpoint_every)
        self.status = StatusLine(cfg.steps, f"{cfg.env_id} {cfg.reward}", cfg.progress)
        self.curve = EvalLog(self.rundir)
        self.checkpoints = Checkpoints(self.rundir)

        base = DummyVecEnv([lambda: Monitor(preset.make_env()) for _ in range(preset.n_envs)])
        base.seed(cfg.seed)
        self.model: RewardModel | None = None
        self.coordinator: Coordinator | None = None
        if self.learned:
            self.model = make_reward_model(
                base.observation_space,
                base.action_space,
                cfg.fit,
                preset.reward_std,
                cfg.seed,
                self.device,
            )
            schedule = LabelSchedule.for_run(cfg, preset)
            parts = (cfg, preset, self.rundir, self.store, self.model, schedule, self.state)
            extra = (self.status, self._log_scalars)
            if cfg.sync:
                self.coordinator = SyncCoordinator(
                    *parts, *extra, teacher=plan.teacher, host=host, port=port
                )
            else:
                self.coordinator = AsyncCoordinator(*parts, *extra, host=host, port=port)
            self.coordinator.on_new_version = self._new_reward_version
        self.reward_env = LearnedRewardVecEnv(
            base,
            self.model.predict if self.model is not None else None,
            preset.segment_steps,
            self.coordinator.add_segments if self.coordinator is not None else None,
            show_game_ends=cfg.show_game_ends,
        )
        self.train_env: VecEnv = self.reward_env
        self.agent: BaseAlgorithm
        ckpt = self.checkpoints.latest() if plan.resume else None
        if ckpt is not None:
            self._restore(ckpt)
        else:
            if preset.normalize_for(cfg.algo):
                gamma = preset.algo_kwargs.get(cfg.algo, {}).get("gamma", 0.99)
                self.train_env = VecNormalize(self.reward_env, gamma=gamma)
            self.agent = make_agent(
                cfg.algo, self.train_env, preset, cfg.seed, self._tb(), self.device
            )
            if plan.resume:
                # Killed before its first checkpoint: the policy starts again, labels are kept.
                self.curve.reset()
            if cfg.demos and cfg.bc_epochs:
                self.bc_nll = warmup.clone_demonstrations(self)
        self.consumer: RewardConsumer = PerStepReward()
        if cfg.relabel_replay:
            # The critic is reset at the run's first reward version, not again after a resume.
            self.consumer = ReplayRelabel(cfg.reset_critic and not self.state.initial_done)

    # -- the loop -----------------------------------------------------------------------------

    def execute(self) -> dict[str, Any]:
        cfg, coordinator = self.cfg, self.coordinator
        self._wall_base, self._started = self.state.wall_seconds, time.time()
        self.status.open(self.state.env_steps)
        previous_handler = _catch_sigterm()
        try:
            if coordinator is not None:
                coordinator.start()
                if not self.state.initial_done:
                    if cfg.pretrain_steps and not self.state.pretrain_done:
                        warmup.pretrain(self)
                    warmup.initial_labels(self, coordinator)
            remaining = cfg.steps - self.state.env_steps
            if remaining >= self.preset.n_envs:
                self.agent.learn(
                    total_timesteps=remaining,
                    callback=run_callbacks(self),
                    reset_num_timesteps=self.agent.num_timesteps == 0,
                    tb_log_name="rlhp",
                )
            if self.state.policy_seconds is None:  # (a resumed run may have finished before)
                self.state.policy_seconds = self._wall() - self.state.eval_seconds
            # The final evaluation runs while the workers ask and fit the last labels.
            returns = self.evaluate(cfg.final_eval_episodes)
            if coordinator is not None:
                coordinator.finish(self.reward_env.env_steps)
            return self._finish(returns)
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (rlhp.errors.Terminated)
            self.checkpoint()
            raise
        finally:
            if coordinator is not None:
                coordinator.stop()
            self.status.close()
            self.store.close()
            if previous_handler is not None:
                signal.signal(signal.SIGTERM, previous_handler)

    def _new_reward_version(self) -> None:
        assert self.model is not None
        self.consumer.on_new_version(self.model, self.agent)

    def at_last_step(self) -> bool:
        """Whether one more vectorised step would overshoot the step budget."""
        return self.reward_env.env_steps + self.preset.n_envs > self.cfg.steps

    # -- evaluation and records ---------------------------------------------------------------

    def _act(self, obs: Any) -> np.ndarray:
        if isinstance(self.train_env, VecNormalize):
            obs = self.train_env.normalize_obs(obs)
        return self.agent.predict(obs, deterministic=self.cfg.eval_deterministic)[0]

    def evaluate(self, episodes: int) -> np.ndarray:
        """True returns of the policy (deterministic unless ``eval_deterministic`` is off) on
        fresh seeds; a row of the curve."""
        seed = eval_seed(self.cfg.seed, self.state.evals)
        started = time.time()
        returns = evaluate(self.preset, self._act, episodes, seed)
        self.state.eval_seconds += time.time() - started
        self.state.evals += 1
        labels = self.store.count_labels() if self.learned else 0
        self.curve.append(
            {
                "env_steps": self.reward_env.env_steps,
                "labels_used": labels,
                "true_return_mean": float(returns.mean()),
                "true_return_std": float(returns.std()),
                "wall_seconds": round(self._wall(), 2),
            }
        )
        self._log_scalars({"eval/true_return": float(returns.mean())})
        self.status.update(
            labels=labels if self.learned else None, true_return=round(float(returns.mean()), 1)
        )
        return returns

    def _log_scalars(self, values: dict[str, float]) -> None:
        logger = getattr(getattr(self, "agent", None), "_logger", None)
        if logger is None:
            return
        for key, value in values.items():
            logger.record(key, value)

    def _tb(self) -> str | None:
        return str(self.rundir.tensorboard) if self.cfg.tensorboard else None

    def _wall(self) -> float:
        return self._wall_base + (time.time() - self._started)

    def _finish(self, returns: np.ndarray) -> dict[str, Any]:
        cfg = self.cfg
        started = time.time()
        random_returns = evaluate(
            self.preset,
            random_policy(self.preset, cfg.seed),
            cfg.final_eval_episodes,
            eval_seed(cfg.seed, 0),
        )
        self.state.eval_seconds += time.time() - started
        self.state.env_steps = self.reward_env.env_steps
        fitter = self.coordinator.fitter if self.coordinator is not None else None
        relabels = getattr(self.consumer, "seconds", None)
        summary = build_summary(
            cfg, self.state, returns, random_returns, self._wall(), self.store, fitter, relabels
        )
        self.checkpoint()
        atomic_write_text(self.rundir.summary, json.dumps(summary, indent=2))
        return summary

    # -- checkpoints --------------------------------------------------------------------------

    def checkpoint(self) -> None:
        self.state.env_steps = self.reward_env.env_steps
        self.state.wall_seconds = self._wall() if hasattr(self, "_started") else 0.0
        self.state.torch_rng = torch.get_rng_state().tolist()
        rng = self.coordinator.query_rng() if self.coordinator is not None else None
        self.state.query_rng = dict(rng.bit_generator.state) if rng is not None else None
        self.checkpoints.save(self.state, self.agent, self.train_env, self.model)
        if self.learned:  # the labels, copied whole beside the live store (the newest two)
            scheduled_backup(self.rundir.root, self.state.env_steps)

    def _restore(self, ckpt: Path) -> None:
        saved = self.checkpoints.state(ckpt)
        if saved.torch_rng is not None:
            torch.set_rng_state(torch.tensor(saved.torch_rng, dtype=torch.uint8))
        rng = self.coordinator.query_rng() if self.coordinator is not None else None
        if rng is not None and saved.query_rng is not None:
            rng.bit_generator.state = saved.query_rng
        for name, value in vars(saved).items():  # the coordinator holds self.state: keep it
            setattr(self.state, name, value)
        self.reward_env.env_steps = saved.env_steps
        normalizer = ckpt / Checkpoints.NORMALIZER
        if normalizer.exists():
            self.train_env = VecNormalize.load(str(normalizer), self.reward_env)
        if self.model is not None and (ckpt / Checkpoints.REWARD).exists():
            self.model.load(ckpt / Checkpoints.REWARD)
        self.agent = algo_class(self.cfg.algo).load(
            ckpt / Checkpoints.POLICY,
            env=self.train_env,
            device=self.device,
            tensorboard_log=self._tb(),
        )
        replay = ckpt / Checkpoints.REPLAY
        if replay.exists() and isinstance(self.agent, OffPolicyAlgorithm):
            self.agent.load_replay_buffer(replay)
        kept = self.curve.drop_after(saved.env_steps)
        if kept is not None:
            self.state.evals = kept


def train(
    cfg: TrainConfig, resume: bool = False, host: str = "127.0.0.1", port: int = 0
) -> dict[str, Any]:
    """Train an agent as ``cfg`` says; returns the summary also written to ``summary.json``.

    Example:
        >>> from rlhp.config import TrainConfig
        >>> summary = train(TrainConfig(env_id="Pendulum-v1", steps=20_000, labels=100,
        ...                             run_dir="runs/pendulum"))  # doctest: +SKIP
    """
    rundir = RunDir(cfg.run_dir)
    lock = RunLock(rundir)
    if resume and rundir.is_run():
        lock.acquire()  # before plan_run opens (and may migrate) the store
    try:
        plan = plan_run(cfg, resume)
        if not lock.held:
            lock.acquire()
            if not resume and rundir.is_run() and seeded_env(rundir.root) is None:
                # another new run got here first
                raise RlhpError(f"{rundir.root} already holds a run; choose another --run-dir")
        lock.announce()
        done = rundir.summary
        if resume and done.exists():
            return json.loads(done.read_text())
        try:
            return Run(plan, host, port).execute()
        except OSError as exc:
            if exc.errno in DISK_ERRNOS:
                raise RlhpError(disk_error_message(exc, plan.run_dir)) from exc
            raise
    finally:
        lock.release()
