"""What the benchmark scripts share: running one `rlhp train` while sampling its memory."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import psutil


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def write_result(path: Path | None, result: dict[str, Any]) -> None:
    """Write a benchmark's result as indented JSON to ``path`` (its folder made), if one is given."""
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")


def rss_mb(proc: psutil.Process) -> float:
    """Resident memory of a process and all its children (the run's workers), in MiB."""
    total = 0
    try:
        for p in [proc, *proc.children(recursive=True)]:
            with contextlib.suppress(psutil.NoSuchProcess):
                total += p.memory_info().rss
    except psutil.NoSuchProcess:
        return 0.0
    return total / 2**20


def store_mb(run_dir: Path) -> float:
    """Size of a run's store on disk (the database and its write-ahead log), in MiB."""
    total = 0
    for name in ("rlhp.sqlite", "rlhp.sqlite-wal"):
        with contextlib.suppress(FileNotFoundError):
            total += (run_dir / name).stat().st_size
    return total / 2**20


@dataclass
class TrainResult:
    summary: dict
    rss: list[tuple[float, float]] = field(default_factory=list)  # (seconds, MiB)
    store: list[tuple[float, float]] = field(default_factory=list)  # (seconds, MiB on disk)

    def rss_tenths(self) -> tuple[float | None, float | None]:
        """Peak memory in the first and in the last tenth of the run."""
        if not self.rss:
            return None, None
        tenth = max(1, len(self.rss) // 10)
        return max(m for _, m in self.rss[:tenth]), max(m for _, m in self.rss[-tenth:])


def train(
    args: list[str], run_dir: Path, sample_seconds: float = 2.0, env: dict | None = None
) -> TrainResult:
    """Run ``rlhp train ARGS --run-dir RUN_DIR`` (reusing a finished run) and sample its RSS.

    ``env``: variables to set for the run, on top of this process's environment.
    """
    summary_path = run_dir / "summary.json"
    samples: list[tuple[float, float]] = []
    sizes: list[tuple[float, float]] = []
    if not summary_path.exists():
        cmd = [sys.executable, "-m", "rlhp.cli", "train", *args, "--run-dir", str(run_dir)]
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        log_path = run_dir.with_suffix(".log")
        started = time.time()
        with open(log_path, "w") as log:
            proc = subprocess.Popen(
                [*cmd, "--no-progress"],
                stdout=log,
                stderr=subprocess.STDOUT,
                env={**os.environ, **(env or {})},
            )
            ps = psutil.Process(proc.pid)
            while proc.poll() is None:
                now = round(time.time() - started, 1)
                samples.append((now, round(rss_mb(ps), 1)))
                sizes.append((now, round(store_mb(run_dir), 2)))
                time.sleep(sample_seconds)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed; see {log_path}")
        (run_dir / "rss.json").write_text(json.dumps(samples))
        (run_dir / "store-size.json").write_text(json.dumps(sizes))
    else:
        if (run_dir / "rss.json").exists():
            samples = [tuple(s) for s in json.loads((run_dir / "rss.json").read_text())]
        if (run_dir / "store-size.json").exists():
            sizes = [tuple(s) for s in json.loads((run_dir / "store-size.json").read_text())]
    return TrainResult(json.loads(summary_path.read_text()), samples, sizes)


def evaluating_callback(
    preset: Any,
    policy: Callable[[Any], Any],
    episodes: int,
    seed: int,
    every: int,
    curve: list[dict[str, float]],
    start_step: int = 0,
    first_index: int = 0,
) -> Any:
    """A Stable-Baselines3 callback that evaluates ``policy`` every ``every`` env steps.

    Each evaluation plays ``episodes`` games of ``preset`` on the true reward, seeded as a run's
    evaluation of the same number is (:func:`rlhp.core.rng.eval_seed`), prints one line and
    appends ``{env_steps, true_return_mean, true_return_std, wall_seconds}`` to ``curve``. An
    agent that goes on from ``start_step`` (a loaded checkpoint's) is first evaluated at
    ``start_step + every``, its evaluations numbered on from ``first_index``; the callback's
    ``record(step)`` evaluates at once (the loaded policy, before it learns).
    """
    import numpy as np
    from stable_baselines3.common.callbacks import BaseCallback

    from rlhp.core.rng import eval_seed
    from rlhp.loop.evaluation import evaluate

    started = time.perf_counter()

    class Evaluate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = start_step + every

        def record(self, step: int) -> None:
            index = first_index + len(curve)
            returns = evaluate(preset, policy, episodes, eval_seed(seed, index))
            row = {
                "env_steps": step,
                "true_return_mean": float(np.mean(returns)),
                "true_return_std": float(np.std(returns)),
                "wall_seconds": round(time.perf_counter() - started, 1),
            }
            curve.append(row)
            print(f"{step:>9,}  true return {row['true_return_mean']:9.1f}", flush=True)

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.record(self.num_timesteps)
                self.next += every
            return True

    return Evaluate()


def learned_reward_venv(preset: Any, run_dir: Path, reward_path: Path) -> Any:
    """``preset.n_envs`` copies of the run's env paid one saved r̂, held fixed, in a DummyVecEnv.

    Each env is ``Monitor(rlhp.LearnedReward(...))``: the agent sees r̂, ``info`` keeps the true
    reward, and SB3's episode statistics count r̂.
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rlhp.readers.api import LearnedReward

    def make() -> Any:
        return Monitor(LearnedReward(preset.make_env(), run_dir, reward_path))

    return DummyVecEnv([make] * preset.n_envs)


def serve_label(run_dir: Path, token: str) -> tuple[subprocess.Popen, int]:
    """``rlhp label RUN_DIR`` on a free port with ``token`` (given in RLHP_TOKEN, as a user
    would); the process and the port it printed."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", "label", str(run_dir), "--port", "0"],
        stdout=subprocess.PIPE, text=True, env={**os.environ, "RLHP_TOKEN": token},
    )  # fmt: skip
    line = proc.stdout.readline() if proc.stdout else ""
    found = re.search(r"http://[^/]+:(\d+)/", line)
    if found is None:
        proc.kill()
        raise SystemExit(f"rlhp label did not print its address: {line!r}")
    return proc, int(found.group(1))
