"""``rlhp sweep``: the command line of :mod:`rlhp.experiments.sweep`."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from rlhp.core.errors import RlhpError
from rlhp.experiments.sweep import ORDERS, SweepSpec, load_spec, run_sweep


def _sweep_command(args: argparse.Namespace) -> int:
    spec = load_spec(args.spec)
    out = Path(args.out or Path("runs") / spec.name)
    if args.only:
        wanted = [w.strip() for w in args.only.split(",") if w.strip()]
        _check_in_spec("--only", "variant", wanted, [v.name for v in spec.variants])
        spec = replace(spec, variants=[v for v in spec.variants if v.name in wanted])
    if args.seeds:
        _check_in_spec("--seeds", "seed", args.seeds, spec.seeds)
        spec = replace(spec, seeds=[s for s in spec.seeds if s in args.seeds])
    if args.labels:
        spec = _with_budgets(spec, args.labels)
    cells = spec.cells(args.order)
    if args.dry_run:
        for cell in cells:
            state = "done" if (cell.run_dir(out) / "summary.json").exists() else "todo"
            print(f"[{state}] " + " ".join(cell.command(out)))
        print(f"{len(cells)} cells in {out}")
        return 0
    if args.workers is not None and args.workers < 1:
        raise RlhpError(f"--workers must be positive, got {args.workers}")
    result = run_sweep(
        spec, out, args.workers, args.ray, progress=not args.no_progress, order=args.order
    )
    print(f"sweep {spec.name}: {result.summary_line()}; runs in {out}")
    for o in result.failed:
        print(f"  failed: {o.run_dir} (exit {o.returncode}; stderr in {o.log})")
    if result.outcomes:
        print(f"next: rlhp report {out}")
    return 0 if result.ok else 1


def _check_in_spec(option: str, what: str, wanted: Sequence[Any], known: Sequence[Any]) -> None:
    """A one-line error naming what ``option`` asked for that the spec does not have."""
    unknown = sorted(set(wanted) - set(known))
    if unknown:
        raise RlhpError(
            f"{option}: no {what} {', '.join(map(str, unknown))} in the spec "
            f"({', '.join(map(str, known))})"
        )


def _with_budgets(spec: SweepSpec, wanted: list[int]) -> SweepSpec:
    """``spec`` with its learned-reward cells cut to the label budgets ``wanted`` (``--labels``);
    the baselines, which use no labels, are kept."""
    budgets = {c.labels for c in spec.cells() if c.labels is not None}
    _check_in_spec("--labels", "budget", wanted, sorted(budgets))

    def keep(values: Sequence[int]) -> list[int]:
        return [b for b in values if b in wanted]

    envs = {
        env: {**entry, "labels": keep(entry["labels"])} if "labels" in entry else entry
        for env, entry in spec.envs.items()
    }
    variants = [
        replace(v, labels=tuple(keep(v.labels))) if v.labels else v
        for v in spec.variants
        # A variant with budgets of its own, none of them wanted, has no cell left.
        if not v.labels or keep(v.labels)
    ]
    return replace(spec, labels=keep(spec.labels), envs=envs, variants=variants)


def _int_words(what: str, example: str) -> Callable[[str], list[int]]:
    """An argparse type for a comma-separated list of non-negative integers."""

    def parse(text: str) -> list[int]:
        words = [w.strip() for w in text.split(",")]
        if not all(w.isdigit() for w in words):
            raise argparse.ArgumentTypeError(f"expected {what} like {example}, got {text!r}")
        return [int(w) for w in words]

    return parse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rlhp sweep`` to the CLI."""
    p = subparsers.add_parser(
        "sweep",
        help="run a grid of training runs from a YAML spec",
        description=(
            "Run every cell (env × label budget × seed × variant) of a sweep spec as an ordinary "
            "`rlhp train` run directory OUT/ENV/NAME. Finished cells are skipped, so re-running "
            "resumes; a failed cell is reported and the others go on (exit 1 if any failed)."
        ),
    )
    p.add_argument("spec", help="sweep spec (YAML), e.g. benchmarks/specs/laptop.yaml")
    p.add_argument("--out", default=None, help="output directory (default: runs/SPEC_NAME)")
    p.add_argument(
        "--workers", type=int, default=None, help="cells at once (default: one per CPU core)"
    )
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run cells as Ray tasks: a cluster address, or 'auto' (a cluster if one is "
        "running, else a local Ray instance)",
    )
    p.add_argument(
        "--only",
        default=None,
        metavar="VARIANTS",
        help="run only these variants' cells (comma-separated names from the spec)",
    )
    p.add_argument(
        "--seeds",
        type=_int_words("seeds", "0,1,2"),
        default=None,
        metavar="SEEDS",
        help="run only these seeds' cells (comma-separated, from the spec's seeds)",
    )
    p.add_argument(
        "--labels",
        type=_int_words("budgets", "100,700"),
        default=None,
        metavar="BUDGETS",
        help="run only the learned-reward cells at these label budgets (comma-separated, from "
        "the spec's); the true-reward baselines are kept",
    )
    p.add_argument(
        "--order",
        choices=ORDERS,
        default="spec",
        help="spec: env, variant, budget, seed; seed: every cell of one seed before the next's",
    )
    p.add_argument("--dry-run", action="store_true", help="print the cells' commands and stop")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep_command)
