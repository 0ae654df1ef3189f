"""Grids of ordinary training runs: envs × label budgets × seeds × variants (``rlhp sweep``).

A sweep spec is a small YAML file (see ``docs/experiments.md``)::

    name: laptop
    envs:
      InvertedPendulum-v5: {steps: 30000}
      Swimmer-v5: {steps: 200000, args: {eval-every: 20000}}
    labels: [700]
    seeds: 3                 # or a list: [0, 1, 2]
    variants: [true, full]   # built-in names, or {name: ..., args: {...}}
    args: {sync: true}       # train options for every cell

Every cell is one ``rlhp train`` run directory, named from the cell alone, so a sweep can be
re-run to pick up where it stopped: a cell whose directory holds a ``summary.json`` is skipped, a
cell that crashed half-way is resumed with ``--resume``. Cells run as subprocesses, locally in a
pool of workers or as Ray tasks on a cluster (the output directory must then be on a file system
that every node sees). A failed cell is reported with the tail of its stderr; the others go on.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from rlhp import config as C
from rlhp.core.errors import RlhpError

SPEC_KEYS = {"name", "description", "envs", "labels", "seeds", "variants", "args", "steps"}
ENV_KEYS = {"steps", "args", "labels"}
# The orders a sweep can run its cells in (``SweepSpec.cells``).
ORDERS = ("spec", "seed")
# Options that identify a cell; a spec sets them through its structure, never through ``args``.
RESERVED_ARGS = {"env", "steps", "labels", "seed", "run-dir", "resume"}
# Written into a cell's run directory once it finished; `rlhp report` reads the variant from it.
CELL_FILE = "cell.json"
STDERR_TAIL_LINES = 20


@dataclass(frozen=True)
class Variant:
    """One line in the paper's figures: a way of training, applied to every env and budget.

    Attributes:
        name: the name shown in run directories and reports (``full``, ``true``, ``target`` …).
        args: ``rlhp train`` options that make this variant (option name without dashes → value).
        uses_labels: False for the true-reward baseline, which runs once per env and seed.
        labels: the budgets this variant runs at, where not the spec's (or its env's).
        envs: the envs this variant runs on, where not all of the spec's.
    """

    name: str
    args: dict[str, Any] = field(default_factory=dict)
    uses_labels: bool = True
    labels: tuple[int, ...] | None = None
    envs: tuple[str, ...] | None = None


def builtin_variant(name: str) -> Variant:
    """The variant a short name stands for.

    ``true`` is RL on the true reward; ``full`` the method with the paper's defaults; each
    ablation name of :data:`rlhp.config.ABLATIONS` that ablation; ``selection:X``, ``teacher:X``
    and ``algo:X`` the full method with that one option changed; ``method:X`` a named method
    (``method:pebble``).

    Raises:
        RlhpError: for a name that is none of these.
    """
    if name == "true":
        return Variant("true", {"reward": "true"}, uses_labels=False)
    if name == "full":
        return Variant("full")
    if name in C.ABLATIONS:
        return Variant(name, {"ablation": name})
    key, sep, value = name.partition(":")
    choices = {
        "selection": C.SELECTIONS,
        "teacher": C.SYNTHETIC_TEACHERS,
        "algo": C.ALGOS,
        "method": tuple(C.METHODS),
    }
    if sep and key in choices and (value in choices[key] or key == "teacher"):
        return Variant(name, {key: value})
    raise RlhpError(
        f"unknown variant {name!r}; use true, full, an ablation ({', '.join(C.ABLATIONS)}), "
        "selection:X, teacher:X, algo:X, method:X, or {name: ..., args: {...}}"
    )


@dataclass(frozen=True)
class Cell:
    """One run of the grid.

    Attributes:
        env_id: Gymnasium id.
        variant: the variant's name.
        labels: label budget, or None for a variant that uses no labels.
        seed: the run's seed.
        steps: env step budget.
        args: further ``rlhp train`` options, already as command-line words.
    """

    env_id: str
    variant: str
    labels: int | None
    seed: int
    steps: int
    args: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The run directory's name inside the env's folder, e.g. ``labels700-full-s0``."""
        if self.labels is None:
            return f"{self.variant}-s{self.seed}"
        return f"labels{self.labels}-{_safe(self.variant)}-s{self.seed}"

    def run_dir(self, out: str | Path) -> Path:
        """Where this cell's run lives under the sweep's output directory."""
        return Path(out) / self.env_id / self.name

    def command(self, out: str | Path, python: str | None = None) -> list[str]:
        """The ``rlhp train`` command line that runs this cell (``--resume`` added if needed)."""
        run_dir = self.run_dir(out)
        cmd = [python or sys.executable, "-m", "rlhp.cli", "train", "--env", self.env_id]
        cmd += ["--steps", str(self.steps), "--labels", str(self.labels or 0)]
        cmd += ["--seed", str(self.seed), "--run-dir", str(run_dir), "--no-progress"]
        cmd += list(self.args)
        if (run_dir / "config.json").exists() and not (run_dir / "summary.json").exists():
            cmd.append("--resume")
        return cmd


@dataclass
class SweepSpec:
    """A parsed sweep spec: what to run, not how."""

    name: str
    envs: dict[str, dict[str, Any]]
    labels: list[int]
    seeds: list[int]
    variants: list[Variant]
    args: dict[str, Any] = field(default_factory=dict)
    description: str = ""

    def cells(self, order: str = "spec") -> list[Cell]:
        """Every cell of the grid, in a fixed order: env, variant, budget, seed (``order="spec"``),
        or every cell of the first seed before any of the next (``order="seed"``, so a grid
        run in parts has whole seeds done first)."""
        if order not in ORDERS:
            raise RlhpError(f"unknown cell order {order!r}; choose {' or '.join(ORDERS)}")
        cells: list[Cell] = []
        for env_id, entry in self.envs.items():
            for variant in self.variants:
                if variant.envs is not None and env_id not in variant.envs:
                    continue
                budgets = variant.labels or entry.get("labels", self.labels)
                options = {**self.args, **entry.get("args", {}), **variant.args}
                # "{env}" in a value stands for the cell's env id (a per-env demos file …).
                options = {
                    k: v.replace("{env}", env_id) if isinstance(v, str) else v
                    for k, v in options.items()
                }
                words = tuple(_option_words(options))
                for labels in budgets if variant.uses_labels else [None]:
                    for seed in self.seeds:
                        cells.append(
                            Cell(env_id, variant.name, labels, seed, entry["steps"], words)
                        )
        if order == "seed":
            cells.sort(key=lambda cell: self.seeds.index(cell.seed))  # stable: spec order within
        return cells


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec file.

    Raises:
        RlhpError: if the file is missing or not a valid spec (one line saying what is wrong).
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise RlhpError(f"sweep spec {str(path)!r} not found") from None
    except yaml.YAMLError as exc:
        raise RlhpError(f"sweep spec {str(path)!r} is not valid YAML: {exc}") from None
    return parse_spec(data, default_name=path.stem)


def parse_spec(data: Any, default_name: str = "sweep") -> SweepSpec:
    """Check a spec given as plain data (what ``yaml.safe_load`` returns)."""
    if not isinstance(data, dict):
        raise RlhpError("a sweep spec must be a mapping with envs, labels, seeds and variants")
    unknown = set(data) - SPEC_KEYS
    if unknown:
        raise RlhpError(f"unknown key(s) in sweep spec: {', '.join(sorted(unknown))}")
    envs = _parse_envs(data.get("envs"), data.get("steps"))
    labels = _int_list(data.get("labels", [C.DEFAULT_LABELS]), "labels", minimum=1)
    seeds_raw = data.get("seeds", 1)
    if isinstance(seeds_raw, int) and not isinstance(seeds_raw, bool):
        seeds = list(range(seeds_raw))
    else:
        seeds = _int_list(seeds_raw, "seeds", minimum=0)
    if not seeds:
        raise RlhpError("sweep spec needs at least one seed")
    variants = [_parse_variant(v) for v in data.get("variants", ["full"])]
    names = [v.name for v in variants]
    if len(set(names)) != len(names):
        raise RlhpError(f"duplicate variant names in sweep spec: {names}")
    for v in variants:
        missing = sorted(set(v.envs or ()) - set(envs))
        if missing:
            raise RlhpError(f"variant {v.name}: env(s) {', '.join(missing)} are not in 'envs'")
    args = _parse_args(data.get("args", {}), "args")
    return SweepSpec(
        name=str(data.get("name", default_name)),
        envs=envs,
        labels=labels,
        seeds=seeds,
        variants=variants,
        args=args,
        description=str(data.get("description", "")),
    )


@dataclass
class CellOutcome:
    """What became of one cell.

    Attributes:
        cell: the cell.
        run_dir: its run directory.
        status: ``finished`` (ran now), ``skipped`` (had a summary already) or ``failed``.
        returncode: the train process's exit code (None if skipped).
        seconds: wall time of the train process.
        stderr_tail: the last lines of its stderr when it failed.
        log: the file holding its stderr.
    """

    cell: Cell
    run_dir: str
    status: Literal["finished", "skipped", "failed"]
    returncode: int | None = None
    seconds: float = 0.0
    stderr_tail: str = ""
    log: str = ""


@dataclass
class SweepResult:
    """All outcomes of a sweep, in the spec's cell order."""

    outcomes: list[CellOutcome]

    def with_status(self, status: str) -> list[CellOutcome]:
        return [o for o in self.outcomes if o.status == status]

    @property
    def failed(self) -> list[CellOutcome]:
        return self.with_status("failed")

    @property
    def ok(self) -> bool:
        return not self.failed

    def summary_line(self) -> str:
        counts = {s: len(self.with_status(s)) for s in ("finished", "skipped", "failed")}
        return (
            f"{len(self.outcomes)} cells: {counts['finished']} finished, "
            f"{counts['skipped']} skipped (already done), {counts['failed']} failed"
        )


def run_cell(cell: Cell, out: str, python: str | None = None) -> CellOutcome:
    """Run one cell as an ``rlhp train`` subprocess, or skip it if it already finished.

    The process gets one torch/BLAS thread: a sweep runs one cell per core. Its stdout and stderr
    go to ``OUT/logs/ENV/NAME.out|.err`` (kept outside the run directory). The cell's
    ``cell.json`` goes into the run directory before the run starts; a cell that fails before
    its run began leaves no run directory. This function is also the body of the Ray task, so
    it takes and returns plain picklable data and does all of its work in the process it runs
    in.
    """
    run_dir = cell.run_dir(out)
    if (run_dir / "summary.json").exists():
        _write_cell_file(cell, run_dir)
        return CellOutcome(cell, str(run_dir), "skipped")
    log_dir = Path(out) / "logs" / cell.env_id
    log_dir.mkdir(parents=True, exist_ok=True)
    out_log, err_log = log_dir / f"{cell.name}.out", log_dir / f"{cell.name}.err"
    env = dict(os.environ)
    env.update(
        OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", RLHP_TORCH_THREADS="1"
    )
    # Cells share the machine: one CPU kept free of workers would be the same CPU for all.
    env["RLHP_PIN_CPUS"] = "0"
    # Written before the run starts, so a cell whose sweep is killed while its run goes on (or
    # a cell that is still running) is still classed by `rlhp report` under its variant.
    fresh_dir = not run_dir.exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    _write_cell_file(cell, run_dir)
    start = time.perf_counter()
    with out_log.open("w") as fout, err_log.open("w") as ferr:
        proc = subprocess.run(
            cell.command(out, python), stdout=fout, stderr=ferr, env=env, stdin=subprocess.DEVNULL
        )
    seconds = time.perf_counter() - start
    if proc.returncode == 0 and (run_dir / "summary.json").exists():
        return CellOutcome(cell, str(run_dir), "finished", 0, seconds, log=str(err_log))
    if fresh_dir and [p.name for p in run_dir.iterdir()] == [CELL_FILE]:
        shutil.rmtree(run_dir)  # the run never began: leave no directory behind
    tail = "\n".join(err_log.read_text(errors="replace").splitlines()[-STDERR_TAIL_LINES:])
    if proc.returncode == 0:
        tail = (tail + "\n" if tail else "") + "exited 0 but wrote no summary.json"
    return CellOutcome(cell, str(run_dir), "failed", proc.returncode, seconds, tail, str(err_log))


def default_workers() -> int:
    """One cell per available core (each cell is told to use one thread)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    on_outcome: Callable[[CellOutcome], None] | None = None,
    order: str = "spec",
) -> SweepResult:
    """Run every cell of ``spec`` under ``out``, skipping those already finished.

    Args:
        spec: the grid.
        out: the sweep's output directory (run directories go to ``out/ENV/NAME``).
        workers: cells run at once locally (default: one per core); with a local Ray instance,
            the CPUs given to it.
        ray_address: None to run in a local pool; otherwise a Ray address for ``ray.init``, or
            ``auto`` (an existing cluster if there is one, else a new local instance).
        progress: show a tqdm bar over cells.
        on_outcome: called with each outcome as it arrives.
        order: the cells' order, ``spec`` or ``seed`` (see ``SweepSpec.cells``).

    Returns:
        The outcomes in the cells' order. Also written to ``out/sweep-status.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cells = spec.cells(order)
    outcomes: dict[Cell, CellOutcome] = {}
    bar = _progress_bar(len(cells), spec.name, progress)

    def done(outcome: CellOutcome) -> None:
        outcomes[outcome.cell] = outcome
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=sum(o.status == "failed" for o in outcomes.values()))
        if outcome.status == "failed":
            _print_failure(outcome, bar)
        if on_outcome is not None:
            on_outcome(outcome)

    # Finished cells are skipped here, without starting a process or a Ray task for them.
    todo = []
    for cell in cells:
        if (cell.run_dir(out) / "summary.json").exists():
            done(run_cell(cell, str(out)))
        else:
            todo.append(cell)
    try:
        if ray_address is None:
            _run_local(todo, out, workers or default_workers(), done)
        else:
            _run_ray(todo, out, ray_address, workers, done)
    finally:
        if bar is not None:
            bar.close()
    result = SweepResult([outcomes[c] for c in cells if c in outcomes])
    _write_status(spec, out, result)
    return result


def _run_local(
    cells: list[Cell], out: Path, workers: int, done: Callable[[CellOutcome], None]
) -> None:
    # Threads are enough: each one only waits on its own `rlhp train` process.
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_cell, cell, str(out)) for cell in cells]
        for future in as_completed(futures):
            done(future.result())


def _run_ray(
    cells: list[Cell],
    out: Path,
    address: str,
    workers: int | None,
    done: Callable[[CellOutcome], None],
) -> None:
    try:
        import ray
    except ImportError:
        raise RlhpError("--ray needs Ray: pip install 'rlhp[ray]'") from None
    started_here = False
    if not ray.is_initialized():
        _ray_init(ray, address, workers)
        started_here = True
    try:
        # One CPU per cell, as in the local pool; a cell's process uses one thread.
        task = ray.remote(num_cpus=1, max_retries=0)(run_cell)
        pending = [task.remote(cell, str(out.resolve())) for cell in cells]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            done(ray.get(ready[0]))
    finally:
        if started_here:
            ray.shutdown()


def _ray_init(ray: Any, address: str, workers: int | None) -> None:
    quiet = {"log_to_driver": False, "include_dashboard": False}
    if address == "auto":
        try:
            ray.init(address="auto", log_to_driver=False)
            return
        except ConnectionError:
            pass
        ray.init(num_cpus=workers or default_workers(), **quiet)
        return
    if address == "local":
        ray.init(num_cpus=workers or default_workers(), **quiet)
        return
    try:
        ray.init(address=address, log_to_driver=False)
    except ConnectionError as exc:
        raise RlhpError(f"cannot reach the Ray cluster at {address!r}: {exc}") from None


def _progress_bar(total: int, name: str, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=f"sweep {name}", unit="cell", dynamic_ncols=True)


def _print_failure(outcome: CellOutcome, bar: Any) -> None:
    lines = [
        f"cell failed: {outcome.cell.env_id}/{outcome.cell.name} (exit {outcome.returncode}), "
        f"run dir {outcome.run_dir}, stderr {outcome.log}"
    ]
    lines += ["    " + line for line in outcome.stderr_tail.splitlines()]
    text = "\n".join(lines)
    if bar is not None:
        bar.write(text, file=sys.stderr)
    else:
        print(text, file=sys.stderr)


def _write_cell_file(cell: Cell, run_dir: Path) -> None:
    path = run_dir / CELL_FILE
    if not path.exists():
        path.write_text(json.dumps(asdict(cell), indent=2))


def _write_status(spec: SweepSpec, out: Path, result: SweepResult) -> None:
    rows = [
        {
            "env": o.cell.env_id,
            "cell": o.cell.name,
            "status": o.status,
            "run_dir": o.run_dir,
            "returncode": o.returncode,
            "seconds": round(o.seconds, 1),
            "stderr_tail": o.stderr_tail,
        }
        for o in result.outcomes
    ]
    status = {"spec": spec.name, "summary": result.summary_line(), "cells": rows}
    (out / "sweep-status.json").write_text(json.dumps(status, indent=2))


def _safe(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "-" for ch in text)


def _parse_envs(raw: Any, default_steps: Any) -> dict[str, dict[str, Any]]:
    if isinstance(raw, list):
        raw = {str(e): {} for e in raw}
    if not isinstance(raw, dict) or not raw:
        raise RlhpError("sweep spec needs 'envs': a mapping of env id to {steps: N}")
    envs: dict[str, dict[str, Any]] = {}
    for env_id, entry in raw.items():
        entry = {} if entry is None else entry
        if isinstance(entry, int):
            entry = {"steps": entry}
        if not isinstance(entry, dict):
            raise RlhpError(f"env {env_id!r}: expected a mapping like {{steps: 100000}}")
        unknown = set(entry) - ENV_KEYS
        if unknown:
            raise RlhpError(f"env {env_id!r}: unknown key(s) {', '.join(sorted(unknown))}")
        steps = entry.get("steps", default_steps)
        if not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0:
            raise RlhpError(f"env {env_id!r}: 'steps' must be a positive integer, got {steps!r}")
        parsed: dict[str, Any] = {
            "steps": steps,
            "args": _parse_args(entry.get("args", {}), env_id),
        }
        if "labels" in entry:
            parsed["labels"] = _int_list(entry["labels"], f"{env_id} labels", minimum=1)
        envs[str(env_id)] = parsed
    return envs


def _parse_variant(raw: Any) -> Variant:
    if raw is True:  # YAML reads a bare `true` as a boolean
        raw = "true"
    if isinstance(raw, str):
        return builtin_variant(raw)
    keys = {"name", "args", "uses_labels", "labels", "envs"}
    if isinstance(raw, dict) and set(raw) <= keys and "name" in raw:
        where = f"variant {raw['name']}"
        args = _parse_args(raw.get("args", {}), where)
        uses_labels = bool(raw.get("uses_labels", args.get("reward") != "true"))
        labels = raw.get("labels")
        if labels is not None:
            labels = tuple(_int_list(labels, f"{where}: labels", minimum=1))
        envs = raw.get("envs")
        if envs is not None:
            envs = (envs,) if isinstance(envs, str) else envs
            if not isinstance(envs, list | tuple) or not all(isinstance(e, str) for e in envs):
                raise RlhpError(f"{where}: 'envs' must be a list of env ids")
            envs = tuple(envs)
        return Variant(str(raw["name"]), args, uses_labels, labels, envs)
    raise RlhpError(
        f"bad variant {raw!r}: use a name or {{name: ..., args: {{...}}, labels: [...], "
        "envs: [...]}}"
    )


def _parse_args(raw: Any, where: str) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise RlhpError(f"{where}: 'args' must be a mapping of train option to value")
    args = {str(k).replace("_", "-").lstrip("-"): v for k, v in raw.items()}
    reserved = RESERVED_ARGS & set(args)
    if reserved:
        raise RlhpError(
            f"{where}: {', '.join(sorted(reserved))} are set by the spec's structure, not 'args'"
        )
    options = C.option_flags()
    for key, value in args.items():
        switch = options.get(key)
        if switch is None:
            raise RlhpError(f"{where}: --{key} is not an option of `rlhp train`")
        if switch:
            if not isinstance(value, bool):
                raise RlhpError(f"{where}: --{key} is a switch; give it true or false")
        elif isinstance(value, bool):
            # YAML reads `reward: true` as a boolean; the option takes the word.
            args[key] = str(value).lower()
    return args


def _option_words(options: dict[str, Any]) -> Iterable[str]:
    for key, value in options.items():
        if value is None or value is False:
            continue
        if value is True:
            yield f"--{key}"
        else:
            yield from (f"--{key}", str(value))


def _int_list(raw: Any, what: str, minimum: int) -> list[int]:
    values = raw if isinstance(raw, list) else [raw]
    for v in values:
        if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
            raise RlhpError(f"sweep spec '{what}' must be integers >= {minimum}, got {raw!r}")
    return list(values)
