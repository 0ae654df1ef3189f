"""docs/options.md, generated from the options' one declaration: ``python -m rlhp.cli.reference``.

A test (tests/test_options_reference.py) fails when the file and the code disagree.
"""

from __future__ import annotations

import argparse
import dataclasses

from rlhp.cli.args import FIT_PREFIX, help_text
from rlhp.cli.train import DESCRIPTION, register
from rlhp.config import TrainConfig
from rlhp.core.options import ENVIRONMENT, Option, flag_of, option_of
from rlhp.reward.config import RewardFitConfig

HEADER = """# Options of `rlhp train`

Generated from the code by `python -m rlhp.cli.reference > docs/options.md`; do not edit by hand.

{description} Every option is also a field of `rlhp.config.TrainConfig` (or of its
`RewardFitConfig`, `cfg.fit`), so that `TrainConfig(env_id="ALE/Pong-v5", labels=1000)` from
Python is the run that `rlhp train --env ALE/Pong-v5 --labels 1000` is: a field not given takes
the task's own value (the paper's default, then the task's preset, then `--method`).
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _values(opt: Option | None, action: argparse.Action) -> str:
    if action.nargs == 0:
        return "(switch)"
    if opt is not None and opt.choices:
        return ", ".join(f"`{c}`" for c in opt.choices)
    return f"`{action.metavar or action.dest.upper()}`"


def markdown() -> str:
    """The whole of docs/options.md."""
    subparsers = argparse.ArgumentParser().add_subparsers()
    register(subparsers)
    parser = subparsers.choices["train"]
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    fit_fields = {f.name: f for f in dataclasses.fields(RewardFitConfig)}
    lines = [HEADER.format(description=DESCRIPTION), "| option | values | default | Python | what it does |",
             "|---|---|---|---|---|"]  # fmt: skip
    for action in parser._actions:
        if not action.option_strings or action.dest == "help":
            continue
        if action.dest.startswith(FIT_PREFIX):
            name = action.dest[len(FIT_PREFIX) :]
            field, python = fit_fields[name], f"`fit.{name}`"
        elif action.dest in fields:
            field, python = fields[action.dest], f"`{action.dest}`"
        else:
            field, python = None, "(the command's)"
        opt = option_of(field) if field is not None else None
        if opt is not None:
            default = opt.default_text if opt.default_text is not None else str(opt.default)
            text = opt.help
        else:
            text, _, default = (action.help or "").partition("; default: ")
        flag = action.option_strings[0]
        row = [f"`{flag}`", _values(opt, action), _cell(default or "off"), python, _cell(text)]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Python only", "",
              "Fields of `TrainConfig` with no command-line option:", "",
              "| field | default | what it is |", "|---|---|---|"]  # fmt: skip
    for f in dataclasses.fields(TrainConfig):
        opt = option_of(f)
        if opt is not None and flag_of(f) is None:
            default = opt.default_text if opt.default_text is not None else str(opt.default)
            lines.append(f"| `{f.name}` | {_cell(default)} | {_cell(opt.help)} |")
    lines += ["", "## Environment variables", "",
              "| variable | default | what it does |", "|---|---|---|"]  # fmt: skip
    for name, (default, doc) in ENVIRONMENT.items():
        lines.append(f"| `{name}` | `{default}` | {_cell(doc)} |")
    return "\n".join(lines) + "\n"


__all__ = ["help_text", "markdown"]

if __name__ == "__main__":
    print(markdown(), end="")
