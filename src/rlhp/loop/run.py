"""A training run: the policy, the queries and the reward fitting (paper §2.2).

:class:`Run` is the composition root: its constructor builds every part of a run from its
:class:`~rlhp.loop.plan.Plan` (the envs and the reward wrapper, the reward model, the
coordinator that asks and fits, the agent, the reward consumer), and :meth:`Run.execute` is the
loop, in one place: the first labels and the reward pre-training, ``agent.learn`` on r̂ with the
callbacks that hand segments over and take new reward versions in, then the final evaluation
and the summary. The coordinator asks for labels and refits r̂ between rollouts (``--sync``)
or in worker processes beside the policy (the default). The run directory's layout is
:class:`rlhp.store.rundir.RunDir`; everything a run needs to continue lives there.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from rlhp.agents.exploration import StateEntropyReward
from rlhp.agents.factory import make_agent, resolve_device
from rlhp.config import TrainConfig
from rlhp.core.durable import DISK_ERRNOS, atomic_write_text, disk_error_message
from rlhp.core.errors import RlhpError, Terminated
from rlhp.core.layout import LAYOUT_KEY, ObsLayout
from rlhp.core.options import environment
from rlhp.core.rng import eval_seed, fresh_seed
from rlhp.envs.observations import normalised_keys, pictures_first
from rlhp.envs.presets import get_preset
from rlhp.envs.reward_wrapper import LearnedRewardVecEnv
from rlhp.feedback.demos import Demos, behaviour_cloning
from rlhp.loop import warmup
from rlhp.loop.callbacks import (
    Checkpoint,
    Coordinate,
    Evaluate,
    RecordVideo,
    RolloutReward,
    StepBudget,
    TrackSteps,
)
from rlhp.loop.checkpoints import Checkpoints, RunState
from rlhp.loop.consumers import PerStepReward, ReplayRelabel, RewardConsumer
from rlhp.loop.coordination import AsyncCoordinator, Coordinator, RunParts, SyncCoordinator
from rlhp.loop.evaluation import EvalLog, evaluate, evaluate_reward, random_policy
from rlhp.loop.parts import label_schedule
from rlhp.loop.plan import Plan, plan_run
from rlhp.loop.progress_bar import ProgressBar
from rlhp.loop.summary import build_summary
from rlhp.loop.videos import training_clip
from rlhp.reward import RewardModel, make_reward_model
from rlhp.store import Store
from rlhp.store.backup import scheduled_backup
from rlhp.store.notices import Notices, RunInfo
from rlhp.store.rundir import RunDir, RunLock
from rlhp.store.transfer import seeded_env
from rlhp.web.clips import CLIP_PROCESSES, check_processes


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
    """One training run; build it with :func:`train` or from a :class:`~rlhp.loop.plan.Plan`."""

    def __init__(
        self,
        plan: Plan,
        host: str = "127.0.0.1",
        port: int = 0,
        clip_processes: int = CLIP_PROCESSES,
    ) -> None:
        self.plan = plan
        self.cfg = cfg = plan.cfg
        self.preset = preset = plan.preset
        self.rundir = RunDir(plan.run_dir)
        self.learned = cfg.reward == "learned"
        # r̂'s correlation at each evaluation is over pieces of the task's own clip length, the
        # same for every variant of a grid (--segment-steps 1 included).
        self.piece_steps = (
            preset.segment_steps
            if cfg.segment_steps is None
            else get_preset(cfg.env_id).segment_steps
        )
        torch.set_num_threads(int(environment("RLHP_TORCH_THREADS")))
        self.device = resolve_device(cfg.device, preset)

        self.rundir.models.mkdir(parents=True, exist_ok=True)
        self.store = Store(self.rundir.root)
        if not plan.resume:
            cfg.save(self.rundir.config)
            Notices(self.store).write_info(RunInfo(cfg.env_id, cfg.labels if self.learned else 0))
        self.state = RunState(next_eval=cfg.eval_every, next_checkpoint=cfg.checkpoint_every)
        self.bar = ProgressBar(cfg.steps, f"{cfg.env_id} {cfg.reward}", cfg.progress)
        self.curve = EvalLog(self.rundir)
        self.checkpoints = Checkpoints(self.rundir)

        base = DummyVecEnv([lambda: Monitor(preset.make_env()) for _ in range(preset.n_envs)])
        base.seed(cfg.seed)
        layout = ObsLayout.of(base.observation_space)
        if layout is not None and self.store.get_meta(LAYOUT_KEY) is None:
            self.store.set_meta(LAYOUT_KEY, layout.to_json())  # how the segments' rows read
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
            parts = RunParts(
                cfg, preset, self.rundir, self.store, self.model, label_schedule(cfg, preset),
                self.state, self.bar, self._log_scalars, host, port, clip_processes,
            )  # fmt: skip
            if cfg.sync:
                self.coordinator = SyncCoordinator(parts, teacher=plan.teacher)
            else:
                self.coordinator = AsyncCoordinator(parts)
            self.coordinator.on_new_version = self._new_reward_version
        self.reward_env = LearnedRewardVecEnv(
            base,
            self.model.predict if self.model is not None else None,
            preset.segment_steps,
            self.coordinator.add_segments if self.coordinator is not None else None,
            show_game_ends=cfg.show_game_ends,
        )
        self.train_env: VecEnv = pictures_first(self.reward_env)
        self.agent: BaseAlgorithm
        ckpt = self.checkpoints.latest() if plan.resume else None
        if ckpt is not None:
            self._restore(ckpt)
        else:
            if preset.normalize_for(cfg.algo):
                gamma = preset.algo_kwargs.get(cfg.algo, {}).get("gamma", 0.99)
                keys = normalised_keys(self.reward_env.observation_space)
                self.train_env = VecNormalize(
                    self.train_env, gamma=gamma, norm_obs=keys != [], norm_obs_keys=keys or None
                )
            self.agent = make_agent(
                cfg.algo, self.train_env, preset, cfg.seed, self._tb(), self.device
            )
            if plan.resume:
                # Killed before its first checkpoint: the policy starts again, labels are kept.
                self.curve.reset()
            if cfg.demos and cfg.bc_epochs:
                self.bc_nll = self._clone_demonstrations()
        self.consumer: RewardConsumer = PerStepReward()
        if cfg.relabel_replay:
            # The critic is reset at the run's first reward version, not again after a resume.
            self.consumer = ReplayRelabel(cfg.reset_critic and not self.state.initial_done)

    # -- the loop -----------------------------------------------------------------------------

    def execute(self) -> dict[str, Any]:
        """The run from where it stands to its summary."""
        cfg, state, coordinator = self.cfg, self.state, self.coordinator
        self._wall_base, self._started = state.wall_seconds, time.time()
        self.bar.open(state.env_steps)
        previous_handler = _catch_sigterm()
        try:
            if coordinator is not None:
                coordinator.start()
                if not state.initial_done:
                    if cfg.pretrain_steps and not state.pretrain_done:
                        self._pretrain()
                    self._first_labels(coordinator)
            self._learn(cfg.steps)
            if state.policy_seconds is None:  # (a resumed run may have finished before)
                state.policy_seconds = self._wall() - state.eval_seconds
            # The final evaluation runs while the workers ask and fit the last labels.
            returns = self.evaluate(cfg.final_eval_episodes)
            if coordinator is not None:
                coordinator.finish(self.reward_env.env_steps)
            return self._finish(returns)
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (rlhp.core.errors.Terminated)
            self.checkpoint()
            raise
        finally:
            if coordinator is not None:
                coordinator.stop()
            self.bar.close()
            self.store.close()
            if previous_handler is not None:
                signal.signal(signal.SIGTERM, previous_handler)

    def _learn(self, until: int) -> None:
        """The agent learns on the reward wrapper's reward up to env step ``until``."""
        remaining = until - self.reward_env.env_steps
        if remaining >= self.preset.n_envs:
            self.agent.learn(
                total_timesteps=remaining,
                callback=self.callbacks(),
                reset_num_timesteps=self.agent.num_timesteps == 0,
                tb_log_name="rlhp",
            )

    def callbacks(self) -> CallbackList:
        """In this order: steps, r̂ per rollout, asking and fitting, evaluation, video,
        checkpoint, budget."""
        state, env = self.state, self.reward_env
        every = [
            TrackSteps(state, env, self.bar),
            RolloutReward(
                env,
                self.model.predict if self.model is not None else None,
                scaled=isinstance(self.train_env, VecNormalize),
            ),
        ]
        if self.coordinator is not None:
            every.append(Coordinate(state, env, self.coordinator))
        every += [
            Evaluate(
                state,
                self.cfg.eval_every,
                lambda: self.evaluate(self.cfg.eval_episodes),
                self.at_last_step,
            ),
            RecordVideo(state, self.cfg.video_every, self._clip),
            Checkpoint(state, self.cfg.checkpoint_every, self.checkpoint),
            StepBudget(self.at_last_step),
        ]
        return CallbackList(every)

    def _first_labels(self, coordinator: Coordinator) -> None:
        """Paper A.1: the first labels come from the random initial policy (after
        ``_pretrain``: from the pre-trained policy's segments), then the reward model's
        pre-training."""
        steps = self._initial_steps()
        env = self.reward_env
        if env.env_steps + env.num_envs <= steps:
            self.bar.waiting(f"the random policy's first {steps} steps, for the first labels")
            warmup.play(env, random_policy(self.preset, self.cfg.seed), steps)
        self.state.env_steps = env.env_steps
        self.bar.steps(self.state.env_steps)
        coordinator.initial(self.state.env_steps)
        self.state.initial_done = True
        self.state.next_round = env.env_steps + coordinator.round_every

    def _initial_steps(self) -> int:
        """Env steps whose segments the first labels are drawn from."""
        assert self.coordinator is not None
        return warmup.initial_steps(
            self.coordinator.schedule.initial,
            self.preset.segment_steps,
            self.preset.n_envs,
            self.cfg.steps,
        )

    def _pretrain(self) -> None:
        """PEBBLE: learn on a state-entropy reward first, handing the segments over as usual, so
        that the first labels compare a policy's varied behaviour instead of random actions' (for
        at least as many steps as the random policy would have taken). A resumed run continues
        the phase where its checkpoint left it (with a fresh memory of states)."""
        assert self.model is not None
        env = self.reward_env
        env.set_reward_fn(StateEntropyReward(warmup.obs_size(env.observation_space)))
        self.bar.waiting("pre-training on a state-entropy reward")
        try:
            self._learn(max(self.cfg.pretrain_steps, self._initial_steps()))
        finally:
            env.set_reward_fn(self.model.predict)
            warmup.forget_return_scale(self.train_env)
        self.state.env_steps = env.env_steps
        self.state.pretrain_done = True

    def _clone_demonstrations(self) -> float:
        """Ibarz et al. 2018: the policy starts as a behaviour clone of ``--demos``; returns the
        last pass's negative log-likelihood of the demonstrated actions."""
        cfg = self.cfg
        normalizer = self.train_env if isinstance(self.train_env, VecNormalize) else None
        demos = Demos.open(cfg.demos or "")
        return behaviour_cloning(
            self.agent,
            demos,
            normalizer,
            cfg.bc_epochs,
            cfg.seed,
            lambda done, passes: self.bar.waiting(f"behaviour cloning: pass {done + 1}/{passes}"),
        )

    def _new_reward_version(self) -> None:
        assert self.model is not None
        self.consumer.on_new_version(self.model, self.agent)

    def at_last_step(self) -> bool:
        """Whether one more vectorised step would overshoot the step budget."""
        return self.reward_env.env_steps + self.preset.n_envs > self.cfg.steps

    # -- evaluation and records ---------------------------------------------------------------

    def act(self, obs: Any) -> np.ndarray:
        """The policy's actions for a batch of raw observations, as evaluations take them."""
        if isinstance(self.train_env, VecNormalize):
            obs = self.train_env.normalize_obs(obs)
        return self.agent.predict(obs, deterministic=self.cfg.eval_deterministic)[0]

    def evaluate(self, episodes: int) -> np.ndarray:
        """True returns of the policy (deterministic unless ``eval_deterministic`` is off) on
        fresh seeds; a row of the curve."""
        seed = eval_seed(self.cfg.seed, self.state.evals)
        self.bar.waiting(f"evaluating on the true reward: {episodes} episodes")
        started = time.time()
        correlation = None
        if self.model is not None and self.learned:
            returns, r = evaluate_reward(
                self.preset, self.act, episodes, seed, self.model.predict, self.piece_steps
            )
            correlation = None if np.isnan(r) else round(r, 4)
        else:
            returns = evaluate(self.preset, self.act, episodes, seed)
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
                # r̂ against the true reward on the states this policy visits.
                "reward_true_correlation": correlation,
            }
        )
        scalars = {"eval/true_return": float(returns.mean())}
        if correlation is not None:
            scalars["eval/reward_true_correlation"] = correlation
        self._log_scalars(scalars)
        self.bar.update(
            labels=labels if self.learned else None, true_return=round(float(returns.mean()), 1)
        )
        return returns

    def _clip(self, steps: int, logger: Any) -> None:
        """The ``--video-every`` clip at env step ``steps``, on episodes the run never saw."""
        path = self.rundir.videos / f"step-{steps:010d}.mp4"
        reward_fn = self.model.predict if self.model is not None else None
        training_clip(
            self.preset, self.act, reward_fn, path, fresh_seed(self.cfg.seed), logger, steps
        )

    def _log_scalars(self, values: dict[str, float]) -> None:
        # The agent's logger exists once it has started to learn (SB3 sets it up in learn()).
        logger = getattr(getattr(self, "agent", None), "logger", None)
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
        cfg, trust = self.cfg, self.plan.trust
        normalizer = Checkpoints.normalizer(ckpt, self.train_env, trust)
        if normalizer is not None:
            self.train_env = normalizer
        self.agent = Checkpoints.agent(
            ckpt,
            cfg.algo,
            lambda: make_agent(
                cfg.algo, self.train_env, self.preset, cfg.seed, self._tb(), self.device
            ),
            trust,
            env=self.train_env,
            device=self.device,
            tensorboard_log=self._tb(),
        )
        if self.model is not None and (ckpt / Checkpoints.REWARD).exists():
            self.model.load(ckpt / Checkpoints.REWARD)
        # After the agent is built: building it seeds torch's generator from the config.
        if saved.torch_rng is not None:
            torch.set_rng_state(torch.tensor(saved.torch_rng, dtype=torch.uint8))
        rng = self.coordinator.query_rng() if self.coordinator is not None else None
        if rng is not None and saved.query_rng is not None:
            rng.bit_generator.state = saved.query_rng
        for name, value in vars(saved).items():  # the coordinator holds self.state: keep it
            setattr(self.state, name, value)
        self.reward_env.env_steps = saved.env_steps
        kept = self.curve.drop_after(saved.env_steps)
        if kept is not None:
            self.state.evals = kept


def train(
    cfg: TrainConfig,
    resume: bool = False,
    host: str = "127.0.0.1",
    port: int = 0,
    trust: bool = False,
    clip_processes: int = CLIP_PROCESSES,
) -> dict[str, Any]:
    """Train an agent as ``cfg`` says; returns the summary also written to ``summary.json``.

    ``trust``: a resume may load checkpoints that an earlier rlhp wrote as pickle files (loading
    those runs their writer's code). ``host``, ``port`` and ``clip_processes``: the labelling
    page of a human teacher (:class:`~rlhp.web.server.LabelServer`).

    Example:
        >>> from rlhp.config import TrainConfig
        >>> summary = train(TrainConfig(env_id="Pendulum-v1", steps=20_000, labels=100,
        ...                             run_dir="runs/pendulum"))  # doctest: +SKIP
    """
    check_processes(clip_processes)  # before anything is written
    rundir = RunDir(cfg.run_dir)
    lock = RunLock(rundir)
    if resume and rundir.is_run():
        lock.acquire()  # before plan_run opens (and may migrate) the store
    try:
        plan = plan_run(cfg, resume, trust)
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
            return Run(plan, host, port, clip_processes).execute()
        except OSError as exc:
            if exc.errno in DISK_ERRNOS:
                raise RlhpError(disk_error_message(exc, plan.run_dir)) from exc
            raise
    finally:
        lock.release()
