"""A training run: the policy, the queries and the reward fitting (paper §2.2).

The three activities meet only through the store. By default they run side by side as separate
processes (the policy here, the labeller and the fitter in :mod:`rlhp.workers`); with
``sync=True`` they take turns in this process, which makes a run deterministic for a seed.
Everything a run needs to continue lives in its run directory:

``rlhp.sqlite`` (segments, queries, labels, model versions), ``config.json``, ``models/``
(reward-model versions), ``checkpoints/`` (policy, normaliser, reward model, schedule and RNG
state), ``evaluations.csv`` and ``progress.jsonl`` (curves), ``tb/`` (TensorBoard) and, once the
run has finished, ``summary.json``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import secrets
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from tqdm import tqdm

from rlhp.agents import algo_class, check_action_space, make_agent
from rlhp.config import TrainConfig
from rlhp.errors import RlhpError
from rlhp.evaluation import evaluate, random_policy
from rlhp.fitting import RewardFitter, reward_true_correlation
from rlhp.presets import EnvPreset, get_preset
from rlhp.queries import QueryMaker, answer_pending
from rlhp.reward_model import FeatureEncoder, RewardModel
from rlhp.reward_wrapper import LearnedRewardVecEnv
from rlhp.schedule import LabelSchedule
from rlhp.segments import Segment
from rlhp.selection import make_selector
from rlhp.store import DB_NAME, Store
from rlhp.teachers import Teacher, make_teacher
from rlhp.workers import SERVER_PORT_KEY, ModelFollower, Workers

# In the asynchronous mode the policy hands over its segments, reports its step count, picks up
# new reward versions and checks on the workers every this many env steps.
SYNC_EVERY = 500
# After the last step, how long to wait for a synthetic teacher's last labels and their fit.
FINAL_WAIT_SECONDS = 120.0
# How long the labelling server worker may take to start listening.
SERVER_START_SECONDS = 60.0

EVAL_FIELDS = ["env_steps", "labels_used", "true_return_mean", "true_return_std", "wall_seconds"]


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


@dataclass
class Plan:
    """Everything checked before the run directory is touched."""

    cfg: TrainConfig
    preset: EnvPreset
    run_dir: Path
    resume: bool
    teacher: Teacher | None


def plan_run(cfg: TrainConfig, resume: bool = False) -> Plan:
    """Validate a run; raises :class:`RlhpError` before anything is written."""
    cfg.validate()
    cfg.apply_ablation()  # idempotent: a resumed run's saved config already has it applied
    run_dir = Path(cfg.run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise RlhpError(f"--run-dir {run_dir} exists and is not a directory")
    has_store = (run_dir / DB_NAME).exists()
    if resume:
        if not has_store:
            raise RlhpError(f"cannot resume: {run_dir} is not an rlhp run directory")
        Store(run_dir, create=False).close()  # refuses a newer schema, changing nothing
        saved = json.loads((run_dir / "config.json").read_text())
        if saved["env_id"] != cfg.env_id:
            raise RlhpError(
                f"cannot resume: {run_dir} is a run on {saved['env_id']}, not {cfg.env_id}"
            )
        cfg = TrainConfig.from_dict(saved)
    elif has_store:
        raise RlhpError(
            f"{run_dir} already holds a run; pass --resume to continue it or choose another --run-dir"
        )
    preset = get_preset(cfg.env_id)
    overrides: dict[str, Any] = {}
    n_envs = cfg.n_envs if cfg.n_envs is not None else preset.algo_n_envs.get(cfg.algo)
    if n_envs is not None:
        overrides["n_envs"] = n_envs
    if cfg.segment_steps is not None:
        overrides["segment_steps"] = cfg.segment_steps
    if cfg.label_rate_c is not None:
        overrides["label_rate_c"] = cfg.label_rate_c
    preset = preset.with_overrides(**overrides) if overrides else preset
    if preset.segment_steps > preset.horizon:
        raise RlhpError(
            f"segments of {preset.segment_steps} steps do not fit in {cfg.env_id}'s "
            f"{preset.horizon}-step episodes"
        )
    env = preset.make_env()
    try:
        check_action_space(cfg.algo, env.action_space, cfg.env_id)
        if cfg.reward == "learned":
            try:
                FeatureEncoder(env.observation_space, env.action_space)
            except TypeError as exc:
                raise RlhpError(str(exc)) from None
    finally:
        env.close()
    teacher = None
    if cfg.reward == "learned" and cfg.teacher != "human":
        teacher = make_teacher(cfg.teacher, np.random.default_rng([cfg.seed, 1]))
    return Plan(cfg=cfg, preset=preset, run_dir=run_dir, resume=resume, teacher=teacher)


class _Hook(BaseCallback):
    """Hands every agent step to the run (labels, fitting, evaluation, budget)."""

    def __init__(self, run: Run) -> None:
        super().__init__()
        self.run = run

    def _on_rollout_start(self) -> None:
        self.run.before_rollout()

    def _on_step(self) -> bool:
        return self.run.after_step()


class Run:
    """One training run; build it with :func:`train` or from a :class:`Plan`."""

    def __init__(self, plan: Plan, host: str = "127.0.0.1", port: int = 0) -> None:
        self.plan = plan
        self.cfg = cfg = plan.cfg
        self.preset = plan.preset
        self.run_dir = plan.run_dir
        self.learned = cfg.reward == "learned"
        self.async_mode = self.learned and not cfg.sync
        self.workers: Workers | None = None
        self.host, self.port = host, port
        torch.set_num_threads(int(os.environ.get("RLHP_TORCH_THREADS", "1")))
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng([cfg.seed, 0])

        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "models").mkdir(exist_ok=True)
        self.store = Store(self.run_dir)
        if not plan.resume:
            cfg.save(self.run_dir / "config.json")
            self.store.set_meta("env_id", cfg.env_id)
            self.store.set_meta("labels_budget", cfg.labels if self.learned else 0)
            self.store.set_meta("instructions", self.preset.instructions)
        self.state: dict[str, Any] = {
            "env_steps": 0,
            "initial_done": False,
            "next_round": 0,
            "next_eval": cfg.eval_every,
            "next_checkpoint": cfg.checkpoint_every,
            "wall_seconds": 0.0,
            "eval_seconds": 0.0,
            "evals": 0,
        }
        self._segments: list[Segment] = []
        self.last_eval: float | None = None
        self.server = None

        n = self.preset.n_envs
        base = DummyVecEnv([lambda: Monitor(self.preset.make_env()) for _ in range(n)])
        base.seed(cfg.seed)
        self.schedule = LabelSchedule(
            cfg.labels, cfg.steps, cfg.initial_label_fraction, self.preset.label_rate_c
        )
        self.model: RewardModel | None = None
        if self.learned:
            self.model = RewardModel(
                base.observation_space, base.action_space, cfg.fit, self.preset.reward_std, cfg.seed
            )
            self.fitter = RewardFitter(
                self.store, self.model, self.run_dir / "models", cfg.fit.val_fraction
            )
            self.follower = ModelFollower(self.store, self.model, self.run_dir / "models")
            self.queries = QueryMaker(
                self.store,
                make_selector(cfg.selection),
                cfg.candidate_factor,
                cfg.pool_size,
                np.random.default_rng([cfg.seed, 2]),
            )
        self.reward_env = LearnedRewardVecEnv(
            base,
            self.model.predict if self.learned else None,
            self.preset.segment_steps,
            self._segments.extend if self.learned else None,
        )
        self.train_env: Any = self.reward_env
        self.agent: BaseAlgorithm
        if plan.resume and self._load_checkpoint():
            pass
        else:
            if self.preset.normalize:
                gamma = self.preset.algo_kwargs.get(cfg.algo, {}).get("gamma", 0.99)
                self.train_env = VecNormalize(self.reward_env, gamma=gamma)
            tb = str(self.run_dir / "tb") if cfg.tensorboard else None
            self.agent = make_agent(cfg.algo, self.train_env, self.preset, cfg.seed, tb)
            if plan.resume:
                # Killed before its first checkpoint: the policy starts again, labels are kept.
                self._reset_curves()
        self.round_every = cfg.round_every or int(min(10_000, max(1_000, cfg.steps // 100)))

    # -- the loop -----------------------------------------------------------------------------

    def execute(self) -> dict[str, Any]:
        cfg = self.cfg
        started = time.time()
        self._wall_base = self.state["wall_seconds"]
        self._started = started
        self.pbar = tqdm(
            total=cfg.steps,
            initial=self.state["env_steps"],
            unit="step",
            disable=not cfg.progress,
            desc=f"{cfg.env_id} {cfg.reward}",
            dynamic_ncols=True,
            mininterval=1.0,
        )
        self._start_server()
        try:
            if self.async_mode:
                self._start_workers()
            if self.learned and not self.state["initial_done"]:
                self._initial_labels()
            remaining = cfg.steps - self.state["env_steps"]
            if remaining >= self.preset.n_envs:
                self.agent.learn(
                    total_timesteps=remaining,
                    callback=_Hook(self),
                    reset_num_timesteps=self.agent.num_timesteps == 0,
                    tb_log_name="rlhp",
                )
            self._policy_done()
            # The final evaluation runs while the workers ask and fit the last labels.
            returns = self._evaluate(cfg.final_eval_episodes)
            if self.async_mode:
                self._final_handover()
            elif self.learned:
                self._round(final=True)
            return self._finish(returns)
        except KeyboardInterrupt:
            self._checkpoint()
            raise
        finally:
            if self.workers is not None:
                self.workers.stop()
            self.pbar.close()
            self._stop_server()
            self.store.close()

    def _start_workers(self) -> None:
        names, kwargs = ["labeller", "fitter"], {}
        human = self.cfg.teacher == "human"
        if human:
            # The page renders clips on CPU: it runs beside the policy, not in its process.
            names.append("server")
            token = secrets.token_urlsafe(24)
            kwargs["server"] = {"host": self.host, "port": self.port, "token": token}
            self.store.set_meta(SERVER_PORT_KEY, None)
        self.workers = Workers(self.run_dir, self.cfg, self.preset, names, kwargs)
        self.workers.start()
        if human:
            from rlhp.web.server import page_url

            deadline = time.time() + SERVER_START_SECONDS
            while (port := self.store.get_meta(SERVER_PORT_KEY)) is None:
                self.workers.check()  # a server that cannot listen stops the run with why
                if time.time() > deadline:
                    raise RlhpError(
                        f"the labelling server did not start in {SERVER_START_SECONDS:.0f} s"
                    )
                time.sleep(0.1)
            # A restarted server comes back at the address people were given.
            self.workers.kwargs["server"]["port"] = int(port)
            tqdm.write(f"labelling page: {page_url(self.host, int(port), token)}")

    def before_rollout(self) -> None:
        """r̂ changes only here, between rollouts: PPO, A2C and TRPO compute a rollout's
        advantages from its rewards, which must all come from one reward model. (SAC starts a
        "rollout" every step, so it takes each new version at once.)"""
        if not self.learned or not self.state["initial_done"]:
            return
        if self.async_mode:
            self.follower.refresh()
        elif self.reward_env.env_steps >= self.state["next_round"]:
            self._round()

    def after_step(self) -> bool:
        steps = self.reward_env.env_steps
        self.state["env_steps"] = steps
        self.pbar.n = steps
        if self.async_mode and steps % SYNC_EVERY < self.preset.n_envs:
            self._handover()
        final_step = steps + self.preset.n_envs > self.cfg.steps
        if steps >= self.state["next_eval"] and not final_step:  # the final one comes after
            self._evaluate(self.cfg.eval_episodes)
            self.state["next_eval"] += self.cfg.eval_every
        if steps >= self.state["next_checkpoint"]:
            self._checkpoint()
            self.state["next_checkpoint"] += self.cfg.checkpoint_every
        # Stop before a step that would overshoot the budget.
        return not final_step

    def _initial_labels(self) -> None:
        """Paper A.1: the first labels come from the random initial policy, then pre-training."""
        n0 = self.schedule.initial
        seg = self.preset.segment_steps
        n = self.preset.n_envs
        steps = min(max(2 * n0 * seg, 4 * seg * n), self.cfg.steps // 10)
        # Enough segments that n0 distinct pairs exist: S (S − 1) / 2 ≥ n0.
        segments = math.ceil((1 + math.sqrt(1 + 8 * n0)) / 2) + 1
        steps = max(steps, min(math.ceil(segments / n) * seg * n, self.cfg.steps // 2))
        steps = max(n, steps - steps % n)
        act = random_policy(self.preset, self.cfg.seed)
        obs = self.reward_env.reset()
        while self.reward_env.env_steps + n <= steps:
            obs, _, _, _ = self.reward_env.step(act(obs))
        self.state["env_steps"] = self.reward_env.env_steps
        self.pbar.n = self.reward_env.env_steps
        if self.async_mode:
            self._handover()
            self.store.set_meta("pool_ready", True)
            # RL starts once the reward model is pre-trained on the first labels. The policy has
            # nothing else to do meanwhile, so this process does the pre-training itself.
            # (A resumed run may have its first version already.)
            self.follower.refresh()
            self._wait_for_labels(self.schedule.initial, poll=0.2, done=self.follower.refresh)
            if self.follower.version == 0:
                info = self.fitter.fit_and_publish(self.cfg.fit.pretrain_epochs)
                self.follower.version = info["version"] if info else 0
        else:
            self._round(epochs=self.cfg.fit.pretrain_epochs)
        self.state["initial_done"] = True
        self.state["next_round"] = self.reward_env.env_steps + self.round_every

    def _round(self, epochs: int | None = None, final: bool = False) -> None:
        """Ask for the labels the schedule wants by now, then refit the reward model."""
        steps = self.reward_env.env_steps
        self._flush_segments()
        due = self.cfg.labels if final else self.schedule.due(steps)
        asked = self.store.count_queries()
        self.queries.make_queries(due - asked, self.model, steps)
        if self.plan.teacher is not None:
            answer_pending(self.store, self.plan.teacher)
        else:
            self._wait_for_people(due)
        if self.fitter.n_labels < self.store.count_labels():
            if epochs is None:  # a routine refit; the pre-training before RL runs in full
                info = self.fitter.fit_and_publish(
                    self.cfg.fit.epochs_per_fit, self.cfg.fit.max_steps_per_fit
                )
            else:
                info = self.fitter.fit_and_publish(epochs)
            if info is not None:
                self._log_scalars({f"reward/{k}": v for k, v in info.items()})
        self.store.prune_segments(keep_recent=self.cfg.pool_size)
        self.store.set_meta("env_steps", steps)
        self.store.set_meta("labels_due", due)
        self.state["next_round"] = steps + self.round_every
        self.pbar.set_postfix(
            labels=self.store.count_labels(), true_return=self.last_eval, refresh=False
        )

    def _flush_segments(self) -> None:
        if self._segments:
            self.store.add_segments(self._segments)
            self._segments.clear()

    def _handover(self) -> None:
        """Asynchronous mode: publish segments and progress (new reward versions are taken in
        :meth:`before_rollout`)."""
        self._flush_segments()
        steps = self.reward_env.env_steps
        self.store.set_meta("env_steps", steps)
        self.workers.check()
        lag = self.cfg.max_label_lag
        if lag is not None and self.state["initial_done"]:
            # The teacher is behind: hold the policy until it catches up.
            self._wait_for_labels(self.schedule.due(steps) - lag)
        self.pbar.set_postfix(
            labels=self.store.count_labels(),
            reward_v=self.follower.version,
            true_return=self.last_eval,
            refresh=False,
        )

    def _final_handover(self) -> None:
        """Let a synthetic teacher give the rest of the budget and the fitter fit it."""
        self._handover()
        self.store.set_meta("policy_done", True)
        if self.cfg.teacher == "human":
            return
        deadline = time.time() + FINAL_WAIT_SECONDS
        while time.time() < deadline:
            self.workers.check()
            latest = self.store.latest_model()
            n = self.store.count_labels()
            if n >= self.cfg.labels and latest is not None and latest["n_labels"] >= n:
                break
            time.sleep(0.2)
        self.follower.refresh()

    def _wait_for_people(self, due: int) -> None:
        """A human teacher answers through the web page; the policy waits only if it runs too
        far ahead of them (``max_label_lag``), and before RL until the first labels are in."""
        lag = self.cfg.max_label_lag
        need = (
            self.schedule.initial
            if not self.state["initial_done"]
            else (due - lag if lag is not None else 0)
        )
        self._wait_for_labels(need)

    def _wait_for_labels(
        self, need: int, poll: float = 0.5, done: Callable[[], bool] = lambda: False
    ) -> None:
        """Hold the policy until the store has ``need`` labels (or ``done()`` says stop)."""
        while self.store.count_labels() < need and not done():
            if self.workers is not None:
                self.workers.check()
            self.pbar.set_postfix_str(f"waiting for labels {self.store.count_labels()}/{need}")
            time.sleep(poll)

    # -- evaluation and records ---------------------------------------------------------------

    def _policy(self):
        normalize = getattr(self.train_env, "normalize_obs", None)

        def act(obs: np.ndarray) -> np.ndarray:
            x = normalize(obs) if normalize is not None else obs
            return self.agent.predict(x, deterministic=True)[0]

        return act

    def _evaluate(self, episodes: int) -> np.ndarray:
        seed = self.cfg.seed + 100_000 + 1000 * self.state["evals"]
        started = time.time()
        returns = evaluate(self.preset, self._policy(), episodes, seed)
        self.state["eval_seconds"] += time.time() - started
        self.state["evals"] += 1
        self.last_eval = round(float(returns.mean()), 1)
        row = {
            "env_steps": self.reward_env.env_steps,
            "labels_used": self.store.count_labels() if self.learned else 0,
            "true_return_mean": float(returns.mean()),
            "true_return_std": float(returns.std()),
            "wall_seconds": round(self._wall(), 2),
        }
        path = self.run_dir / "evaluations.csv"
        new = not path.exists()
        with open(path, "a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=EVAL_FIELDS)
            if new:
                writer.writeheader()
            writer.writerow(row)
        with open(self.run_dir / "progress.jsonl", "a") as fh:
            fh.write(json.dumps(row) + "\n")
        self._log_scalars({"eval/true_return": row["true_return_mean"]})
        self.pbar.set_postfix(
            labels=row["labels_used"] if self.learned else None,
            true_return=self.last_eval,
            refresh=False,
        )
        return returns

    def _log_scalars(self, values: dict[str, float]) -> None:
        logger = getattr(self.agent, "_logger", None)
        if logger is None:
            return
        for key, value in values.items():
            logger.record(key, value)

    def _reset_curves(self) -> None:
        for name in ("evaluations.csv", "progress.jsonl"):
            (self.run_dir / name).unlink(missing_ok=True)

    def _wall(self) -> float:
        return self._wall_base + (time.time() - self._started)

    def _policy_done(self) -> None:
        """The policy has taken its last step: the time it trained for ends here."""
        if "policy_seconds" not in self.state:  # (a resumed run may have finished before)
            self.state["policy_seconds"] = self._wall() - self.state["eval_seconds"]

    def _finish(self, returns: np.ndarray) -> dict[str, Any]:
        cfg = self.cfg
        started = time.time()
        random_returns = evaluate(
            self.preset,
            random_policy(self.preset, cfg.seed),
            cfg.final_eval_episodes,
            cfg.seed + 100_000,
        )
        self.state["eval_seconds"] += time.time() - started
        wall = self._wall()
        summary: dict[str, Any] = {
            "mode": "sync" if self.cfg.sync or not self.learned else "async",
            "env": cfg.env_id,
            "algo": cfg.algo,
            "reward": cfg.reward,
            "seed": cfg.seed,
            "teacher": cfg.teacher if self.learned else None,
            "selection": cfg.selection if self.learned else None,
            "ablation": cfg.ablation,
            "labels_budget": cfg.labels if self.learned else 0,
            "env_steps": self.reward_env.env_steps,
            "steps_budget": cfg.steps,
            "labels_used": self.store.count_labels() if self.learned else 0,
            "true_return": float(returns.mean()),
            "true_return_std": float(returns.std()),
            "random_return": float(random_returns.mean()),
            "wall_seconds": round(wall, 2),
            "eval_seconds": round(self.state["eval_seconds"], 2),
            # Time from the start to the policy's last step, evaluations left out.
            "policy_seconds": round(self.state["policy_seconds"], 2),
            # Training throughput: env steps over policy_seconds. The wait for the last labels
            # and fit after the last step is in wall_seconds, not here.
            "env_steps_per_second": round(
                self.reward_env.env_steps / max(self.state["policy_seconds"], 1e-9), 1
            ),
            "reward_val_accuracy": None,
            "reward_true_correlation": None,
        }
        if self.learned and self.model is not None:
            data = self.fitter.dataset()
            if data is not None:
                summary["reward_val_accuracy"] = _none_if_nan(
                    self.model.accuracy(data, np.flatnonzero(data.is_val))
                )
            used = self.fitter.labelled_segment_ids()
            held_out = [
                s for s in self.store.recent_segments(self.cfg.pool_size) if s.id not in used
            ]
            summary["reward_true_correlation"] = _none_if_nan(
                reward_true_correlation(self.model, held_out[-500:])
            )
            latest = self.store.latest_model()
            summary["reward_model_version"] = latest["version"] if latest else None
        self._checkpoint()
        _atomic_write(self.run_dir / "summary.json", json.dumps(summary, indent=2))
        return summary

    # -- checkpoints --------------------------------------------------------------------------

    def _checkpoint(self) -> None:
        """Write a complete checkpoint directory, then point ``LATEST`` at it (atomic)."""
        root = self.run_dir / "checkpoints"
        root.mkdir(exist_ok=True)
        name = f"step-{self.reward_env.env_steps:010d}"
        final, tmp = root / name, root / (name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        self.state["env_steps"] = self.reward_env.env_steps
        self.state["wall_seconds"] = self._wall() if hasattr(self, "_started") else 0.0
        self.agent.save(tmp / "policy.zip")
        if isinstance(self.agent, OffPolicyAlgorithm):
            # SAC's replay buffer is part of its state: a resume without it starts from empty.
            self.agent.save_replay_buffer(tmp / "replay_buffer.pkl")
        if isinstance(self.train_env, VecNormalize):
            self.train_env.save(str(tmp / "vecnormalize.pkl"))
        if self.model is not None:
            self.model.save(tmp / "reward.pt")
        state = dict(self.state)
        state["rng"] = self.rng.bit_generator.state
        state["torch_rng"] = torch.get_rng_state().tolist()
        if self.learned:
            state["query_rng"] = self.queries.rng.bit_generator.state
        (tmp / "state.json").write_text(json.dumps(state))
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        _atomic_write(root / "LATEST", name)
        for old in root.iterdir():
            if old.is_dir() and old.name != name:
                shutil.rmtree(old, ignore_errors=True)

    def _load_checkpoint(self) -> bool:
        root = self.run_dir / "checkpoints"
        latest = root / "LATEST"
        if not latest.exists():
            return False
        ckpt = root / latest.read_text().strip()
        state = json.loads((ckpt / "state.json").read_text())
        self.rng.bit_generator.state = state.pop("rng")
        torch.set_rng_state(torch.tensor(state.pop("torch_rng"), dtype=torch.uint8))
        query_rng = state.pop("query_rng", None)
        if self.learned and query_rng is not None:
            self.queries.rng.bit_generator.state = query_rng
        self.state.update(state)
        self.reward_env.env_steps = state["env_steps"]
        if (ckpt / "vecnormalize.pkl").exists():
            self.train_env = VecNormalize.load(str(ckpt / "vecnormalize.pkl"), self.reward_env)
        if self.model is not None and (ckpt / "reward.pt").exists():
            self.model.load(ckpt / "reward.pt")
        tb = str(self.run_dir / "tb") if self.cfg.tensorboard else None
        self.agent = algo_class(self.cfg.algo).load(
            ckpt / "policy.zip", env=self.train_env, device="cpu", tensorboard_log=tb
        )
        if (ckpt / "replay_buffer.pkl").exists() and isinstance(self.agent, OffPolicyAlgorithm):
            self.agent.load_replay_buffer(ckpt / "replay_buffer.pkl")
        self._drop_curve_rows_after(state["env_steps"])
        return True

    def _drop_curve_rows_after(self, env_steps: int) -> None:
        """Evaluations logged after the checkpoint belong to a policy that no longer exists."""
        path = self.run_dir / "evaluations.csv"
        if not path.exists():
            return
        with open(path, newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if int(r["env_steps"]) <= env_steps]
        with open(path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=EVAL_FIELDS)
            writer.writeheader()
            writer.writerows(rows)
        self.state["evals"] = len(rows)

    # -- the labelling server (human teacher) -------------------------------------------------

    def _start_server(self) -> None:
        """The labelling page in this process (``--sync``; async runs it as a worker)."""
        if not (self.learned and self.cfg.teacher == "human") or self.async_mode:
            return
        from rlhp.web.server import LabelServer

        self.server = LabelServer(self.run_dir, host=self.host, port=self.port)
        self.server.start()
        tqdm.write(f"labelling page: {self.server.url}")

    def _stop_server(self) -> None:
        if self.server is not None:
            self.server.stop()


def _none_if_nan(x: float) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def train(
    cfg: TrainConfig, resume: bool = False, host: str = "127.0.0.1", port: int = 0
) -> dict[str, Any]:
    """Train an agent as ``cfg`` says; returns the summary also written to ``summary.json``.

    Example:
        >>> from rlhp.config import TrainConfig
        >>> summary = train(TrainConfig(env_id="Pendulum-v1", steps=20_000, labels=100,
        ...                             run_dir="runs/pendulum"))  # doctest: +SKIP
    """
    plan = plan_run(cfg, resume)
    done = plan.run_dir / "summary.json"
    if resume and done.exists():
        return json.loads(done.read_text())
    return Run(plan, host, port).execute()
