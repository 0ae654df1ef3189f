"""Checkpoints: the run state, the agent, its normaliser and the reward model, written whole.

A checkpoint is a directory ``checkpoints/step-NNNNNNNNNN`` written under a temporary name and
renamed into place, then named in ``checkpoints/LATEST`` (an atomic replace), so a crash at any
moment leaves the previous checkpoint or the new one, never half of one.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from rlhp.reward import RewardModel
from rlhp.rundir import RunDir


@dataclass
class RunState:
    """Where a run is: what a checkpoint holds besides the agent and the reward model.

    Attributes:
        env_steps: env steps taken.
        initial_done: the random policy's labels are in and the reward model pre-trained.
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


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Checkpoints:
    """Writes and finds the checkpoints of one run directory."""

    POLICY = "policy.zip"
    REPLAY = "replay_buffer.pkl"
    NORMALIZER = "vecnormalize.pkl"
    REWARD = "reward.pt"
    STATE = "state.json"

    def __init__(self, rundir: RunDir) -> None:
        self.root = rundir.checkpoints

    def save(
        self,
        state: RunState,
        agent: BaseAlgorithm,
        train_env: VecEnv,
        model: RewardModel | None,
    ) -> Path:
        """Write a complete checkpoint at ``state.env_steps``; older ones are removed."""
        self.root.mkdir(exist_ok=True)
        name = f"step-{state.env_steps:010d}"
        final, tmp = self.root / name, self.root / (name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        agent.save(tmp / self.POLICY)
        if isinstance(agent, OffPolicyAlgorithm):
            # SAC's replay buffer is part of its state: a resume without it starts from empty.
            agent.save_replay_buffer(tmp / self.REPLAY)
        if isinstance(train_env, VecNormalize):
            train_env.save(str(tmp / self.NORMALIZER))
        if model is not None:
            model.save(tmp / self.REWARD)
        (tmp / self.STATE).write_text(state.to_json())
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        _atomic_write(self.root / "LATEST", name)
        for old in self.root.iterdir():
            if old.is_dir() and old.name != name:
                shutil.rmtree(old, ignore_errors=True)
        return final

    def latest(self) -> Path | None:
        pointer = self.root / "LATEST"
        if not pointer.exists():
            return None
        return self.root / pointer.read_text().strip()

    def state(self, ckpt: Path) -> RunState:
        return RunState.from_json((ckpt / self.STATE).read_text())
