"""How an option is declared: once, as a config field's metadata, from which the command line,
its checks and the option reference (docs/options.md) are all generated.

A field declared with :func:`option` defaults to :data:`TASK`, "the task's own value": a
:class:`rlhp.config.TrainConfig` resolves it from the paper's default (``Option.default``), the
task's preset and the named method, under what the user gave (:meth:`TrainConfig.__post_init__`).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rlhp.core.errors import RlhpError


class _Task:
    """The default of a resolvable option: the task's own value, not yet resolved."""

    _instance: _Task | None = None

    def __new__(cls) -> _Task:
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "TASK"

    def __deepcopy__(self, memo: dict[int, Any]) -> _Task:
        return self


TASK: Any = _Task()


@dataclass(frozen=True)
class Option:
    """A command-line option of ``rlhp train`` and what it sets.

    Attributes:
        default: the paper's value (or rlhp's), before a task's preset or a method change it.
        help: one line for ``--help`` and docs/options.md.
        flag: the option's name; ``None``: ``--`` and the field's name with hyphens; ``""``: no
            command-line option (Python only).
        kind: how a value is read: ``int`` (also ``1e6``), ``float``, ``str``, ``switch`` (no
            value), ``count-or-share`` (``350`` or ``50%``), ``widths`` (``64,64``).
        choices: the values allowed, where there is a fixed list.
        strict: the command line refuses other values itself (otherwise ``validate`` does,
            with its own message).
        set_to: for a switch, the value it sets (``True`` unless it turns something off).
        convert: turns the value read into the field's value (``--eval-policy sampled`` →
            ``False``).
        assign: instead, the fields that the value read sets (``--initial-labels 50%`` sets
            ``initial_label_fraction``).
        default_text: how docs and ``--help`` name the default, where it is not one value.
        metavar: the value's name in ``--help``.
    """

    default: Any
    help: str
    flag: str | None = None
    kind: str = "str"
    choices: Sequence[str] | None = None
    strict: bool = False
    set_to: Any = True
    convert: Callable[[Any], Any] | None = None
    assign: Callable[[Any], dict[str, Any]] | None = None
    default_text: str | None = None
    metavar: str | None = None


def option(default: Any, help: str, **how: Any) -> Any:
    """A config field that is also an option (see :class:`Option`); its field default is
    :data:`TASK` where the value may come from the task, else ``default`` itself."""
    return dataclasses.field(default=TASK, metadata={"option": Option(default, help, **how)})


def fixed(default: Any, help: str, **how: Any) -> Any:
    """A config field with an option whose default never comes from a task or a method."""
    return dataclasses.field(default=default, metadata={"option": Option(default, help, **how)})


def option_of(f: dataclasses.Field[Any]) -> Option | None:
    return f.metadata.get("option")


def flag_of(f: dataclasses.Field[Any]) -> str | None:
    """``--name`` of a field's option, or ``None`` where it has none."""
    opt = option_of(f)
    if opt is None or opt.flag == "":
        return None
    return opt.flag or "--" + f.name.replace("_", "-")


def parse_value(kind: str, text: str) -> Any:
    """A value as an option of ``kind`` reads it; ValueError with the reason otherwise."""
    if kind == "int":
        return _integer(text)
    if kind == "float":
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"expected a number, got {text!r}") from None
    if kind == "count-or-share":
        return _count_or_share(text)
    if kind == "widths":
        return _widths(text)
    return text


def _integer(text: str) -> int:
    """An integer, also written like 1e6; its range is checked with the rest of the config."""
    try:
        return int(float(text)) if "e" in text.lower() else int(text)
    except ValueError:
        raise ValueError(f"expected an integer, got {text!r}") from None


def _count_or_share(text: str) -> int | float:
    """A number of labels (``350``), or a share of ``--labels`` written as a percentage (``50%``,
    returned as the fraction 0.5); ranges are checked with the rest of the config."""
    if text.endswith("%"):
        try:
            return float(text[:-1]) / 100.0
        except ValueError:
            raise ValueError(f"expected N or P%, got {text!r}") from None
    try:
        return _integer(text)
    except ValueError:
        raise ValueError(f"expected N or P%, got {text!r}") from None


def _widths(text: str) -> tuple[int, ...]:
    """Layer widths written as comma-separated positive integers: ``128,128,128``."""
    try:
        widths = tuple(int(part) for part in text.split(","))
    except ValueError:
        widths = ()
    if not widths or min(widths) < 1:
        raise ValueError(f"expected positive widths separated by commas (e.g. 64,64), got {text!r}")
    return widths


def at_least(option: str, value: int | None, least: int) -> None:
    """A one-line error for ``--option`` below ``least`` (0: non-negative, 1: positive); None
    is an option not given."""
    if value is not None and value < least:
        need = "positive" if least == 1 else "non-negative"
        raise RlhpError(f"--{option} must be {need}, got {value}")


# The environment variables that change what rlhp does, each named here only (docs/options.md
# lists them): name → (default, what it does).
ENVIRONMENT: dict[str, tuple[str, str]] = {
    "RLHP_TORCH_THREADS": (
        "1",
        "torch threads of the policy's process, and of rlhp evaluate, video and demos (so that "
        "they play a run's episodes as it did, to the bit)",
    ),
    "RLHP_PIN_CPUS": (
        "1",
        "0 lets the worker processes use every CPU (by default they are kept off one CPU, "
        "which is left to the policy); rlhp sweep sets it for its cells",
    ),
    "RLHP_HEARTBEAT_SECONDS": (
        "300",
        "seconds a worker may stay silent before it is taken for hung and restarted",
    ),
    "RLHP_TEACHER_TIME_LIMIT": ("60", "seconds a python:MODULE:FUNC teacher may take an answer"),
    "RLHP_TOKEN": ("", "the labelling page's access token for rlhp label (default: a new one)"),
    "RLHP_PROGRESS_SECONDS": (
        "30",
        "seconds between progress lines where the output is not a terminal",
    ),
}


def environment(name: str) -> str:
    """The value of one of rlhp's environment variables (:data:`ENVIRONMENT`), or its default."""
    return os.environ.get(name, ENVIRONMENT[name][0])
