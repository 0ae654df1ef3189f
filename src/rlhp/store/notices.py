"""What a run's processes tell each other, as typed records in the store's ``meta`` table.

The policy reports its step count and phase, the labeller how many labels the schedule wants,
the labelling server its port, each worker its heartbeat; the web page and ``rlhp`` tools read them. Each key is named
here only; the stored values are plain JSON, as version 1 stores them.
"""

from __future__ import annotations

from dataclasses import dataclass

from rlhp.store import Store

_ENV_ID = "env_id"
_LABELS_BUDGET = "labels_budget"
_ENV_STEPS = "env_steps"
_POOL_READY = "pool_ready"
_POLICY_DONE = "policy_done"
_LABELS_DUE = "labels_due"
_SERVER_PORT = "server_port"
_HEARTBEAT = "heartbeat_"  # + the worker's name
_HEARTBEAT_MONOTONIC = "heartbeat_monotonic_"  # + the worker's name


@dataclass(frozen=True)
class RunInfo:
    """Written once, when the run starts."""

    env_id: str
    labels_budget: int


@dataclass(frozen=True)
class PolicyProgress:
    """Where the policy is.

    Attributes:
        env_steps: env steps taken so far.
        pool_ready: the random policy's first segments are stored, so asking may begin.
        policy_done: the policy has taken its last step; the rest of the label budget is due.
    """

    env_steps: int = 0
    pool_ready: bool = False
    policy_done: bool = False


class Notices:
    """Typed reads and writes of the progress records of one store."""

    def __init__(self, store: Store) -> None:
        self.store = store

    def write_info(self, info: RunInfo) -> None:
        self.store.set_meta(_ENV_ID, info.env_id)
        self.store.set_meta(_LABELS_BUDGET, info.labels_budget)

    def info(self) -> RunInfo | None:
        env_id = self.store.get_meta(_ENV_ID)
        if env_id is None:
            return None
        return RunInfo(
            env_id=str(env_id), labels_budget=int(self.store.get_meta(_LABELS_BUDGET, 0))
        )

    def report_steps(self, env_steps: int) -> None:
        self.store.set_meta(_ENV_STEPS, int(env_steps))

    def report_pool_ready(self) -> None:
        self.store.set_meta(_POOL_READY, True)

    def report_policy_done(self) -> None:
        self.store.set_meta(_POLICY_DONE, True)

    def policy(self) -> PolicyProgress:
        return PolicyProgress(
            env_steps=int(self.store.get_meta(_ENV_STEPS, 0)),
            pool_ready=bool(self.store.get_meta(_POOL_READY, False)),
            policy_done=bool(self.store.get_meta(_POLICY_DONE, False)),
        )

    def report_labels_due(self, due: int) -> None:
        self.store.set_meta(_LABELS_DUE, int(due))

    def labels_due(self) -> int | None:
        due = self.store.get_meta(_LABELS_DUE)
        return None if due is None else int(due)

    def report_server_port(self, port: int | None) -> None:
        self.store.set_meta(_SERVER_PORT, port)

    def server_port(self) -> int | None:
        port = self.store.get_meta(_SERVER_PORT)
        return None if port is None else int(port)

    def report_heartbeat(self, worker: str, at: float, monotonic: float | None = None) -> None:
        """``worker`` is alive at time ``at`` (``time.time()``, for people) and ``monotonic``
        (``time.monotonic()``, this machine's clock that neither steps nor counts a suspend:
        what the run's watcher compares)."""
        self.store.set_meta(_HEARTBEAT + worker, float(at))
        if monotonic is not None:
            self.store.set_meta(_HEARTBEAT_MONOTONIC + worker, float(monotonic))

    def heartbeat(self, worker: str) -> float | None:
        """The wall time of ``worker``'s newest heartbeat."""
        at = self.store.get_meta(_HEARTBEAT + worker)
        return None if at is None else float(at)

    def heartbeat_monotonic(self, worker: str) -> float | None:
        """The monotonic time of ``worker``'s newest heartbeat (this machine's clock)."""
        at = self.store.get_meta(_HEARTBEAT_MONOTONIC + worker)
        return None if at is None else float(at)
