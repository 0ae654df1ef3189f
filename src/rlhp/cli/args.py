"""Command-line options generated from the config's fields, and arguments several commands share.

Every option of ``rlhp train`` is declared once, as a field of :class:`rlhp.config.TrainConfig`
or :class:`rlhp.reward.config.RewardFitConfig` with an :class:`rlhp.core.options.Option` in its
metadata; :func:`add_config_options` turns those into argparse options and
:func:`values_given` reads them back into the fields they set.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from rlhp.config import TrainConfig
from rlhp.core.options import Option, environment, flag_of, option_of, parse_value
from rlhp.reward.config import RewardFitConfig

# Where the options of RewardFitConfig land in the parsed namespace (apart from TrainConfig's).
FIT_PREFIX = "fit__"


def _reader(kind: str) -> Any:
    def read(text: str) -> Any:
        try:
            return parse_value(kind, text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    read.__name__ = kind  # argparse names the type in some of its messages
    return read


def help_text(opt: Option) -> str:
    """An option's one line of help, with its values and its default."""
    text = opt.help
    if opt.choices and opt.kind != "switch":
        text += f" ({'|'.join(opt.choices)})"
    default = opt.default_text if opt.default_text is not None else opt.default
    if opt.kind != "switch" or opt.default_text is not None:
        text += f"; default: {default}"
    return text


def add_option(p: argparse.ArgumentParser, f: dataclasses.Field[Any], dest: str) -> None:
    """The argparse option of one config field (its value ``None`` where it is not given)."""
    opt, flag = option_of(f), flag_of(f)
    assert opt is not None and flag is not None, f.name
    kw: dict[str, Any] = {"dest": dest, "default": None, "help": help_text(opt).replace("%", "%%")}
    if opt.kind == "switch":
        kw.update(action="store_const", const=opt.set_to)
    else:
        kw["type"] = _reader(opt.kind)
        if opt.choices and opt.strict:
            kw["choices"] = tuple(opt.choices)
        kw["metavar"] = opt.metavar or f.name.upper()
    p.add_argument(flag, **kw)


def add_config_options(p: argparse.ArgumentParser) -> None:
    """Every option of a run's config, in the order the fields are declared."""
    for f in dataclasses.fields(TrainConfig):
        if flag_of(f):
            add_option(p, f, f.name)
    for f in dataclasses.fields(RewardFitConfig):
        if flag_of(f):
            add_option(p, f, FIT_PREFIX + f.name)


def _given(cls: type, args: argparse.Namespace, prefix: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        opt = option_of(f)
        if opt is None or not flag_of(f):
            continue
        value = getattr(args, prefix + f.name, None)
        if value is None:
            continue
        if opt.assign is not None:
            out.update(opt.assign(value))
        else:
            out[f.name] = opt.convert(value) if opt.convert is not None else value
    return out


def values_given(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """The fields of TrainConfig and of its RewardFitConfig that the options given set."""
    return _given(TrainConfig, args, ""), _given(RewardFitConfig, args, FIT_PREFIX)


def add_eval_policy_argument(p: argparse.ArgumentParser) -> None:
    """``--eval-policy deterministic|sampled`` (the run's own option) for commands that play a
    saved run's policy; not given, the run's own choice."""
    add_option(p, TrainConfig.__dataclass_fields__["eval_deterministic"], "eval_deterministic")


def eval_deterministic(args: argparse.Namespace) -> bool | None:
    """``--eval-policy`` as ``eval_deterministic``; None where it was not given."""
    value = args.eval_deterministic
    opt = option_of(TrainConfig.__dataclass_fields__["eval_deterministic"])
    assert opt is not None and opt.convert is not None
    return None if value is None else bool(opt.convert(value))


TRUST_HELP = (
    "load checkpoints that an earlier rlhp wrote as pickle files (policy.zip): loading a pickle "
    "runs any code its writer put in it, so only for a run directory whose source you trust"
)


def add_trust_argument(p: argparse.ArgumentParser) -> None:
    """``--trust``: of every command that loads a run's agent."""
    p.add_argument("--trust", action="store_true", help=TRUST_HELP)


def add_clip_processes_argument(p: argparse.ArgumentParser, default: int) -> None:
    """``--clip-processes N``: of the commands that serve the labelling page."""
    p.add_argument(
        "--clip-processes", type=int, default=default, metavar="N",
        help="labelling page: worker processes that draw clips, each one at a time (0: one "
        f"thread of the page's process); default: {default}",
    )  # fmt: skip


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """``RUN_DIR``, ``--checkpoint STEP`` and ``--trust``: of the commands that read a run."""
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run directory")
    add_trust_argument(p)
    p.add_argument(
        "--checkpoint",
        type=int,
        default=None,
        metavar="STEP",
        help="env step of the checkpoint (default: the newest)",
    )


def compute_as_a_run() -> None:
    """Torch's threads as a run's policy process sets them (``RLHP_TORCH_THREADS``): a policy's
    arithmetic then comes out the same, bit for bit, so that an episode played again is the
    episode the run played (a MuJoCo episode of 1,000 steps parts from it at the first bit)."""
    import torch

    torch.set_num_threads(int(environment("RLHP_TORCH_THREADS")))
