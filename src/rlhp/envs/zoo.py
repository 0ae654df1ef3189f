"""rl-baselines3-zoo's tuned hyperparameters, read as data.

The zoo publishes one YAML file per algorithm (``rl_zoo3/hyperparams/ppo.yml``, ``a2c.yml``,
``sac.yml``, ``trpo.yml``, ...), keyed by Gymnasium id. :func:`zoo_values` turns the entry for one
env into what rlhp needs: Stable-Baselines3 keyword arguments, the number of parallel envs and
whether the run is normalised.

Where the files come from: rlhp ships its own copy of the four files it reads (one per algorithm
in :data:`rlhp.agents.factory.ALGORITHMS`), taken verbatim from the ``rl_zoo3`` package
(:data:`ZOO_VERSION`, MIT-licensed) and kept in ``rlhp/envs/zoo_data/`` with the zoo's licence and
a note of their source. ``rl_zoo3`` itself is not needed and never imported (importing it would
also patch Gymnasium's ``TimeLimit``), so every install of rlhp, with or without it, gives an env
the same values.

How an entry is read:

* **Which entry.** The entry for ``env_id`` itself; failing that, the same task under another
  version (the zoo still lists MuJoCo tasks as ``-v4`` or ``-v2``; Gymnasium 1.x has ``-v5``),
  the highest version listed. The zoo's ``default`` (no SB3 values) and ``atari`` entries (which
  need the zoo's Atari wrappers) are never used.
* **Strings of Python.** ``policy_kwargs`` (and a ``normalize`` given as a dict) are written as
  Python expressions, e.g. ``"dict(log_std_init=-2, activation_fn=nn.ReLU)"``. They are parsed by
  :func:`parse_python_value`, a small parser over :mod:`ast` that accepts literals, ``dict(...)``
  calls and a fixed list of names (``torch.nn`` modules, ``torch.optim`` optimisers and SB3's
  ``RMSpropTFLike``): never ``eval``.
* **Schedules.** ``"lin_7e-4"`` becomes :class:`LinearSchedule` ``(7e-4)``: SB3's convention, a
  function of the remaining progress going from 1 at the start to 0 at the end.
* **Normalisation.** ``normalize`` is a bool in rlhp (observations and rewards through
  ``VecNormalize``). A dict (``{'norm_obs': False, 'norm_reward': True}``) counts as its
  ``norm_obs`` flag: rlhp's learned reward r̂ is normalised already (paper A.1: std 1), so what
  the flag decides is the observation normalisation; the reward flag is dropped.
* **Dropped keys.** Keys that are not SB3 constructor arguments, or that rlhp decides itself, are
  left out and listed in :attr:`ZooEntry.dropped`: see :data:`DROPPED_KEYS`.
"""

from __future__ import annotations

import ast
import functools
import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rlhp.core.errors import RlhpError

# The rl_zoo3 release the files in zoo_data/ were copied from.
ZOO_VERSION = "2.9.2"
# The algorithms whose files are shipped (rlhp.agents.factory.ALGORITHMS).
ZOO_ALGORITHMS = ("ppo", "a2c", "sac", "trpo")

# Keys of a zoo entry that rlhp does not pass to the SB3 class, with the reason.
DROPPED_KEYS: dict[str, str] = {
    "n_timesteps": "the step budget is rlhp's --steps",
    "policy": "rlhp picks the policy from the spaces (MlpPolicy)",
    "env_wrapper": "the env is built by rlhp's preset (a wrapper would change what is judged)",
    "vec_env_wrapper": "the vectorised env is built by rlhp",
    "frame_stack": "the env is built by rlhp's preset",
    "env_kwargs": "the env is built by rlhp's preset",
    "normalize_kwargs": "normalisation is a bool in rlhp",
    "monitor_kwargs": "rlhp wraps its own Monitor",
    "callback": "rlhp runs its own callbacks",
    "replay_buffer_class": "rlhp keeps SB3's replay buffer (no HER: the reward is learned)",
    "replay_buffer_kwargs": "rlhp keeps SB3's replay buffer",
    "noise_type": "action noise is for TD3/DDPG, which rlhp does not run",
    "noise_std": "action noise is for TD3/DDPG, which rlhp does not run",
}
# Keys whose value may be a schedule string (the zoo's ``_preprocess_schedules``).
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
# Entries that are not one env's values.
_NOT_ENVS = ("default", "atari")


class ZooError(RlhpError):
    """A zoo file holds something rlhp cannot read."""


@dataclass(frozen=True)
class LinearSchedule:
    """A value decaying linearly to 0: ``initial · progress_remaining`` (the zoo's ``lin_X``).

    SB3 calls schedules with the remaining progress, 1 at the start of training and 0 at the end.
    A class rather than a closure, so that a preset holding one can be pickled for the workers.
    """

    initial: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


@dataclass(frozen=True)
class ZooEntry:
    """One algorithm's tuned values for one env, as rlhp uses them.

    Attributes:
        zoo_env_id: the zoo entry they came from (may be another version of the env).
        algo_kwargs: keyword arguments of the SB3 class (schedules as :class:`LinearSchedule`,
            ``policy_kwargs`` as a dict with classes resolved).
        n_envs: parallel environments (the zoo's default is 1).
        normalize: whether to run under ``VecNormalize``.
        dropped: the entry's keys that were left out (see :data:`DROPPED_KEYS`).
    """

    zoo_env_id: str
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    n_envs: int = 1
    normalize: bool = False
    dropped: tuple[str, ...] = ()


def hyperparams_dir() -> Path:
    """The folder of rlhp's copy of the zoo's YAML files (``rlhp/envs/zoo_data``)."""
    return Path(__file__).resolve().with_name("zoo_data")


@functools.cache
def _load(algo: str) -> dict[str, Any]:
    if algo not in ZOO_ALGORITHMS:
        return {}
    path = hyperparams_dir() / f"{algo}.yml"
    if not path.is_file():
        raise ZooError(f"{path} is missing: this install of rlhp lacks its package data")
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    return data if isinstance(data, dict) else {}


def _parse_id(env_id: str) -> tuple[str | None, str, int | None] | None:
    from gymnasium.envs.registration import parse_env_id
    from gymnasium.error import Error

    try:
        return parse_env_id(env_id)
    except Error:
        return None


def _find_entry(table: dict[str, Any], env_id: str) -> str | None:
    if env_id in _NOT_ENVS:
        return None
    if env_id in table:
        return env_id
    wanted = _parse_id(env_id)
    if wanted is None:
        return None
    best: tuple[int, str] | None = None
    for key in table:
        if key in _NOT_ENVS:
            continue
        parsed = _parse_id(str(key))
        if parsed is None or parsed[:2] != wanted[:2]:
            continue
        version = parsed[2] if parsed[2] is not None else -1
        if best is None or version > best[0]:
            best = (version, str(key))
    return best[1] if best else None


def zoo_values(algo: str, env_id: str) -> ZooEntry | None:
    """rl-baselines3-zoo's tuned values of ``algo`` for ``env_id``, or ``None`` if not listed.

    Args:
        algo: the zoo's name of the algorithm (``"ppo"``, ``"a2c"``, ``"sac"``, ``"trpo"``...).
        env_id: a Gymnasium id without a ``module:`` prefix.

    Raises:
        ZooError: the entry holds a value rlhp cannot read, or rlhp's copy of the zoo's file
            for ``algo`` is missing (a broken install).
    """
    table = _load(algo)
    key = _find_entry(table, env_id)
    if key is None:
        return None
    return entry_from_mapping(key, table[key], algo)


def entry_from_mapping(zoo_env_id: str, raw: dict[str, Any], algo: str = "") -> ZooEntry:
    """Turn one zoo entry (as loaded from YAML) into a :class:`ZooEntry`."""
    where = f"{algo}.yml {zoo_env_id}" if algo else zoo_env_id
    kwargs: dict[str, Any] = {}
    dropped: list[str] = []
    n_envs, normalize = 1, False
    for name, value in raw.items():
        if name in DROPPED_KEYS:
            dropped.append(name)
        elif name == "n_envs":
            n_envs = int(value)
        elif name == "normalize":
            normalize = _normalize_flag(value, where)
        elif name == "policy_kwargs" and isinstance(value, str):
            kwargs[name] = _parse(value, f"{where} {name}")
        elif name in SCHEDULE_KEYS and isinstance(value, str):
            kwargs[name] = _schedule(value, f"{where} {name}")
        elif name == "train_freq" and isinstance(value, list):
            kwargs[name] = tuple(value)  # SB3 wants (frequency, unit)
        else:
            kwargs[name] = value
    return ZooEntry(zoo_env_id, kwargs, n_envs, normalize, tuple(dropped))


def _normalize_flag(value: Any, where: str) -> bool:
    if isinstance(value, str):
        value = _parse(value, f"{where} normalize")
    if isinstance(value, dict):
        return bool(value.get("norm_obs", True))  # VecNormalize's default
    if isinstance(value, bool):
        return value
    raise ZooError(f"{where}: normalize must be a bool or a dict, got {value!r}")


def _schedule(text: str, where: str) -> LinearSchedule:
    kind, _, number = text.partition("_")
    if kind != "lin":
        raise ZooError(f"{where}: unknown schedule {text!r} (rlhp reads lin_<value>)")
    try:
        return LinearSchedule(float(number))
    except ValueError:
        raise ZooError(f"{where}: bad schedule value {text!r}") from None


def _parse(text: str, where: str) -> Any:
    try:
        return parse_python_value(text)
    except ZooError as exc:
        raise ZooError(f"{where}: {exc}") from None


# --- a safe reader of the zoo's Python expressions ---------------------------------------------

# Prefixes under which the zoo's files name torch modules (``nn.ReLU``, ``th.nn.Tanh``...).
_TORCH_ALIASES = {"nn": "torch.nn", "th.nn": "torch.nn", "torch.nn": "torch.nn",
                  "optim": "torch.optim", "th.optim": "torch.optim", "torch.optim": "torch.optim"}  # fmt: skip
# Bare names the zoo's files use, and where they live.
_BARE_NAMES = {
    "RMSpropTFLike": "stable_baselines3.common.sb2_compat.rmsprop_tf_like",
}


def parse_python_value(text: str) -> Any:
    """The value of a Python expression made of literals, ``dict(...)`` and known names.

    Accepted: numbers (with a sign), strings, ``True``/``False``/``None``, lists, tuples, dict
    displays, ``dict(key=value, ...)`` and the names of torch modules and optimisers
    (``nn.ReLU``, ``th.nn.Tanh``, ``th.optim.Adam``) and ``RMSpropTFLike``, which become the classes.
    Anything else (other calls, other names, operators, attributes of values) is refused: the
    text is never executed.

    Raises:
        ZooError: the text is not such an expression.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ZooError(f"cannot parse {text!r}: {exc.msg}") from None
    return _value(tree.body)


def _value(node: ast.expr) -> Any:
    if isinstance(node, ast.Constant) and isinstance(
        node.value, int | float | str | bool | type(None)
    ):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        operand = _value(node.operand)
        if isinstance(operand, int | float) and not isinstance(operand, bool):
            return -operand if isinstance(node.op, ast.USub) else operand
    if isinstance(node, ast.List):
        return [_value(e) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_value(e) for e in node.elts)
    if isinstance(node, ast.Dict):
        keys = [k for k in node.keys if k is not None]
        if len(keys) != len(node.keys):
            raise ZooError("'**' in a dict is not supported")
        return {_value(k): _value(v) for k, v in zip(keys, node.values, strict=True)}
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args or any(k.arg is None for k in node.keywords):
            raise ZooError("dict(...) takes only keyword arguments here")
        return {str(k.arg): _value(k.value) for k in node.keywords}
    if isinstance(node, ast.Name | ast.Attribute):
        return _resolve(_dotted(node))
    raise ZooError(f"unsupported expression {ast.unparse(node)!r}")


def _dotted(node: ast.expr) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    raise ZooError(f"unsupported expression {ast.unparse(node)!r}")


def _resolve(dotted: str) -> type:
    prefix, _, attr = dotted.rpartition(".")
    module_name = _TORCH_ALIASES.get(prefix) if prefix else _BARE_NAMES.get(attr)
    if module_name is None:
        raise ZooError(f"unsupported name {dotted!r}")
    module = importlib.import_module(module_name)
    obj = getattr(module, attr, None)
    if not isinstance(obj, type):
        raise ZooError(f"{dotted!r} is not a class of {module_name}")
    return obj
