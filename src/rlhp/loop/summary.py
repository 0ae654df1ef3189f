"""The summary of a finished run (``summary.json``)."""

from __future__ import annotations

import platform
from typing import Any

import numpy as np

from rlhp.config import TrainConfig
from rlhp.loop.checkpoints import RunState
from rlhp.reward.fitting import RewardFitter, reward_true_correlation
from rlhp.store import Store


def _none_if_nan(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def machine_info() -> dict[str, str]:
    """Where the run ran: a ``--sync`` run is the same for a seed on one machine and software
    stack, and another CPU's float kernels can give another run (docs/results.md)."""
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(
                (ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu
            )
    except OSError:
        pass
    return {
        "cpu": cpu,
        "torch": torch.__version__,
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "python": platform.python_version(),
    }


def build_summary(
    cfg: TrainConfig,
    state: RunState,
    returns: np.ndarray,
    random_returns: np.ndarray,
    wall: float,
    store: Store,
    fitter: RewardFitter | None,
    relabel_seconds: list[float] | None = None,
) -> dict[str, Any]:
    """Everything a reader of the run wants first; ``fitter`` is ``None`` on the true reward;
    ``relabel_seconds`` the wall time of each replay-buffer relabel (``--relabel-replay``)."""
    learned = cfg.reward == "learned"
    policy_seconds = state.policy_seconds or 0.0
    summary: dict[str, Any] = {
        "mode": "sync" if cfg.sync or not learned else "async",
        "env": cfg.env_id,
        "algo": cfg.algo,
        "reward": cfg.reward,
        "seed": cfg.seed,
        "teacher": cfg.teacher if learned else None,
        "selection": cfg.selection if learned else None,
        "ablation": cfg.ablation,
        "method": cfg.method,
        "pretrain_steps": cfg.pretrain_steps,
        "demos": cfg.demos,
        "labels_budget": cfg.labels if learned else 0,
        "env_steps": state.env_steps,
        "steps_budget": cfg.steps,
        "labels_used": store.count_labels() if learned else 0,
        "true_return": float(returns.mean()),
        "true_return_std": float(returns.std()),
        "random_return": float(random_returns.mean()),
        "wall_seconds": round(wall, 2),
        "eval_seconds": round(state.eval_seconds, 2),
        # Time from the start to the policy's last step, evaluations left out.
        "policy_seconds": round(policy_seconds, 2),
        # Training throughput: env steps over policy_seconds. The wait for the last labels
        # and fit after the last step is in wall_seconds, not here.
        "env_steps_per_second": round(state.env_steps / max(policy_seconds, 1e-9), 1),
        "reward_val_accuracy": None,
        "reward_true_correlation": None,
        "machine": machine_info(),
    }
    if relabel_seconds:
        summary["relabels"] = len(relabel_seconds)
        summary["relabel_seconds_mean"] = round(float(np.mean(relabel_seconds)), 4)
        summary["relabel_seconds_total"] = round(float(np.sum(relabel_seconds)), 2)
    if fitter is not None:
        model = fitter.model
        data = fitter.dataset()
        if data is not None:
            summary["reward_val_accuracy"] = _none_if_nan(
                model.accuracy(data, np.flatnonzero(data.is_val))
            )
        used = fitter.labelled_segment_ids()
        held_out = [s for s in store.recent_segments(cfg.pool_size) if s.id not in used]
        summary["reward_true_correlation"] = _none_if_nan(
            reward_true_correlation(model, held_out[-500:])
        )
        latest = store.latest_model()
        summary["reward_model_version"] = latest["version"] if latest else None
    return summary
