"""rlhp: deep reinforcement learning from human preferences (Christiano et al. 2017).

From Python, what a run learned: ``rlhp.load(RUN_DIR)`` (its agent, normaliser and reward model)
and ``rlhp.LearnedReward(env, RUN_DIR)`` (its r̂ as a Gymnasium wrapper); see :mod:`rlhp.readers.api`.
They are imported on first use, so ``import rlhp`` stays cheap.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
from types import ModuleType
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"
__all__ = ["LearnedReward", "LoadedRun", "__version__", "load"]

if TYPE_CHECKING:
    from rlhp.readers.api import LearnedReward, LoadedRun, load

_LAZY = {"load", "LearnedReward", "LoadedRun"}

# SDL (pygame: the renderer of Gymnasium's classic-control and Box2D envs) takes SIGINT and
# SIGTERM for itself when it starts, unless told not to: a process that had rendered one
# Pendulum clip then ignored SIGTERM for ever. Every rlhp process stops on SIGTERM, so SDL is
# told not to, in this process and the workers it starts.
os.environ.setdefault("SDL_NO_SIGNAL_HANDLERS", "1")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from rlhp.readers import api

        return getattr(api, name)
    raise AttributeError(f"module 'rlhp' has no attribute {name!r}")


# Modules that moved when rlhp took its layered folders. Saved runs name some by their old paths:
# SB3 pickles a CNN policy's features-extractor class into policy.zip (rlhp.policies), and
# VecNormalize the fixed statistics of demonstrations (rlhp.demos). An old name imports the
# module that is there now, so that those runs still load and resume.
_MOVED = {
    "rlhp.errors": "rlhp.core.errors",
    "rlhp.segments": "rlhp.core.segments",
    "rlhp.durable": "rlhp.core.durable",
    "rlhp.rundir": "rlhp.store.rundir",
    "rlhp.progress": "rlhp.store.notices",
    "rlhp.presets": "rlhp.envs.presets",
    "rlhp.pixels": "rlhp.envs.pixels",
    "rlhp.zoo": "rlhp.envs.zoo",
    "rlhp.reward_wrapper": "rlhp.envs.reward_wrapper",
    "rlhp.policies": "rlhp.agents.policies",
    "rlhp.exploration": "rlhp.agents.exploration",
    "rlhp.teachers": "rlhp.feedback.teachers",
    "rlhp.selection": "rlhp.feedback.selection",
    "rlhp.schedule": "rlhp.feedback.schedule",
    "rlhp.queries": "rlhp.feedback.queries",
    "rlhp.asking": "rlhp.feedback.asking",
    "rlhp.demos": "rlhp.feedback.demos",
    "rlhp.reliability": "rlhp.reward.reliability",
    "rlhp.fitting": "rlhp.reward.fitting",
    "rlhp.consumers": "rlhp.loop.consumers",
    "rlhp.checkpoints": "rlhp.loop.checkpoints",
    "rlhp.evaluation": "rlhp.loop.evaluation",
}


class _Alias(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return importlib.import_module(self.target)

    def exec_module(self, module: ModuleType) -> None:
        return None


class _MovedModules(importlib.abc.MetaPathFinder):
    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        moved = _MOVED.get(name)
        return None if moved is None else importlib.util.spec_from_loader(name, _Alias(moved))


sys.meta_path.append(_MovedModules())
