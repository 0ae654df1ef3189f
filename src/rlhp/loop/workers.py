"""The asynchronous mode: asking and fitting as their own OS processes (paper §2.2).

The policy runs in the main process (:mod:`rlhp.loop.run`). Two workers run beside it and meet
it only through the run's store and the reward-model version files:

* the **labeller** turns the label schedule into queries, from the recent segments and the newest
  reward-model version, and has a synthetic or scripted teacher answer them (a human teacher
  answers through the web page instead);
* the **fitter** fits the reward ensemble whenever new labels arrive (and refreshes its
  normalisation on recent behaviour now and then) and publishes each fit as a new version.

Each worker writes a heartbeat to the store from a thread of its own every few seconds (the
labelling server's only while it answers over HTTP), on this machine's monotonic clock; one
silent for longer than ``HEARTBEAT_LIMIT_SECONDS`` (stopped with SIGSTOP, swapped out, a page
that no longer answers) is reported and restarted like one killed by a signal. A worker busy in
a long call (a teacher answering a large first batch, a long fit) keeps beating; a laptop's
suspend is not counted.

A worker that raises writes its traceback to ``RUN_DIR/logs/NAME.log`` and exits non-zero; the main
process then stops the run with that message. A worker killed by a signal (say, by the OOM
killer) is restarted: both keep all their state in the store, so a restart is safe. Workers ignore
Ctrl-C and SIGTERM (the main process checkpoints and stops them) and exit by themselves if the
main process disappears, so no orphan outlives a run.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from rlhp.agents.factory import resolve_device
from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.core.options import ENVIRONMENT, environment
from rlhp.core.processes import die_with_parent
from rlhp.core.rng import QUERY_STREAM, stream
from rlhp.envs.presets import EnvPreset
from rlhp.loop.parts import label_schedule, make_asker, make_fitter, run_teacher
from rlhp.reward import RewardModel, make_reward_model
from rlhp.reward.versions import ModelFollower
from rlhp.store import Store
from rlhp.store.notices import Notices
from rlhp.store.rundir import RunDir

POLL_SECONDS = 0.2
# Refresh the normalisation of r̂ on recent behaviour at least this often, even without labels.
REFRESH_SECONDS = 20.0
# New labels are fitted at most this often, leaving most of a core to the policy.
MIN_FIT_INTERVAL = 2.0
MAX_RESTARTS = 3
# A worker that writes no heartbeat for this long is taken for hung, killed and restarted
# (``RLHP_HEARTBEAT_SECONDS`` changes it). Long enough for the slowest poll: a routine fit is
# bounded by max_steps_per_fit, a user teacher's call by its time limit (60 s).
HEARTBEAT_LIMIT_SECONDS = float(ENVIRONMENT["RLHP_HEARTBEAT_SECONDS"][0])


def heartbeat_limit() -> float:
    return float(environment("RLHP_HEARTBEAT_SECONDS"))


WORKER_NICENESS = 10


def worker_cpus() -> set[int] | None:
    """The CPUs the workers may use: all of this process's but one, which is left to the policy.

    The policy process itself is not pinned (it may share a machine with other runs); with the
    workers kept off one CPU, the scheduler keeps the policy there, alone, however busy asking
    and fitting get. ``None`` (no restriction) where there is only one CPU, off Linux, or with
    ``RLHP_PIN_CPUS=0``.
    """
    if environment("RLHP_PIN_CPUS") == "0" or not hasattr(os, "sched_getaffinity"):
        return None
    cpus = os.sched_getaffinity(0)
    if len(cpus) < 2:
        return None
    return cpus - {min(cpus)}


def answers_http(host: str, port: int, token: str, timeout: float = 10.0) -> bool:
    """Whether the labelling page at ``host:port`` answers its status request (what a person's
    browser asks), not only whether its process runs."""
    if host in ("0.0.0.0", "::", ""):  # listening everywhere: ask it on this machine
        host = "127.0.0.1"
    address = f"[{host}]" if ":" in host else host
    request = urllib.request.Request(
        f"http://{address}:{port}/api/status", headers={"X-Rlhp-Token": token}
    )
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            return response.status == 200
    except (OSError, ValueError):
        return False


class WorkerDied(RlhpError):
    """A worker process raised; the run stops."""


def new_model(cfg: TrainConfig, preset: EnvPreset) -> RewardModel:
    """A worker's own reward model, built from the env's spaces as the policy's is."""
    env = preset.make_env()
    try:
        device = resolve_device(cfg.device, preset)
        return make_reward_model(
            env.observation_space, env.action_space, cfg.fit, preset.reward_std, cfg.seed, device
        )
    finally:
        env.close()


def _labeller(
    run_dir: Path, cfg: TrainConfig, preset: EnvPreset, stop: Callable[[], bool], **_: Any
) -> None:
    """Asks as the schedule wants, from the policy's reported step count (paper §2.2.4)."""
    rundir = RunDir(run_dir)
    store = Store(run_dir, create=False)
    notices = Notices(store)
    schedule = label_schedule(cfg, preset)
    follower = ModelFollower(store, new_model(cfg, preset), rundir.models)
    # A restarted labeller draws on from its start time, not its first draws again.
    started = int(time.time())
    asker = make_asker(
        cfg, store, schedule, run_teacher(cfg, started), stream(cfg.seed, QUERY_STREAM, started)
    )
    while not stop():
        policy = notices.policy()
        if policy.pool_ready:
            # Ask in small batches rather than one query per wake-up: each selection scores the
            # whole recent pool with the ensemble.
            batch = 1 if policy.policy_done else max(1, cfg.labels // 100)
            follower.refresh()
            model = follower.model if follower.version else None
            due = asker.step(policy.env_steps, model, final=policy.policy_done, min_batch=batch)
            notices.report_labels_due(due)
        time.sleep(POLL_SECONDS)


def _fitter(
    run_dir: Path, cfg: TrainConfig, preset: EnvPreset, stop: Callable[[], bool], **_: Any
) -> None:
    """Refits whenever new labels arrive, and now and then to renormalise (paper §2.2.3)."""
    rundir = RunDir(run_dir)
    store = Store(run_dir, create=False)
    model = new_model(cfg, preset)
    latest = store.latest_model()
    if latest is not None:  # a restart or a resume: go on from the newest version
        model.load(rundir.models / latest["path"])
    fitter = make_fitter(cfg, preset, store, model, rundir.models)
    last_publish = time.time()
    while not stop():
        if model.fits == 0:
            # The policy's process pre-trains the first version (paper A.1/A.2) while it waits
            # to start RL; the fitter goes on from there.
            latest = store.latest_model()
            if latest is not None:
                model.load(rundir.models / latest["path"])
                fitter.dataset()  # take in the labels that version was fitted on
                last_publish = time.time()
        elif (fitter.has_new_labels() and time.time() - last_publish > MIN_FIT_INTERVAL) or (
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
    heartbeat: Heartbeat | None = None,
    clip_processes: int = 0,
) -> None:
    """The labelling page (a human teacher): its clip rendering stays off the policy's core."""
    # Deferred: the web stack (FastAPI, uvicorn) is loaded only by runs that people label.
    from rlhp.web.server import LabelServer

    server = LabelServer(
        run_dir, host=host, port=port, token=token, clip_processes=clip_processes
    ).start()
    if heartbeat is not None:  # beats only while the page answers over HTTP
        heartbeat.alive = functools.partial(answers_http, server.host, server.port, server.token)
    try:
        with Store(run_dir, create=False) as store:
            Notices(store).report_server_port(server.port)
        while not stop():
            server.check()
            time.sleep(POLL_SECONDS)
    finally:
        server.stop()


WORKERS: dict[str, Callable[..., None]] = {
    "labeller": _labeller,
    "fitter": _fitter,
    "server": _server,
}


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
    die_with_parent(parent)
    # Ctrl-C and SIGTERM go to the whole process group: the main process checkpoints and then
    # stops the workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    # The policy sets the pace of the whole run: where cores are short, it goes first.
    os.nice(WORKER_NICENESS)
    if cpus:
        os.sched_setaffinity(0, cpus)
    torch.set_num_threads(1)
    log = RunDir(run_dir).log(name)
    log.parent.mkdir(exist_ok=True)

    notices = Notices(Store(run_dir, create=False))
    beat = Heartbeat(notices, name, min(5.0, heartbeat_limit() / 4))

    def stop() -> bool:
        return stop_event.is_set() or os.getppid() != parent

    try:
        beat.start(stop)
        WORKERS[name](
            Path(run_dir), TrainConfig.from_dict(cfg_dict), preset, stop, heartbeat=beat, **kwargs
        )
    except BaseException:
        log.write_text(traceback.format_exc())
        raise SystemExit(1) from None


class Heartbeat:
    """A worker's heartbeat, from a thread of its own every ``every`` seconds, whatever the
    worker's loop is busy with (a teacher answering a long first batch, a long fit): so only a
    process that stopped as a whole (SIGSTOP, swapped out, hung in C) falls silent. ``alive``,
    where a worker sets it, must also say yes for a beat (the server: that it answers HTTP)."""

    def __init__(self, notices: Notices, name: str, every: float) -> None:
        self.notices, self.name, self.every = notices, name, every
        self.alive: Callable[[], bool] = lambda: True

    def beat(self) -> None:
        self.notices.report_heartbeat(self.name, time.time(), time.monotonic())

    def start(self, stop: Callable[[], bool]) -> None:
        self.beat()  # the first one before the worker's own start-up

        def loop() -> None:
            while not stop():
                time.sleep(self.every)
                if self.alive():
                    self.beat()

        threading.Thread(target=loop, name=f"rlhp-heartbeat-{self.name}", daemon=True).start()


class Workers:
    """Starts, watches and stops the worker processes of one run."""

    def __init__(
        self,
        run_dir: Path,
        cfg: TrainConfig,
        preset: EnvPreset,
        names=("labeller", "fitter"),
        kwargs: dict[str, dict[str, Any]] | None = None,
        notices: Notices | None = None,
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
        # Where the workers' heartbeats are read (none: they are not watched).
        self.notices = notices
        self.heartbeat_limit = heartbeat_limit()
        self._spawned: dict[str, float] = {}
        self.hangs = dict.fromkeys(self.names, 0)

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
            # The page's worker draws clips in processes of its own, which a daemonic process
            # may not start; like every worker it dies with the run (die_with_parent) and
            # stop() ends it.
            daemon=name != "server",
        )
        proc.start()
        self._procs[name] = proc
        self._spawned[name] = time.monotonic()

    def start(self) -> None:
        for name in self.names:
            self._spawn(name)

    def check(self) -> None:
        """Raise :class:`WorkerDied` if a worker raised; restart one killed by a signal or
        silent for longer than the heartbeat limit."""
        for name, proc in list(self._procs.items()):
            if proc.is_alive():
                self._check_heartbeat(name, proc)
                continue
            code = proc.exitcode
            if code is not None and code < 0 and self.restarts[name] < MAX_RESTARTS:
                self.restarts[name] += 1
                self._spawn(name)
                continue
            log = RunDir(self.run_dir).log(name)
            text = log.read_text().strip() if log.exists() else ""
            if not text:
                # It died before its own code ran (e.g. it could not import or unpickle what
                # it was given): its error went to this process's stderr.
                raise WorkerDied(
                    f"the {name} worker died with exit code {code} before it could write "
                    f"{log} (its error, if any, is on stderr above)"
                )
            last = text.splitlines()[-1]
            raise WorkerDied(f"the {name} worker died: {last} (traceback in {log})")

    def _check_heartbeat(self, name: str, proc: mp.process.BaseProcess) -> None:
        if self.notices is None:
            return
        now = time.monotonic()
        beat = self.notices.heartbeat_monotonic(name) or 0.0
        spawned = self._spawned[name]
        silent = now - max(beat, spawned)
        # Before its first beat a worker is still importing torch and building its model:
        # slow on a busy machine, so it gets longer.
        limit = self.heartbeat_limit if beat >= spawned else max(self.heartbeat_limit, 120.0)
        if silent <= limit:
            return
        if self.restarts[name] >= MAX_RESTARTS:
            raise WorkerDied(
                f"the {name} worker (pid {proc.pid}) sent no heartbeat for {silent:.0f} s and "
                f"was restarted {MAX_RESTARTS} times already"
            )
        print(
            f"rlhp: the {name} worker (pid {proc.pid}) sent no heartbeat for {silent:.0f} s "
            f"(limit {self.heartbeat_limit:g} s); restarting it",
            file=sys.stderr,
            flush=True,
        )
        proc.kill()  # SIGKILL ends a stopped process too
        proc.join(10)
        self.restarts[name] += 1
        self.hangs[name] += 1
        self._spawn(name)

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
