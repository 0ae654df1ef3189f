"""rlhp: deep reinforcement learning from human preferences (Christiano et al. 2017).

From Python, what a run learned: ``rlhp.load(RUN_DIR)`` (its agent, normaliser and reward model)
and ``rlhp.LearnedReward(env, RUN_DIR)`` (its r̂ as a Gymnasium wrapper); see :mod:`rlhp.readers.api`.
They are imported on first use, so ``import rlhp`` stays cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"
__all__ = ["LearnedReward", "LoadedRun", "__version__", "load"]

if TYPE_CHECKING:
    from rlhp.readers.api import LearnedReward, LoadedRun, load

_LAZY = {"load", "LearnedReward", "LoadedRun"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from rlhp.readers import api

        return getattr(api, name)
    raise AttributeError(f"module 'rlhp' has no attribute {name!r}")
