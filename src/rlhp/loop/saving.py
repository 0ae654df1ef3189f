"""The agent, its normaliser and its replay buffer, saved in forms that load without running code.

SB3's own ``save`` pickles (``policy.zip`` holds cloudpickled entries, ``VecNormalize.save`` and
``save_replay_buffer`` are pickle files), and unpickling a file runs whatever code its writer put
in it. A checkpoint written here holds only:

* ``agent.pt``: the networks' and optimisers' state dicts and the algorithm's few tensors (SAC's
  entropy coefficient), read back with ``torch.load(weights_only=True)``, which builds tensors,
  numbers, strings, lists and dicts and refuses anything else;
* ``agent.json``: the counters that say how far the agent is (env steps, updates, episodes);
* ``normalizer.json`` and ``normalizer.npz``: the observation normaliser's settings and its
  running statistics (NumPy arrays, read with ``allow_pickle=False``);
* ``replay.json`` and ``replay.npz``: an off-policy agent's replay buffer, likewise.

Loading builds the agent from the run's config (as a fresh run does) and puts these values into
it, checking each against the shapes that agent has: a file from elsewhere that does not fit is
refused with the reason, never half-applied.
"""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.save_util import recursive_getattr, recursive_setattr
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from rlhp.core.durable import atomic_write_text
from rlhp.feedback.demos import FixedStats

AGENT = "agent.pt"
AGENT_STATE = "agent.json"
NORMALIZER = "normalizer.json"
NORMALIZER_STATS = "normalizer.npz"
REPLAY = "replay.json"
REPLAY_ARRAYS = "replay.npz"

# How far the agent is: what SB3's own save keeps besides the networks, less what the run's
# config rebuilds (hyperparameters, spaces, schedules) and what a resume resets (the last
# observations: the env starts a fresh episode).
_COUNTERS: dict[str, type] = {
    "num_timesteps": int,
    "_total_timesteps": int,
    "_num_timesteps_at_start": int,
    "_n_updates": int,
    "_episode_num": int,
    "_current_progress_remaining": float,
}


class UnfitFile(ValueError):
    """A saved agent, normaliser or buffer that does not fit the run's own (the reason)."""


# -- the agent -------------------------------------------------------------------------------


def save_agent(agent: BaseAlgorithm, folder: Path) -> None:
    """Write ``agent.pt`` and ``agent.json`` for ``agent`` into ``folder``."""
    _, variables = agent._get_torch_save_params()
    tensors = {name: recursive_getattr(agent, name) for name in variables}
    torch.save(
        {
            "params": agent.get_parameters(),
            "variables": {k: v.detach().cpu() for k, v in tensors.items() if v is not None},
        },
        folder / AGENT,
    )
    counters = {name: getattr(agent, name) for name in _COUNTERS if hasattr(agent, name)}
    counters["algo"] = type(agent).__name__
    atomic_write_text(folder / AGENT_STATE, json.dumps(counters, indent=1))


def load_agent(agent: BaseAlgorithm, folder: Path) -> None:
    """Put the saved networks, optimisers and counters into ``agent`` (built from the config).

    Raises:
        UnfitFile: the files do not read, are of another algorithm, or do not fit its networks.
    """
    counters = _json_object(folder / AGENT_STATE)
    if counters.get("algo") != type(agent).__name__:
        raise UnfitFile(
            f"{AGENT_STATE} is of a {counters.get('algo')!r} agent, this run's is "
            f"{type(agent).__name__}"
        )
    checked: dict[str, Any] = {}
    for name, kind in _COUNTERS.items():
        if name not in counters:
            continue
        value = counters[name]
        if not _is_number(value, kind) or value < 0:
            raise UnfitFile(f"{AGENT_STATE}: {name} must be a number >= 0, not {value!r}")
        checked[name] = kind(value)
    try:
        saved = torch.load(folder / AGENT, map_location=agent.device, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError) as exc:
        raise UnfitFile(f"{AGENT} does not read as tensors: {exc}") from exc
    if not isinstance(saved, dict) or not isinstance(saved.get("params"), dict):
        raise UnfitFile(f"{AGENT} does not hold the agent's parameters")
    _, variables = agent._get_torch_save_params()
    given = saved.get("variables", {})
    if not isinstance(given, dict) or set(given) - set(variables):
        raise UnfitFile(f"{AGENT}: unexpected tensors {sorted(set(given) - set(variables))}")
    for name, value in given.items():
        own = recursive_getattr(agent, name)
        if not isinstance(value, torch.Tensor) or own is None or value.shape != own.shape:
            raise UnfitFile(f"{AGENT}: {name} does not fit this agent's")
    try:
        agent.set_parameters(saved["params"], exact_match=True, device=agent.device)
    except (ValueError, RuntimeError, KeyError, TypeError) as exc:
        raise UnfitFile(f"{AGENT} does not fit this run's networks: {_first_line(exc)}") from exc
    for name, value in given.items():
        recursive_setattr(agent, f"{name}.data", value.to(agent.device))
    for name, value in checked.items():
        setattr(agent, name, value)


# -- the observation normaliser --------------------------------------------------------------


def save_normalizer(normalizer: VecNormalize, folder: Path) -> None:
    """Write the normaliser's settings (JSON) and running statistics (``.npz``)."""
    settings = {
        "norm_obs": bool(normalizer.norm_obs),
        "norm_reward": bool(normalizer.norm_reward),
        "clip_obs": float(normalizer.clip_obs),
        "clip_reward": float(normalizer.clip_reward),
        "gamma": float(normalizer.gamma),
        "epsilon": float(normalizer.epsilon),
        "training": bool(normalizer.training),
        "norm_obs_keys": list(normalizer.norm_obs_keys) if normalizer.norm_obs_keys else None,
        "fixed_obs": isinstance(getattr(normalizer, "obs_rms", None), FixedStats),
    }
    arrays: dict[str, Any] = {"returns": np.asarray(normalizer.returns)}
    for prefix, stats in _named_stats(normalizer):
        _put_stats(arrays, prefix, stats)
    atomic_write_text(folder / NORMALIZER, json.dumps(settings, indent=1))
    with open(folder / NORMALIZER_STATS, "wb") as fh:
        np.savez(fh, **arrays)


def load_normalizer(folder: Path, venv: VecEnv) -> VecNormalize:
    """A ``VecNormalize`` on ``venv`` with the saved settings and statistics.

    Raises:
        UnfitFile: the files do not read, or their statistics do not fit ``venv``'s observations.
    """
    settings = _json_object(folder / NORMALIZER)
    flags = ("norm_obs", "norm_reward", "training", "fixed_obs")
    numbers = ("clip_obs", "clip_reward", "gamma", "epsilon")
    for name in flags:
        if not isinstance(settings.get(name), bool):
            raise UnfitFile(f"{NORMALIZER}: {name} must be true or false")
    for name in numbers:
        if not _is_number(settings.get(name), float) or settings[name] < 0:
            raise UnfitFile(f"{NORMALIZER}: {name} must be a number >= 0")
    keys = settings.get("norm_obs_keys")
    if keys is not None and not (isinstance(keys, list) and all(isinstance(k, str) for k in keys)):
        raise UnfitFile(f"{NORMALIZER}: norm_obs_keys must be a list of names")
    normalizer = VecNormalize(
        venv,
        training=settings["training"],
        norm_obs=settings["norm_obs"],
        norm_reward=settings["norm_reward"],
        clip_obs=settings["clip_obs"],
        clip_reward=settings["clip_reward"],
        gamma=settings["gamma"],
        epsilon=settings["epsilon"],
        norm_obs_keys=keys,
    )
    arrays = _npz(folder / NORMALIZER_STATS)
    for prefix, stats in _named_stats(normalizer):
        _take_stats(arrays, prefix, stats)
    rms: Any = getattr(normalizer, "obs_rms", None)
    if settings["fixed_obs"] and isinstance(rms, RunningMeanStd):
        normalizer.obs_rms = FixedStats.of(rms)  # type: ignore[assignment]
    returns = arrays.get("returns")
    if returns is None or returns.ndim != 1 or returns.dtype.kind != "f":
        raise UnfitFile(f"{NORMALIZER_STATS}: returns must be a 1-D array of numbers")
    # Each env's discounted return so far: a resume on as many envs takes them back; an
    # evaluation or a reader on another number of envs starts from 0 (they only scale rewards).
    if returns.shape == normalizer.returns.shape:
        normalizer.returns = returns.astype(normalizer.returns.dtype)
    return normalizer


def _named_stats(normalizer: VecNormalize) -> list[tuple[str, RunningMeanStd]]:
    """The normaliser's running statistics by the names they are saved under."""
    named = [("ret", normalizer.ret_rms)]
    obs_rms = getattr(normalizer, "obs_rms", None)  # none where only rewards are normalised
    if isinstance(obs_rms, dict):
        named += [(f"obs.{key}", stats) for key, stats in obs_rms.items()]
    elif obs_rms is not None:
        named.append(("obs", obs_rms))
    return named


def _put_stats(arrays: dict[str, np.ndarray], prefix: str, stats: RunningMeanStd) -> None:
    arrays[f"{prefix}.mean"] = np.asarray(stats.mean)
    arrays[f"{prefix}.var"] = np.asarray(stats.var)
    arrays[f"{prefix}.count"] = np.asarray(stats.count, dtype=np.float64)


def _take_stats(arrays: dict[str, np.ndarray], prefix: str, stats: RunningMeanStd) -> None:
    try:
        mean, var, count = (arrays[f"{prefix}.{part}"] for part in ("mean", "var", "count"))
    except KeyError as exc:
        raise UnfitFile(f"{NORMALIZER_STATS} has no {exc.args[0]}") from None
    shape = np.shape(stats.mean)
    if mean.shape != shape or var.shape != shape or count.shape != ():
        raise UnfitFile(
            f"{NORMALIZER_STATS}: {prefix} statistics of shape {mean.shape}, the env's are {shape}"
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
        raise UnfitFile(f"{NORMALIZER_STATS}: {prefix} statistics are not finite")
    if not (math.isfinite(float(count)) and float(count) > 0):
        raise UnfitFile(f"{NORMALIZER_STATS}: {prefix}.count must be a positive number")
    stats.mean, stats.var, stats.count = (
        mean.astype(np.float64),
        var.astype(np.float64),
        float(count),
    )


# -- the replay buffer -----------------------------------------------------------------------


def save_replay(buffer: ReplayBuffer, folder: Path) -> None:
    """Write an off-policy agent's replay buffer: its arrays (``.npz``) and its place in them."""
    arrays = _buffer_arrays(buffer)
    place = {"pos": int(buffer.pos), "full": bool(buffer.full), "class": type(buffer).__name__}
    atomic_write_text(folder / REPLAY, json.dumps(place, indent=1))
    with open(folder / REPLAY_ARRAYS, "wb") as fh:
        np.savez(fh, **arrays)


def _buffer_arrays(buffer: ReplayBuffer) -> dict[str, Any]:
    """A buffer's arrays by the names they are saved under (``observations``, or
    ``observations.KEY`` for a dict of them)."""
    arrays: dict[str, Any] = {}
    for name, value in vars(buffer).items():
        if isinstance(value, np.ndarray):
            arrays[name] = value
        elif isinstance(value, dict) and all(isinstance(v, np.ndarray) for v in value.values()):
            arrays.update({f"{name}.{key}": array for key, array in value.items()})
    return arrays


def load_replay(buffer: ReplayBuffer, folder: Path) -> None:
    """Fill ``buffer`` (the agent's own, built from the config) from the saved one.

    Raises:
        UnfitFile: the files do not read, or an array's shape or dtype differs from the buffer's.
    """
    place = _json_object(folder / REPLAY)
    if place.get("class") != type(buffer).__name__:
        raise UnfitFile(f"{REPLAY} is a {place.get('class')!r}, this agent's is a "
                        f"{type(buffer).__name__}")  # fmt: skip
    pos, full = place.get("pos"), place.get("full")
    if not (isinstance(pos, int) and 0 <= pos < buffer.buffer_size and isinstance(full, bool)):
        raise UnfitFile(f"{REPLAY}: pos must be in [0, {buffer.buffer_size}), full true or false")
    arrays = _npz(folder / REPLAY_ARRAYS)
    own = _buffer_arrays(buffer)
    if set(arrays) != set(own):
        raise UnfitFile(f"{REPLAY_ARRAYS} holds {sorted(arrays)}, the buffer has {sorted(own)}")
    for name, array in arrays.items():
        if array.shape != own[name].shape or array.dtype != own[name].dtype:
            raise UnfitFile(
                f"{REPLAY_ARRAYS}: {name} is {array.dtype}{list(array.shape)}, the buffer's is "
                f"{own[name].dtype}{list(own[name].shape)}"
            )
    for name, array in arrays.items():
        attr, _, key = name.partition(".")
        if key:
            getattr(buffer, attr)[key] = array
        else:
            setattr(buffer, attr, array)
    buffer.pos, buffer.full = int(pos), full


# -- reading ---------------------------------------------------------------------------------


def _json_object(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UnfitFile(f"{path.name} does not read: {exc}") from exc
    if not isinstance(data, dict):
        raise UnfitFile(f"{path.name} must hold a JSON object")
    return data


def _npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise UnfitFile(f"{path.name} does not read as arrays: {exc}") from exc


def _is_number(value: Any, kind: type) -> bool:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    if kind is int and not isinstance(value, int):
        return False
    return math.isfinite(value)


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
