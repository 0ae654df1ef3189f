"""The command line: a thin face over the library (``rlhp train``, ``label``, ``sweep``, ``report``)."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from rlhp.core.errors import RlhpError, Terminated

# Subcommands that live beside their library module; each module has ``register(subparsers)``.
_SUBCOMMAND_MODULES = (
    "rlhp.cli.train",
    "rlhp.cli.label",
    "rlhp.cli.sweep",
    "rlhp.cli.report",
    "rlhp.cli.archive",
    "rlhp.cli.video",
    "rlhp.cli.inspect",
    "rlhp.cli.backup",
    "rlhp.cli.transfer",
    "rlhp.cli.invite",
    "rlhp.cli.demos",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rlhp", description="Deep reinforcement learning from human preferences."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name and not name.startswith(str(exc.name)):
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv:
        argv = ["train"]
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except RlhpError as exc:
        print(f"rlhp: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print(
            "rlhp: terminated by SIGTERM; checkpoint written, continue with --resume",
            file=sys.stderr,
        )
        return 143
    except KeyboardInterrupt:
        print("rlhp: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like, which stopped reading
        # Point stdout at nothing so that the interpreter's own flush at exit stays quiet.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
