"""The asynchronous mode: asking and fitting as their own OS processes (paper §2.2).

The policy runs in the main process (:mod:`rlhp.training`). Two workers run beside it and meet
it only through the run's store and the reward-model version files:

* the **labeller** turns the label schedule into queries, from the recent segments and the newest
  reward-model version, and has a synthetic or scripted teacher answer them (a human teacher
  answers through the web page instead);
* the **fitter** fits the reward ensemble whenever new labels arrive (and refreshes its
  normalisation on recent behaviour now and then) and publishes each fit as a new version.

A worker that raises writes its traceback to ``RUN_DIR/logs/NAME.log`` and exits non-zero; the main
process then stops the run with that message. A worker killed by a signal (say, by the OOM
killer) is restarted: both keep all their state in the store, so a restart is safe. Workers ignore
Ctrl-C (the main process checkpoints and stops them) and exit by themselves if the main process
disappears, so no orphan outlives a run.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rlhp.config import TrainConfig
from rlhp.errors import RlhpError
from rlhp.fitting import RewardFitter
from rlhp.presets import EnvPreset
from rlhp.queries import QueryMaker, answer_pending
from rlhp.reward_model import RewardModel
from rlhp.schedule import LabelSchedule
from rlhp.selection import make_selector
from rlhp.store import Store
from rlhp.teachers import make_teacher

POLL_SECONDS = 0.2
# Refresh the normalisation of r̂ on recent behaviour at least this often, even without labels.
REFRESH_SECONDS = 20.0
# New labels are fitted at most this often, leaving most of a core to the policy.
MIN_FIT_INTERVAL = 2.0
MAX_RESTARTS = 3
# Where the server worker says which port it listens on.
SERVER_PORT_KEY = "server_port"
WORKER_NICENESS = 10
PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def worker_cpus() -> set[int] | None:
    """The CPUs the workers may use: all of this process's but one, which is left to the policy.

    The policy process itself is not pinned (it may share a machine with other runs); with the
    workers kept off one CPU, the scheduler keeps the policy there, alone, however busy asking
    and fitting get. ``None`` (no restriction) where there is only one CPU, off Linux, or with
    ``RLHP_PIN_CPUS=0``.
    """
    if os.environ.get("RLHP_PIN_CPUS", "1") == "0" or not hasattr(os, "sched_getaffinity"):
        return None
    cpus = os.sched_getaffinity(0)
    if len(cpus) < 2:
        return None
    return cpus - {min(cpus)}


class WorkerDied(RlhpError):
    """A worker process raised; the run stops."""


def new_model(cfg: TrainConfig, preset: EnvPreset) -> RewardModel:
    env = preset.make_env()
    try:
        return RewardModel(
            env.observation_space, env.action_space, cfg.fit, preset.reward_std, cfg.seed
        )
    finally:
        env.close()


class ModelFollower:
    """Keeps a local :class:`RewardModel` at the newest published version."""

    def __init__(self, store: Store, model: RewardModel, models_dir: Path) -> None:
        self.store = store
        self.model = model
        self.models_dir = Path(models_dir)
        self.version = 0

    def refresh(self) -> bool:
        """Load a newer version if there is one; returns whether it did."""
        latest = self.store.latest_model()
        if latest is None or latest["version"] <= self.version:
            return False
        self.model.load(self.models_dir / latest["path"])
        self.version = latest["version"]
        return True


def _labeller(
    run_dir: Path, cfg: TrainConfig, preset: EnvPreset, stop: Callable[[], bool], **_: Any
) -> None:
    store = Store(run_dir, create=False)
    schedule = LabelSchedule(cfg.labels, cfg.steps, cfg.initial_label_fraction, preset.label_rate_c)
    follower = ModelFollower(store, new_model(cfg, preset), run_dir / "models")
    rng = np.random.default_rng([cfg.seed, 2, int(time.time())])
    maker = QueryMaker(
        store, make_selector(cfg.selection), cfg.candidate_factor, cfg.pool_size, rng
    )
    teacher = None
    if cfg.teacher != "human":
        teacher = make_teacher(cfg.teacher, np.random.default_rng([cfg.seed, 1, int(time.time())]))
    while not stop():
        if store.get_meta("pool_ready", False):
            steps = int(store.get_meta("env_steps", 0))
            due = cfg.labels if store.get_meta("policy_done", False) else schedule.due(steps)
            missing = due - store.count_queries()
            # Ask in small batches rather than one query per wake-up: each selection scores the
            # whole recent pool with the ensemble.
            batch = 1 if store.get_meta("policy_done", False) else max(1, cfg.labels // 100)
            if missing >= batch:
                follower.refresh()
                maker.make_queries(missing, follower.model if follower.version else None, steps)
                store.prune_segments(keep_recent=cfg.pool_size)
            if teacher is not None:
                answer_pending(store, teacher)
            store.set_meta("labels_due", due)
        time.sleep(POLL_SECONDS)


def _fitter(
    run_dir: Path, cfg: TrainConfig, preset: EnvPreset, stop: Callable[[], bool], **_: Any
) -> None:
    store = Store(run_dir, create=False)
    model = new_model(cfg, preset)
    latest = store.latest_model()
    if latest is not None:  # a restart or a resume: go on from the newest version
        model.load(run_dir / "models" / latest["path"])
    fitter = RewardFitter(store, model, run_dir / "models", cfg.fit.val_fraction)
    last_publish = time.time()
    while not stop():
        n = store.count_labels()
        if model.fits == 0:
            # The policy's process pre-trains the first version (paper A.1/A.2) while it waits
            # to start RL; the fitter goes on from there.
            latest = store.latest_model()
            if latest is not None:
                model.load(run_dir / "models" / latest["path"])
                fitter.dataset()  # take in the labels that version was fitted on
                last_publish = time.time()
        elif (n > fitter.n_labels and time.time() - last_publish > MIN_FIT_INTERVAL) or (
            time.time() - last_publish > REFRESH_SECONDS
        ):
            fitter.fit_and_publish(cfg.fit.epochs_per_fit, cfg.fit.max_steps_per_fit)
            last_publish = time.time()
        time.sleep(POLL_SECONDS)


def _server(
    run_dir: Path,
    cfg: TrainConfig,
    preset: EnvPreset,
    stop: Callable[[], bool],
    host: str = "127.0.0.1",
    port: int = 0,
    token: str | None = None,
) -> None:
    """The labelling page (a human teacher): its clip rendering stays off the policy's core."""
    from rlhp.web.server import LabelServer

    server = LabelServer(run_dir, host=host, port=port, token=token).start()
    try:
        with Store(run_dir, create=False) as store:
            store.set_meta(SERVER_PORT_KEY, server.port)
        while not stop():
            time.sleep(POLL_SECONDS)
    finally:
        server.stop()


WORKERS = {"labeller": _labeller, "fitter": _fitter, "server": _server}


def _die_with_parent(parent: int) -> None:
    """Have the kernel kill this process when its parent dies (Linux), however busy the CPU."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the request above took effect
        os._exit(1)


def _entry(
    name: str,
    run_dir: str,
    cfg_dict: dict,
    preset: EnvPreset,
    stop_event,
    parent: int,
    cpus: set[int] | None,
    kwargs: dict[str, Any],
) -> None:
    """A worker process: runs ``WORKERS[name]`` until told to stop or orphaned."""
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # The policy sets the pace of the whole run: where cores are short, it goes first.
    os.nice(WORKER_NICENESS)
    if cpus:
        os.sched_setaffinity(0, cpus)
    torch.set_num_threads(1)
    log = Path(run_dir) / "logs" / f"{name}.log"
    log.parent.mkdir(exist_ok=True)

    def stop() -> bool:
        return stop_event.is_set() or os.getppid() != parent

    try:
        WORKERS[name](Path(run_dir), TrainConfig.from_dict(cfg_dict), preset, stop, **kwargs)
    except BaseException:
        log.write_text(traceback.format_exc())
        raise SystemExit(1) from None


class Workers:
    """Starts, watches and stops the worker processes of one run."""

    def __init__(
        self,
        run_dir: Path,
        cfg: TrainConfig,
        preset: EnvPreset,
        names=("labeller", "fitter"),
        kwargs: dict[str, dict[str, Any]] | None = None,
    ) -> None:
        self.run_dir = Path(run_dir)
        # Keyword arguments per worker (the server's host, port and token); a restart gets the
        # same ones, so a restarted server comes back at the address people were given.
        self.kwargs = kwargs or {}
        self.cfg = cfg
        self.preset = preset
        self.names = tuple(names)
        self._ctx = mp.get_context("spawn")
        self._stop = self._ctx.Event()
        self._procs: dict[str, mp.process.BaseProcess] = {}
        self.restarts = dict.fromkeys(self.names, 0)
        self.cpus = worker_cpus()

    def _spawn(self, name: str) -> None:
        proc = self._ctx.Process(
            target=_entry,
            name=f"rlhp-{name}",
            args=(
                name,
                str(self.run_dir),
                self.cfg.to_dict(),
                self.preset,
                self._stop,
                os.getpid(),
                self.cpus,
                self.kwargs.get(name, {}),
            ),
            daemon=True,
        )
        proc.start()
        self._procs[name] = proc

    def start(self) -> None:
        for name in self.names:
            self._spawn(name)

    def check(self) -> None:
        """Raise :class:`WorkerDied` if a worker raised; restart one killed by a signal."""
        for name, proc in list(self._procs.items()):
            if proc.is_alive():
                continue
            code = proc.exitcode
            if code is not None and code < 0 and self.restarts[name] < MAX_RESTARTS:
                self.restarts[name] += 1
                self._spawn(name)
                continue
            log = self.run_dir / "logs" / f"{name}.log"
            text = log.read_text() if log.exists() else ""
            last = text.strip().splitlines()[-1] if text.strip() else f"exit code {code}"
            raise WorkerDied(f"the {name} worker died: {last} (traceback in {log})")

    def pids(self) -> list[int]:
        return [p.pid for p in self._procs.values() if p.pid is not None]

    def stop(self, timeout: float = 10.0) -> None:
        """Ask every worker to stop, then make sure none is left."""
        self._stop.set()
        deadline = time.time() + timeout
        for proc in self._procs.values():
            proc.join(max(0.0, deadline - time.time()))
        for proc in self._procs.values():
            if proc.is_alive():
                proc.kill()
                proc.join(5)
