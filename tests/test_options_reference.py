"""Every option declared once: the parser, docs/options.md and the Python API all come from the
config's field metadata, and give the same run."""

from __future__ import annotations

import re
from dataclasses import asdict
from pathlib import Path

import pytest

from rlhp.cli import build_parser
from rlhp.cli.reference import markdown
from rlhp.cli.train import config_from_args
from rlhp.config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "rlhp"


def test_docs_options_is_generated_from_the_code():
    """docs/options.md is what the code generates (regenerate it: python -m rlhp.cli.reference
    > docs/options.md)."""
    assert (ROOT / "docs" / "options.md").read_text() == markdown()


def test_every_option_of_train_is_in_the_reference():
    train = build_parser()._subparsers._group_actions[0].choices["train"]  # type: ignore[union-attr]
    flags = {s for a in train._actions for s in a.option_strings if s.startswith("--")}
    documented = set(re.findall(r"^\| `(--[a-z-]+)`", markdown(), re.M))
    assert flags - {"--help"} == documented


def test_add_argument_only_in_the_cli_package():
    outside = [
        str(p.relative_to(SRC))
        for p in SRC.rglob("*.py")
        if "add_argument(" in p.read_text() and p.relative_to(SRC).parts[0] != "cli"
    ]
    assert not outside, outside


def test_no_option_table_outside_the_generated_reference():
    """The option reference is written once: no other page keeps a table of options."""
    pages = [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
    tables = [
        str(p.relative_to(ROOT))
        for p in pages
        if p.name != "options.md" and len(re.findall(r"^\| `--[a-z-]+`", p.read_text(), re.M)) > 3
    ]
    assert not tables, tables


def test_python_config_of_an_atari_env_is_the_presets_run():
    cfg = TrainConfig(env_id="ALE/Pong-v5")
    assert (cfg.algo, cfg.steps, cfg.labels) == ("a2c", 10_000_000, 5_500)
    assert cfg.initial_labels == 500 and cfg.label_window == 3_000 and not cfg.eval_deterministic
    assert cfg.fit.micro_batch == 8
    assert TrainConfig(env_id="ALE/Pong-v5", algo="ppo").algo == "ppo"  # given wins


@pytest.mark.parametrize(
    "words",
    [
        [],
        ["--env", "ALE/Pong-v5"],
        ["--env", "MinAtar/Breakout-v1", "--labels", "300", "--initial-labels", "20%"],
        ["--env", "Hopper-v5", "--method", "pebble", "--reward-hidden", "32,32"],
        ["--env", "Pendulum-v1", "--no-progress", "--equal-labellers", "--eval-policy", "sampled"],
    ],
)
def test_the_command_line_and_python_give_the_same_config(words):
    args = build_parser().parse_args(["train", *words])
    from_cli = config_from_args(args)
    pairs = dict(zip(words[::2], words[1::2], strict=False))
    given = {}
    if "--env" in pairs:
        given["env_id"] = pairs["--env"]
    if "--labels" in pairs:
        given["labels"] = int(pairs["--labels"])
    if "--initial-labels" in pairs:
        given["initial_label_fraction"] = 0.2
    if "--method" in words:
        given["method"] = "pebble"
    if "--no-progress" in words:
        given["progress"] = False
    if "--eval-policy" in words:
        given["eval_deterministic"] = False
    from_python = TrainConfig(**given)
    if "--reward-hidden" in words:
        from_python.fit.hidden = (32, 32)
    if "--equal-labellers" in words:
        from_python.fit.labeller_weights = False
    assert asdict(from_cli) == asdict(from_python)
