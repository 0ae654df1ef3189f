"""How asking and fitting run beside the policy: in turns (``--sync``) or as worker processes.

Both coordinators give the policy's side of the loop the same five calls: ``start``, ``initial``
(after the random policy's steps: the first labels and the reward pre-training), ``before_rollout``
(the only place r̂ may change), ``on_step`` and ``finish`` (the rest of the budget). The asking
and fitting steps inside are the same in both (:class:`rlhp.feedback.asking.Asker`,
:meth:`rlhp.reward.fitting.RewardFitter.fit_and_publish`).
"""

from __future__ import annotations

import secrets
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.core.segments import Segment
from rlhp.envs.presets import EnvPreset
from rlhp.feedback.schedule import LabelSchedule
from rlhp.feedback.teachers import Crowd, Teacher
from rlhp.loop.checkpoints import RunState
from rlhp.loop.parts import make_asker, make_fitter
from rlhp.loop.progress_bar import ProgressBar
from rlhp.loop.workers import Workers
from rlhp.reward import RewardModel
from rlhp.reward.versions import ModelFollower
from rlhp.store import Store
from rlhp.store.notices import Notices
from rlhp.store.rundir import RunDir
from rlhp.web.clips import CLIP_PROCESSES

# Every this many env steps the policy reports its step count (for `rlhp status`, also between
# the synchronous mode's rounds); in the asynchronous mode it also hands over its segments and
# checks on the workers.
SYNC_EVERY = 500
# After the last step, how long to wait for a synthetic teacher's last labels and their fit.
FINAL_WAIT_SECONDS = 120.0
# How long the labelling server worker may take to start listening.
SERVER_START_SECONDS = 60.0


@dataclass(frozen=True)
class RunParts:
    """What a coordinator works with: the run's config, task, directory, store, reward model,
    label schedule and state, its progress bar, a logger of scalars, and the labelling page's
    address (``--teacher human``)."""

    cfg: TrainConfig
    preset: EnvPreset
    rundir: RunDir
    store: Store
    model: RewardModel
    schedule: LabelSchedule
    state: RunState
    bar: ProgressBar
    log_scalars: Callable[[dict[str, float]], None]
    host: str = "127.0.0.1"
    port: int = 0
    clip_processes: int = CLIP_PROCESSES


class Coordinator:
    """What both modes share: the segment hand-over, the fitter, waiting for labels."""

    def __init__(self, parts: RunParts) -> None:
        cfg, store, model = parts.cfg, parts.store, parts.model
        self.cfg = cfg
        self.preset = parts.preset
        self.rundir = parts.rundir
        self.store = store
        self.notices = Notices(store)
        self.model = model
        self.schedule = parts.schedule
        self.state = parts.state
        self.bar = parts.bar
        self.host, self.port = parts.host, parts.port
        self.clip_processes = parts.clip_processes
        self.log_scalars = parts.log_scalars
        self.fitter = make_fitter(cfg, parts.preset, store, model, parts.rundir.models)
        self.round_every = cfg.round_every or int(min(10_000, max(1_000, cfg.steps // 100)))
        # Called after a new reward version is in ``model`` (the run's reward consumer).
        self.on_new_version: Callable[[], None] = lambda: None
        self._segments: list[Segment] = []

    def add_segments(self, segments: list[Segment]) -> None:
        """Finished segments from the reward wrapper; stored at the next hand-over."""
        self._segments.extend(segments)

    def flush(self) -> None:
        if self._segments:
            self.store.add_segments(self._segments)
            self._segments.clear()

    def wait_for_labels(
        self, need: int, poll: float = 0.5, done: Callable[[], bool] = lambda: False
    ) -> None:
        """Hold the policy until the store has ``need`` labels (or ``done()`` says stop)."""
        while self.store.count_labels() < need and not done():
            self.check()
            self.bar.waiting(f"waiting for labels {self.store.count_labels()}/{need}")
            time.sleep(poll)

    def pretraining(self, done: int, epochs: int) -> None:
        """The reward model's pre-training on the first labels, on the progress bar and in the
        log lines (200 epochs of the paper's CNN take minutes on a CPU)."""
        self.bar.waiting(
            f"pre-training the reward model on {self.store.count_labels()} labels: "
            f"epoch {done + 1}/{epochs}"
        )

    def check(self) -> None:
        """Raise if a worker died (async)."""

    def query_rng(self) -> np.random.Generator | None:
        """The query maker's generator, where this process asks (checkpointed)."""
        return None

    def start(self) -> None: ...

    def initial(self, env_steps: int) -> None: ...

    def before_rollout(self, env_steps: int) -> None: ...

    def on_step(self, env_steps: int) -> None:
        if env_steps % SYNC_EVERY < self.preset.n_envs:
            self.handover(env_steps)

    def handover(self, env_steps: int) -> None:
        """Report the step count (the asynchronous mode publishes its segments here too)."""
        self.notices.report_steps(env_steps)

    def finish(self, env_steps: int) -> None: ...

    def stop(self) -> None: ...


class SyncCoordinator(Coordinator):
    """Asking and fitting in this process, in rounds between rollouts (deterministic)."""

    def __init__(self, parts: RunParts, teacher: Teacher | Crowd | None) -> None:
        super().__init__(parts)
        self.asker = make_asker(self.cfg, self.store, self.schedule, teacher)
        self.server: Any = None

    def query_rng(self) -> np.random.Generator:
        return self.asker.maker.rng

    def start(self) -> None:
        if self.asker.teacher is None:  # people: the labelling page in this process
            # Deferred: the web stack (FastAPI, uvicorn) is loaded only by runs people label.
            from rlhp.web.server import LabelServer

            self.server = LabelServer(
                self.rundir.root,
                host=self.host,
                port=self.port,
                clip_processes=self.clip_processes,
            ).start()
            tqdm.write(f"labelling page: {self.server.url}")

    def stop(self) -> None:
        if self.server is not None:
            self.server.stop()

    def initial(self, env_steps: int) -> None:
        self.bar.waiting(f"asking for the first {self.schedule.initial} labels")
        self.round(env_steps, epochs=self.cfg.fit.pretrain_epochs)

    def before_rollout(self, env_steps: int) -> None:
        if env_steps >= self.state.next_round:
            self.round(env_steps)

    def finish(self, env_steps: int) -> None:
        self.round(env_steps, final=True)

    def round(self, env_steps: int, epochs: int | None = None, final: bool = False) -> None:
        """Ask for the labels the schedule wants by now, then refit the reward model."""
        self.flush()
        due = self.asker.step(env_steps, self.model, final)
        if self.asker.teacher is None:
            self._wait_for_people(due)
        if self.fitter.has_new_labels():
            fit = self.cfg.fit
            if epochs is None:  # a routine refit; the pre-training before RL runs in full
                info = self.fitter.fit_and_publish(fit.epochs_per_fit, fit.max_steps_per_fit)
            else:
                info = self.fitter.fit_and_publish(epochs, progress=self.pretraining)
            if info is not None:
                self.log_scalars({f"reward/{k}": v for k, v in info.items()})
                self.on_new_version()
        self.notices.report_steps(env_steps)
        self.notices.report_labels_due(due)
        self.state.next_round = env_steps + self.round_every
        self.bar.update(labels=self.store.count_labels())

    def _wait_for_people(self, due: int) -> None:
        """People answer through the web page; the policy waits only if it runs too far ahead
        of them (``max_label_lag``), and before RL until the first labels are in."""
        lag = self.cfg.max_label_lag
        if not self.state.initial_done:
            need = self.schedule.initial
        else:
            need = due - lag if lag is not None else 0
        self.wait_for_labels(need)


class AsyncCoordinator(Coordinator):
    """Asking and fitting as worker processes (paper §2.2: the three run side by side)."""

    def __init__(self, parts: RunParts) -> None:
        super().__init__(parts)
        self.follower = ModelFollower(self.store, self.model, self.rundir.models)
        self.workers: Workers | None = None

    def check(self) -> None:
        if self.workers is not None:
            self.workers.check()

    def start(self) -> None:
        names, kwargs = ["labeller", "fitter"], {}
        human = self.cfg.teacher == "human"
        if human:
            # The page renders clips on CPU: it runs beside the policy, not in its process.
            names.append("server")
            token = secrets.token_urlsafe(24)
            kwargs["server"] = {
                "host": self.host,
                "port": self.port,
                "token": token,
                "clip_processes": self.clip_processes,
            }
            self.notices.report_server_port(None)
        self.workers = Workers(
            self.rundir.root, self.cfg, self.preset, names, kwargs, notices=self.notices
        )
        self.workers.start()
        if human:
            self._wait_for_server(token)

    def _wait_for_server(self, token: str) -> None:
        from rlhp.web.server import announce_page  # deferred, as above

        assert self.workers is not None
        deadline = time.time() + SERVER_START_SECONDS
        while (port := self.notices.server_port()) is None:
            self.workers.check()  # a server that cannot listen stops the run with why
            if time.time() > deadline:
                raise RlhpError(
                    f"the labelling server did not start in {SERVER_START_SECONDS:.0f} s"
                )
            time.sleep(0.1)
        # A restarted server comes back at the address people were given.
        self.workers.kwargs["server"]["port"] = port
        terminal = sys.stdout.isatty()
        tqdm.write(announce_page(self.rundir.root, self.host, port, token, terminal))

    def stop(self) -> None:
        if self.workers is not None:
            self.workers.stop()

    def initial(self, env_steps: int) -> None:
        self.handover(env_steps)
        self.notices.report_pool_ready()
        # RL starts once the reward model is pre-trained on the first labels. The policy has
        # nothing else to do meanwhile, so this process does the pre-training itself.
        # (A resumed run may have its first version already.)
        self.follower.refresh()
        self.wait_for_labels(self.schedule.initial, poll=0.2, done=self.follower.refresh)
        if self.follower.version == 0:
            info = self.fitter.fit_and_publish(
                self.cfg.fit.pretrain_epochs, progress=self.pretraining
            )
            self.follower.version = info["version"] if info else 0
        self.on_new_version()

    def before_rollout(self, env_steps: int) -> None:
        if self.follower.refresh():
            self.on_new_version()

    def handover(self, env_steps: int) -> None:
        """Publish segments and progress (new reward versions are taken in before_rollout)."""
        self.flush()
        self.notices.report_steps(env_steps)
        self.check()
        lag = self.cfg.max_label_lag
        if lag is not None and self.state.initial_done:
            # The teacher is behind: hold the policy until it catches up.
            self.wait_for_labels(self.schedule.due(env_steps) - lag)
        self.bar.update(labels=self.store.count_labels(), reward_v=self.follower.version)

    def finish(self, env_steps: int) -> None:
        """Let a synthetic teacher give the rest of the budget and the fitter fit it."""
        self.handover(env_steps)
        self.notices.report_policy_done()
        if self.cfg.teacher == "human":
            return
        deadline = time.time() + FINAL_WAIT_SECONDS
        while time.time() < deadline:
            self.check()
            latest = self.store.latest_model()
            n = self.store.count_labels()
            if n >= self.cfg.labels and latest is not None and latest["n_labels"] >= n:
                break
            time.sleep(0.2)
        if self.follower.refresh():
            self.on_new_version()
