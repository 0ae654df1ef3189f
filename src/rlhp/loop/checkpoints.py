"""Checkpoints: the run state, the agent, its normaliser and the reward model, written whole.

A checkpoint is a directory ``checkpoints/step-NNNNNNNNNN``. It is written under a temporary name,
every file and the directory fsynced, then renamed into place and the parent fsynced (so it is on
disk, not only in the page cache, when a power loss comes), and named in ``checkpoints/LATEST``.
Its ``MANIFEST.json``, written last, lists each file's size and SHA-256. The last two checkpoints
are kept: a resume takes the newest one that reads back whole and falls back to the one before
if the newest is truncated or missing a file (and says so).

The agent, its normaliser and its replay buffer are saved as tensors, arrays and JSON
(:mod:`rlhp.loop.saving`), so that opening a run directory someone else wrote runs none of their
code. Checkpoints written before that hold SB3's pickle files (``policy.zip``,
``vecnormalize.pkl``, ``replay_buffer.pkl``); they load only when the caller says it trusts the
directory (``--trust``, ``rlhp.load(..., trust=True)``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import sys
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from rlhp.agents.factory import algo_class
from rlhp.core.durable import atomic_write_text, fsync_dir, fsync_tree
from rlhp.core.errors import RlhpError
from rlhp.loop import saving
from rlhp.reward import RewardModel
from rlhp.store.rundir import RunDir


@dataclass
class RunState:
    """Where a run is: what a checkpoint holds besides the agent and the reward model.

    Attributes:
        env_steps: env steps taken.
        initial_done: the random policy's labels are in and the reward model pre-trained.
        pretrain_done: the unsupervised pre-training (``--pretrain-steps``) is over.
        next_round: env step of the next asking-and-fitting round (``--sync``).
        next_eval, next_checkpoint: env steps of the next evaluation and checkpoint.
        wall_seconds: wall time of the run so far, over all its sessions.
        eval_seconds: of which spent evaluating.
        evals: evaluations done (each gets its own seeds).
        policy_seconds: wall time to the policy's last step, evaluations left out (once done).
        torch_rng: torch's global generator state (the policy's sampling).
        query_rng: the query maker's generator state (``--sync``).
    """

    env_steps: int = 0
    initial_done: bool = False
    pretrain_done: bool = False
    next_round: int = 0
    next_eval: int = 0
    next_checkpoint: int = 0
    wall_seconds: float = 0.0
    eval_seconds: float = 0.0
    evals: int = 0
    policy_seconds: float | None = None
    torch_rng: list[int] | None = None
    query_rng: dict[str, Any] | None = None

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> RunState:
        """Read a state written by this or an earlier rlhp (unknown keys are ignored)."""
        data = json.loads(text)
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class UnreadableCheckpoint(Exception):
    """A checkpoint that does not read back whole (the reason is the message)."""


class Checkpoints:
    """Writes and finds the checkpoints of one run directory."""

    AGENT = saving.AGENT
    NORMALIZER = saving.NORMALIZER
    REPLAY = saving.REPLAY
    # What earlier rlhp wrote instead (SB3's pickles): read only when trusted.
    POLICY = "policy.zip"
    PICKLED_REPLAY = "replay_buffer.pkl"
    PICKLED_NORMALIZER = "vecnormalize.pkl"
    REWARD = "reward.pt"
    STATE = "state.json"

    MANIFEST = "MANIFEST.json"
    # The last two are kept: if the newest does not read back, the one before still does.
    KEEP = 2

    def __init__(self, rundir: RunDir) -> None:
        self.root = rundir.checkpoints

    def save(
        self,
        state: RunState,
        agent: BaseAlgorithm,
        train_env: VecEnv,
        model: RewardModel | None,
    ) -> Path:
        """Write a complete, durable checkpoint at ``state.env_steps``; keep the last two."""
        self.root.mkdir(exist_ok=True)
        name = f"step-{state.env_steps:010d}"
        final, tmp, old = (self.root / n for n in (name, name + ".tmp", name + ".old"))
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        saving.save_agent(agent, tmp)
        if isinstance(agent, OffPolicyAlgorithm) and agent.replay_buffer is not None:
            # SAC's replay buffer is part of its state: a resume without it starts from empty.
            saving.save_replay(agent.replay_buffer, tmp)
        if isinstance(train_env, VecNormalize):
            saving.save_normalizer(train_env, tmp)
        if model is not None:
            model.save(tmp / self.REWARD)
        (tmp / self.STATE).write_text(state.to_json())
        manifest = {
            f.name: {"size": f.stat().st_size, "sha256": _sha256(f)} for f in sorted(tmp.iterdir())
        }
        (tmp / self.MANIFEST).write_text(json.dumps(manifest, indent=1))
        fsync_tree(tmp)
        if final.exists():
            # A checkpoint of the same step (a resumed run that saves again): move it aside
            # rather than delete it first, so one of the two is on disk at every moment.
            shutil.rmtree(old, ignore_errors=True)
            os.replace(final, old)
        os.replace(tmp, final)
        fsync_dir(self.root)
        atomic_write_text(self.root / "LATEST", name)
        shutil.rmtree(old, ignore_errors=True)
        keep = self._names()[: self.KEEP]
        for stale in self.root.iterdir():
            if stale.is_dir() and stale.name not in keep:
                shutil.rmtree(stale, ignore_errors=True)
        return final

    def _names(self) -> list[str]:
        """Complete checkpoint directories, newest first (LATEST's first if it names one)."""
        names = sorted(
            (p.name for p in self.root.iterdir() if p.is_dir() and p.suffix == ""), reverse=True
        )
        pointer = self.root / "LATEST"
        if pointer.exists():
            latest = pointer.read_text().strip()
            if latest in names:
                names.remove(latest)
                names.insert(0, latest)
        return names

    def newest(self) -> Path | None:
        """The newest checkpoint directory, read back or not (``None`` if there is none)."""
        names = self._names() if self.root.is_dir() else []
        return self.root / names[0] if names else None

    def latest(self) -> Path | None:
        """The newest checkpoint that reads back whole (``None`` if there is none).

        Says on stderr which one a resume goes on from, and why it passed over a newer one.
        """
        if not self.root.is_dir():
            return None
        for name in self._names():
            ckpt = self.root / name
            try:
                self.verify(ckpt)
            except UnreadableCheckpoint as exc:
                # Set aside, so that keeping the newest two at the next save keeps two that
                # read back, not this one in place of the good one resumed from.
                aside = ckpt.with_name(name + ".unreadable")
                with contextlib.suppress(OSError):
                    shutil.rmtree(aside, ignore_errors=True)
                    os.replace(ckpt, aside)
                print(
                    f"rlhp: checkpoint {name} is unreadable ({exc}); skipping it",
                    file=sys.stderr,
                )
                continue
            print(f"rlhp: resuming from checkpoint {name}", file=sys.stderr)
            return ckpt
        return None

    def verify(self, ckpt: Path) -> None:
        """Raise :class:`UnreadableCheckpoint` unless ``ckpt`` reads back as it was written."""
        manifest_path = ckpt / self.MANIFEST
        try:
            if manifest_path.exists():
                manifest = json.loads(manifest_path.read_text())
                for file, meta in manifest.items():
                    path = ckpt / file
                    if not path.exists():
                        raise UnreadableCheckpoint(f"{file} is missing")
                    if path.stat().st_size != meta["size"]:
                        raise UnreadableCheckpoint(
                            f"{file} has {path.stat().st_size} bytes, {meta['size']} were written"
                        )
                    if _sha256(path) != meta["sha256"]:
                        raise UnreadableCheckpoint(f"{file} does not match its checksum")
            elif not zipfile.is_zipfile(ckpt / self.POLICY):  # written before manifests were
                raise UnreadableCheckpoint(f"{self.POLICY} is missing or not a zip file")
            self.state(ckpt)
        except UnreadableCheckpoint:
            raise
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UnreadableCheckpoint(f"{type(exc).__name__}: {exc}") from exc

    def state(self, ckpt: Path) -> RunState:
        return RunState.from_json((ckpt / self.STATE).read_text())

    # -- reading a checkpoint back ------------------------------------------------------------

    @classmethod
    def pickled(cls, ckpt: Path) -> bool:
        """Whether ``ckpt`` was written by an earlier rlhp, in SB3's pickle files."""
        return not (ckpt / cls.AGENT).exists() and (ckpt / cls.POLICY).exists()

    @classmethod
    def check_trusted(cls, ckpt: Path, trust: bool) -> None:
        if not trust:
            raise UntrustedCheckpoint(
                f"checkpoint {ckpt} was written by an earlier rlhp as pickle files "
                f"({cls.POLICY}), and loading a pickle runs any code its writer put in it; "
                "if you trust where this run directory came from, add --trust "
                "(from Python: trust=True)"
            )

    @classmethod
    def normalizer(cls, ckpt: Path, venv: VecEnv, trust: bool = False) -> VecNormalize | None:
        """The observation normaliser saved in ``ckpt``, on ``venv`` (``None`` if it has none)."""
        if cls.pickled(ckpt):
            if not (ckpt / cls.PICKLED_NORMALIZER).exists():
                return None
            cls.check_trusted(ckpt, trust)
            return VecNormalize.load(str(ckpt / cls.PICKLED_NORMALIZER), venv)
        if not (ckpt / cls.NORMALIZER).exists():
            return None
        try:
            return saving.load_normalizer(ckpt, venv)
        except saving.UnfitFile as exc:
            raise RlhpError(f"checkpoint {ckpt}: {exc}") from exc

    @classmethod
    def agent(
        cls,
        ckpt: Path,
        algo: str,
        build: Callable[[], BaseAlgorithm],
        trust: bool = False,
        replay: bool = True,
        **load_kwargs: Any,
    ) -> BaseAlgorithm:
        """The agent saved in ``ckpt``: ``build()`` makes it as the run's config says, and the
        saved networks, optimisers, counters and (with ``replay``) replay buffer go into it.

        ``load_kwargs`` (``env``, ``device``, ...) are for a checkpoint in SB3's pickle files,
        which SB3 loads itself.
        """
        if cls.pickled(ckpt):
            cls.check_trusted(ckpt, trust)
            agent = algo_class(algo).load(ckpt / cls.POLICY, **load_kwargs)
            pickled = ckpt / cls.PICKLED_REPLAY
            if replay and pickled.exists() and isinstance(agent, OffPolicyAlgorithm):
                agent.load_replay_buffer(pickled)
            return agent
        agent = build()
        try:
            saving.load_agent(agent, ckpt)
            if replay and isinstance(agent, OffPolicyAlgorithm) and (ckpt / cls.REPLAY).exists():
                assert agent.replay_buffer is not None
                saving.load_replay(agent.replay_buffer, ckpt)
        except saving.UnfitFile as exc:
            raise RlhpError(f"checkpoint {ckpt}: {exc}") from exc
        return agent


class UntrustedCheckpoint(RlhpError):
    """A checkpoint in pickle files, opened without saying that its writer is trusted."""
