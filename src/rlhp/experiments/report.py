"""Figures and tables from run directories (``rlhp report``), in the shape of the paper's Fig. 2.

Each run directory holds a ``summary.json`` (written when the run finished) and an
``evaluations.csv`` (true return during training). Runs are grouped by task (env id and step
budget) and by *line* (variant and label budget); seeds are the repeats inside a group.

The score the table reports is the paper's comparison in one number per run:
``(R − R_random) / (R_true − R_random)``, where ``R`` is the run's final true return,
``R_random`` the return of a random policy on the task and ``R_true`` the mean final return of
the true-reward baseline runs of the same task and step budget (of the same algorithm where
there are such runs: PEBBLE's SAC against SAC on the true reward). Both come from the baseline's
runs (their ``random_return``), so that a peer run measured on another version of the task (the
imitation library runs the ``-v4`` MuJoCo tasks) does not move everyone else's scale. 1.0 means
"as good as RL on the true reward", 0.0 "as good as acting at random".
"""

from __future__ import annotations

import csv
import json
import math
import textwrap
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlhp.core.errors import RlhpError
from rlhp.experiments.human_time import run_human_time

TRUE_VARIANT = "true"
# Resamples of the stratified bootstrap behind each 95% interval (rliable; Agarwal et al. 2021).
BOOTSTRAP_REPS = 5_000
# The normalised score the labels-to-goal table asks for by default (issue 13's 0.9).
GOAL = 0.9
GOAL_COLUMNS = [
    "task",
    "env_steps",
    "variant",
    "budgets",
    "labels_to_goal_iqm",
    "labels_to_goal_mean",
]
AGGREGATE_COLUMNS = [
    "variant",
    "labels",
    "tasks",
    "runs_per_task",
    "iqm",
    "iqm_ci_low",
    "iqm_ci_high",
    "mean",
    "mean_ci_low",
    "mean_ci_high",
]
TABLE_COLUMNS = [
    "task",
    "env_steps",
    "variant",
    "labels",
    "seeds",
    "true_return_mean",
    "true_return_std",
    "normalised_score_mean",
    "normalised_score_std",
    "normalised_score_iqm",
    "iqm_ci_low",
    "iqm_ci_high",
    "labels_used_mean",
    "wall_minutes_mean",
    "env_steps_per_second_mean",
    "reward_val_accuracy_mean",
    "reward_true_correlation_mean",
    "human_minutes_mean",
    "human_time_measured_share",
]


@dataclass
class RunRecord:
    """One finished run directory.

    Attributes:
        path: the run directory.
        summary: its ``summary.json``.
        variant: the variant name (from ``cell.json`` or ``summary.json``, else derived).
        curve: ``(env_steps, true_return_mean)`` rows of ``evaluations.csv``, sorted by step.
        reward_curve: ``(env_steps, reward_true_correlation)`` rows, where a learned-reward run
            recorded them: r̂ against the true reward on the states the policy then visited.
    """

    path: Path
    summary: dict[str, Any]
    variant: str
    curve: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    reward_curve: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def env(self) -> str:
        return str(self.summary["env"])

    @property
    def steps(self) -> int:
        """The run's step budget if it recorded one, else the steps it took."""
        cell = _read_json(self.path / "cell.json") or {}
        return int(
            cell.get("steps") or self.summary.get("steps_budget") or self.summary["env_steps"]
        )

    @property
    def labels(self) -> int | None:
        """The label budget, or None for runs on the true reward."""
        if self.summary.get("reward") == "true":
            return None
        budget = self.summary.get("labels_budget")
        return None if budget is None else int(budget)

    @property
    def line(self) -> str:
        """The legend entry: ``true reward``, ``700 labels`` or ``700 labels, target``."""
        if self.labels is None:
            return "true reward" if self.variant == TRUE_VARIANT else self.variant
        if self.variant == "full":
            return f"{self.labels} labels"
        return f"{self.labels} labels, {self.variant}"


def variant_of(summary: dict[str, Any]) -> str:
    """A run's variant name from its summary, for runs made outside a sweep.

    ``true`` for the true reward, else the ablation, else the one option that differs from the
    paper's defaults (``selection:random``, ``teacher:stoc``, ``algo:sac``), else ``full``.
    A run of a named method other than the paper's (``--method pebble``) is named after it.
    """
    if summary.get("variant"):
        return str(summary["variant"])
    if summary.get("reward") == "true":
        return TRUE_VARIANT
    if summary.get("ablation"):
        return str(summary["ablation"])
    method = summary.get("method") or "paper"
    defaults = {"selection": "disagreement", "teacher": "oracle"}
    if method == "paper":
        defaults["algo"] = "ppo"
    changed = [f"{k}:{summary[k]}" for k, v in defaults.items() if summary.get(k, v) != v]
    if method != "paper":
        changed.insert(0, str(method))
    return ",".join(changed) if changed else "full"


def find_runs(dirs: Iterable[str | Path]) -> tuple[list[RunRecord], list[Path]]:
    """Every finished run under ``dirs`` (searched recursively).

    Returns:
        The runs, sorted by path, and the directories holding an ``evaluations.csv`` but no
        ``summary.json`` (unfinished runs, left out).

    Raises:
        RlhpError: if a directory does not exist.
    """
    runs: dict[Path, RunRecord] = {}
    unfinished: set[Path] = set()
    for d in dirs:
        d = Path(d)
        if not d.is_dir():
            raise RlhpError(f"no such directory: {str(d)!r}")
        for summary_path in d.rglob("summary.json"):
            run_dir = summary_path.parent.resolve()
            summary = _read_json(summary_path)
            if not summary or "env" not in summary:
                continue
            cell = _read_json(run_dir / "cell.json") or {}
            variant = str(cell.get("variant") or variant_of(summary))
            evals = run_dir / "evaluations.csv"
            runs[run_dir] = RunRecord(
                run_dir,
                summary,
                variant,
                read_curve(evals),
                read_curve(evals, "reward_true_correlation"),
            )
        for csv_path in d.rglob("evaluations.csv"):
            if not (csv_path.parent / "summary.json").exists():
                unfinished.add(csv_path.parent.resolve())
    return [runs[p] for p in sorted(runs)], sorted(unfinished)


def rename_variants(runs: Sequence[RunRecord], renames: Mapping[str, str]) -> None:
    """Give the runs of each variant in ``renames`` the new name, in place.

    Raises:
        RlhpError: if a name to rename is no run's variant (a typo would otherwise pass).
    """
    known = {r.variant for r in runs}
    missing = sorted(set(renames) - known)
    if missing:
        raise RlhpError(
            f"--rename: no run has variant {missing[0]!r} (variants: {', '.join(sorted(known))})"
        )
    for run in runs:
        run.variant = renames.get(run.variant, run.variant)


def read_curve(path: Path, column: str = "true_return_mean") -> np.ndarray:
    """``(env_steps, column)`` rows of an ``evaluations.csv`` where both are numbers; empty if
    the file is missing."""
    if not path.exists():
        return np.zeros((0, 2))
    rows = []
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            try:
                rows.append((float(row["env_steps"]), float(row[column])))
            except (KeyError, TypeError, ValueError):
                continue
    curve = np.array(sorted(rows), dtype=float).reshape(-1, 2)
    return curve


@dataclass
class Group:
    """The runs of one line on one task (the seeds)."""

    task: tuple[str, int]
    line: str
    variant: str
    labels: int | None
    runs: list[RunRecord]


def group_runs(runs: Sequence[RunRecord]) -> list[Group]:
    """Group runs by task (env, step budget) and line; true-reward baseline first in each task."""
    groups: dict[tuple[tuple[str, int], str], Group] = {}
    for run in runs:
        key = ((run.env, run.steps), run.line)
        if key not in groups:
            groups[key] = Group(key[0], run.line, run.variant, run.labels, [])
        groups[key].runs.append(run)

    def order(g: Group) -> tuple:
        return (g.task, g.variant != TRUE_VARIANT, g.labels or 0, g.variant != "full", g.line)

    return sorted(groups.values(), key=order)


def _random_return(runs: Sequence[RunRecord]) -> float:
    """The random policy's return on a task: as the true-reward baseline measured it, else as
    all runs of the task did."""
    baseline = [r for r in runs if r.variant == TRUE_VARIANT]
    return _mean(r.summary.get("random_return") for r in (baseline or runs))


def intervals(
    scores: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> dict[str, tuple[float, float, float]]:
    """IQM and mean of a ``(runs, tasks)`` score matrix, each with its stratified-bootstrap 95%
    interval: ``{"iqm": (point, low, high), "mean": ...}`` (rliable, Agarwal et al. 2021).

    Runs are resampled within each task. The IQM is the mean of the middle 50% of all scores
    (with 3 runs of one task nothing is trimmed: it is the mean). NaN where ``scores`` is empty.
    """
    scores = np.asarray(scores, dtype=float)
    if scores.size == 0 or not np.isfinite(scores).all():
        return {"iqm": (math.nan,) * 3, "mean": (math.nan,) * 3}
    import warnings

    from rliable import library, metrics

    def both(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    # rliable's stratified bootstrap draws part of its resamples from NumPy's global generator
    # whatever ``random_state`` says (the aggregate over several tasks moved between runs):
    # seed that too, and give it back as it was.
    global_state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # arch: RandomState is deprecated
            point, ci = library.get_interval_estimates(
                {"s": scores}, both, reps=reps, random_state=np.random.RandomState(seed)
            )
    finally:
        np.random.set_state(global_state)
    p, c = point["s"], ci["s"]
    return {
        "iqm": (float(p[0]), float(c[0, 0]), float(c[1, 0])),
        "mean": (float(p[1]), float(c[0, 1]), float(c[1, 1])),
    }


def improvement(
    a: Sequence[float], b: Sequence[float], reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> tuple[float, float, float]:
    """The probability that a run of ``a`` scores above a run of ``b`` (ties count half: the
    Mann–Whitney statistic, rliable's probability of improvement on one task), with a 95%
    bootstrap interval (each side's runs resampled on its own). NaN if either is empty."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if not (x.size and y.size and np.isfinite(x).all() and np.isfinite(y).all()):
        return (math.nan,) * 3

    def p(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        # u: (..., n), v: (..., m) → (...,)
        diff = u[..., :, None] - v[..., None, :]
        return ((diff > 0) + 0.5 * (diff == 0)).mean(axis=(-2, -1))

    rng = np.random.default_rng(seed)
    boot = p(
        x[rng.integers(len(x), size=(reps, len(x)))], y[rng.integers(len(y), size=(reps, len(y)))]
    )
    low, high = np.percentile(boot, [2.5, 97.5])
    return float(p(x, y)), float(low), float(high)


def improvement_table(
    groups: Sequence[Group], versus: str, reps: int = BOOTSTRAP_REPS
) -> list[dict[str, Any]]:
    """Per task, the probability that a run of variant ``versus`` beats a run of each other
    learned-reward line of the task (:func:`improvement`).

    Raises:
        RlhpError: if no task has a line of variant ``versus``.
    """
    if not any(g.variant == versus for g in groups):
        known = ", ".join(sorted({g.variant for g in groups}))
        raise RlhpError(f"--versus {versus}: no runs of that variant (there are: {known})")
    scores = run_scores(groups)
    rows = []
    for task in sorted({g.task for g in groups}):
        mine = [g for g in groups if g.task == task and g.variant == versus]
        for ref in mine:
            for g in groups:
                if g.task != task or g is ref or g.labels is None:
                    continue
                p, low, high = improvement(scores[(task, ref.line)], scores[(task, g.line)], reps)
                rows.append({"env": task[0], "steps": task[1], "line": ref.line,
                             "other": g.line, "p": p, "low": low, "high": high})  # fmt: skip
    return rows


def improvement_markdown(rows: Sequence[dict[str, Any]]) -> str:
    lines = ["| task | steps | line | against | P(better) [95% CI] |", "|---|---:|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['steps']:,} | {r['line']} | {r['other']} | "
            f"{_ci(r['p'], r['low'], r['high'])} |"
        )
    return "\n".join(lines) + (
        "\n\nP(better): the probability that a run of the line scores above a run of the other "
        "(ties count half; the Mann–Whitney statistic, rliable's probability of improvement), "
        "with a 95% bootstrap interval over each side's runs.\n"
    )


def _algo(g: Group) -> str | None:
    algos = {r.summary.get("algo") for r in g.runs}
    return str(algos.pop()) if len(algos) == 1 else None


def run_scores(groups: Sequence[Group]) -> dict[tuple[tuple[str, int], str], list[float]]:
    """Each group's normalised scores, in the order of its runs (by seed).

    A run is scored against the true-reward runs of its own task, steps and algorithm where
    there are some (PEBBLE's SAC against SAC on the true reward), else against the ``true``
    baseline of the task.
    """
    random_return: dict[tuple[str, int], float] = {}
    true_return: dict[tuple[str, int], float] = {}
    by_algo: dict[tuple[tuple[str, int], str | None], float] = {}
    by_task: dict[tuple[str, int], list[RunRecord]] = defaultdict(list)
    for g in groups:
        by_task[g.task].extend(g.runs)
        if g.labels is not None:
            continue
        mean = _mean(r.summary.get("true_return") for r in g.runs)
        if g.variant == TRUE_VARIANT:
            true_return[g.task] = mean
        key = (g.task, _algo(g))
        if g.variant == TRUE_VARIANT or key not in by_algo:
            by_algo[key] = mean
    for task, runs in by_task.items():
        random_return[task] = _random_return(runs)
    out = {}
    for g in groups:
        lo = random_return[g.task]
        hi = by_algo.get((g.task, _algo(g)), true_return.get(g.task, math.nan))
        span = hi - lo
        runs = sorted(g.runs, key=lambda r: (_num(r.summary.get("seed")), str(r.path)))
        # A baseline that did not beat the random policy gives the scale nothing to stand on.
        out[(g.task, g.line)] = [
            (_num(r.summary.get("true_return")) - lo) / span if span > 0 else math.nan for r in runs
        ]
    return out


def aggregate_table(groups: Sequence[Group], reps: int = BOOTSTRAP_REPS) -> list[dict[str, Any]]:
    """One row per line (variant and labels) over every task that has it: IQM and mean of the
    normalised scores with stratified-bootstrap 95% intervals. Each task contributes the same
    number of runs (the fewest any of them has, lowest seeds first)."""
    scores = run_scores(groups)
    lines: dict[tuple[str, int | None], list[list[float]]] = defaultdict(list)
    names: dict[tuple[str, int | None], str] = {}
    for g in groups:
        if g.labels is None:  # a baseline (1.0 by definition)
            continue
        values = [x for x in scores[(g.task, g.line)] if math.isfinite(x)]
        if values:
            lines[(g.variant, g.labels)].append(values)
            names[(g.variant, g.labels)] = g.line
    rows = []
    for (variant, labels), per_task in sorted(
        lines.items(), key=lambda kv: (kv[0][1] or 0, kv[0][0])
    ):
        n = min(len(v) for v in per_task)
        matrix = np.array([v[:n] for v in per_task]).T  # (runs, tasks)
        est = intervals(matrix, reps)
        rows.append(
            {
                "variant": variant,
                "labels": labels if labels is not None else "",
                "tasks": len(per_task),
                "runs_per_task": n,
                "iqm": est["iqm"][0],
                "iqm_ci_low": est["iqm"][1],
                "iqm_ci_high": est["iqm"][2],
                "mean": est["mean"][0],
                "mean_ci_low": est["mean"][1],
                "mean_ci_high": est["mean"][2],
            }
        )
    return rows


def aggregate_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The aggregate table as Markdown."""
    head = (
        "| variant | labels | tasks | runs per task | IQM [95% CI] | mean [95% CI] |\n"
        "|---|---:|---:|---:|---|---|\n"
    )
    body = "\n".join(
        f"| {r['variant']} | {r['labels'] if r['labels'] != '' else '—'} | {r['tasks']} | "
        f"{r['runs_per_task']} | {_ci(r['iqm'], r['iqm_ci_low'], r['iqm_ci_high'])} | "
        f"{_ci(r['mean'], r['mean_ci_low'], r['mean_ci_high'])} |"
        for r in rows
    )
    note = (
        "\nNormalised scores over all tasks of a line; IQM: the mean of the middle 50% of the "
        "runs' scores; intervals: stratified bootstrap (runs resampled within each task, "
        f"{BOOTSTRAP_REPS:,} resamples; rliable, Agarwal et al. 2021).\n"
    )
    return head + body + "\n" + note


def score_table(groups: Sequence[Group], reps: int = BOOTSTRAP_REPS) -> list[dict[str, Any]]:
    """One row per group with the normalised score and costs (see the module docstring)."""
    all_scores = run_scores(groups)
    rows = []
    for g in groups:
        returns = [_num(r.summary.get("true_return")) for r in g.runs]
        scores = all_scores[(g.task, g.line)]
        wall = [_num(r.summary.get("wall_seconds")) / 60 for r in g.runs]
        timed = [run_human_time(r.path) for r in g.runs] if g.labels is not None else []
        human = [h for h in timed if h is not None]
        spent = sum(h.seconds for h in human)
        finite = np.array([x for x in scores if math.isfinite(x)])
        iqm = intervals(finite[:, None], reps)["iqm"] if finite.size else (math.nan,) * 3
        rows.append(
            {
                "task": g.task[0],
                "env_steps": g.task[1],
                "variant": g.variant,
                "labels": g.labels if g.labels is not None else "",
                "seeds": len(g.runs),
                "true_return_mean": _mean(returns),
                "true_return_std": _std(returns),
                "normalised_score_mean": _mean(scores),
                "normalised_score_std": _std(scores),
                "normalised_score_iqm": iqm[0],
                "iqm_ci_low": iqm[1],
                "iqm_ci_high": iqm[2],
                "labels_used_mean": _mean(r.summary.get("labels_used") for r in g.runs),
                "wall_minutes_mean": _mean(wall),
                "env_steps_per_second_mean": _mean(
                    r.summary.get("env_steps_per_second") for r in g.runs
                ),
                "reward_val_accuracy_mean": _mean(
                    r.summary.get("reward_val_accuracy") for r in g.runs
                ),
                "reward_true_correlation_mean": _mean(
                    r.summary.get("reward_true_correlation") for r in g.runs
                ),
                # A person's time for the labels (rlhp.experiments.human_time), and the share
                # of it the page timed (the rest is the cost model's).
                "human_minutes_mean": _mean(h.minutes for h in human) if human else math.nan,
                "human_time_measured_share": (
                    sum(h.measured_seconds for h in human) / spent if spent > 0 else math.nan
                ),
            }
        )
    return rows


def labels_to_goal(rows: Sequence[dict[str, Any]], goal: float = GOAL) -> list[dict[str, Any]]:
    """Per task and learned variant with at least two label budgets: the fewest labels from
    which the normalised score stays at or above ``goal`` at every larger budget of the grid,
    once by IQM and once by mean over seeds; ``None`` where no such budget was measured (the
    largest budget misses the goal). Issue 13 asks for 0.9 (the default), issue 12 for 0.8.

    A budget that reaches the goal while a larger one falls below it does not count: with a
    few seeds a single lucky budget would otherwise decide.
    """
    by_line: dict[tuple[str, int, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r["labels"] != "":
            by_line[(r["task"], r["env_steps"], r["variant"])].append(r)
    out = []
    for (task, steps, variant), line in sorted(by_line.items()):
        if len(line) < 2:
            continue
        line = sorted(line, key=lambda r: int(r["labels"]))
        out.append(
            {
                "task": task,
                "env_steps": steps,
                "variant": variant,
                "budgets": [(int(r["labels"]), r["normalised_score_iqm"]) for r in line],
                "labels_to_goal_iqm": _fewest_from(line, "normalised_score_iqm", goal),
                "labels_to_goal_mean": _fewest_from(line, "normalised_score_mean", goal),
            }
        )
    return out


def _fewest_from(line: Sequence[dict[str, Any]], key: str, goal: float) -> int | None:
    """The smallest budget of ``line`` (sorted by labels) from which ``key`` stays ≥ goal."""
    found = fewest_reaching([(int(r["labels"]), r[key]) for r in line], goal)
    return None if found is None else int(found)


def fewest_reaching(points: Sequence[tuple[float, float]], goal: float) -> float | None:
    """The smallest budget of ``(budget, score)`` points (sorted by budget) from which the
    score is ≥ ``goal`` at that budget and every larger one; None if the largest misses it."""
    found = None
    for budget, score in reversed(points):
        if not (math.isfinite(score) and score >= goal):
            break
        found = budget
    return found


def goal_cell(found: float | None, smallest: float, largest: float) -> str:
    """A labels-to-goal cell: ``> largest`` when not reached, ``≤ smallest`` when reached
    already at the smallest budget, else the budget."""

    def text(x: float) -> str:
        return str(int(x)) if float(x).is_integer() else f"{x:g}"

    if found is None:
        return f"> {text(largest)}"
    return f"≤ {text(found)}" if found == smallest else text(found)


def goal_markdown(rows: Sequence[dict[str, Any]], goal: float = GOAL) -> str:
    """The labels-to-goal table as Markdown."""
    head = (
        f"| task | steps | variant | IQM at each budget | labels to {goal:g} (IQM) | "
        f"labels to {goal:g} (mean) |\n|---|---:|---|---|---:|---:|\n"
    )

    def cell(n: int | None, budgets: list[tuple[int, float]]) -> str:
        return goal_cell(n, budgets[0][0], budgets[-1][0])

    body = "\n".join(
        f"| {r['task']} | {r['env_steps']:,} | {r['variant']} | "
        + ", ".join(f"{b}: {_fmt(s, 2)}" for b, s in r["budgets"])
        + f" | {cell(r['labels_to_goal_iqm'], r['budgets'])} | "
        f"{cell(r['labels_to_goal_mean'], r['budgets'])} |"
        for r in rows
    )
    note = (
        f"\nThe fewest labels of the grid from which the normalised score (IQM, or mean, over "
        f"seeds) is at least {goal:g} at that budget and every larger one; > N: not reached "
        "at the largest budget N; ≤ N: already at the smallest.\n"
    )
    return head + body + "\n" + note


def write_table_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """The score table as CSV (empty cells for values that do not exist)."""
    _write_csv(path, TABLE_COLUMNS, rows)


def _write_csv(path: Path, columns: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> None:
    """``columns`` of ``rows`` as CSV, a value that does not exist as an empty cell."""
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(columns))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _csv_value(row[k]) for k in columns})


def table_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The score table as Markdown, with mean ± std over seeds."""
    head = (
        "| task | steps | variant | labels | seeds | true return | normalised score | "
        "IQM [95% CI] | labels used | a person's min | wall (min) | steps/s | "
        "reward val. acc. | r̂–r corr. |\n"
        "|---|---:|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|\n"
    )
    lines = []
    for r in rows:
        lines.append(
            "| "
            + " | ".join(
                [
                    str(r["task"]),
                    f"{r['env_steps']:,}",
                    str(r["variant"]),
                    str(r["labels"]) if r["labels"] != "" else "—",
                    str(r["seeds"]),
                    _pm(r["true_return_mean"], r["true_return_std"], 1),
                    _pm(r["normalised_score_mean"], r["normalised_score_std"], 2),
                    _ci(r["normalised_score_iqm"], r["iqm_ci_low"], r["iqm_ci_high"]),
                    _fmt(r["labels_used_mean"], 0),
                    _fmt(r["human_minutes_mean"], 1),
                    _fmt(r["wall_minutes_mean"], 1),
                    _fmt(r["env_steps_per_second_mean"], 0),
                    _fmt(r["reward_val_accuracy_mean"], 2),
                    _fmt(r["reward_true_correlation_mean"], 2),
                ]
            )
            + " |"
        )
    note = (
        "\nNormalised score: (R − R_random) / (R_true − R_random) of the final true return, "
        "R_true the mean of the true-reward runs of the same task and steps (and algorithm, "
        "where there are such runs); mean ± std over seeds; IQM with its stratified-bootstrap "
        "95% interval (rliable); — where there is no baseline or it did not beat the random "
        "policy. A person's minutes: the labels' time, as the labelling page timed each answer, "
        "else 4 s a pair (a ranking of K: 1 + 0.75 (K − 2) pairs' worth), and for each clip "
        "of a query that asks for them 2 s of moments, 2 s of ratings, 5 s of corrections.\n"
    )
    return head + "\n".join(lines) + "\n" + note


def plot_curves(
    groups: Sequence[Group],
    path_stem: Path,
    title: str = "",
    curve_of: Callable[[RunRecord], np.ndarray] = lambda run: run.curve,
    ylabel: str = "true return",
    random_line: bool = True,
) -> list[Path]:
    """Learning curves (true return vs env steps), one panel per task, one line per group.

    The line is the mean over seeds, the band ± one standard deviation (a run's curve is
    interpolated onto the common evaluation steps of its group, within the steps it covers).
    The random policy's return is a dotted grey line. Writes ``path_stem.png`` and ``.svg``.
    ``curve_of``, ``ylabel`` and ``random_line`` plot another of the runs' curves the same way.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    tasks = sorted({g.task for g in groups})
    if not tasks:
        raise RlhpError("no finished runs to plot")
    ncols = min(4, len(tasks))
    nrows = math.ceil(len(tasks) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.6 * nrows), squeeze=False)
    lines = sorted({g.line for g in groups}, key=lambda s: (s != "true reward", s))
    colours = {line: plt.get_cmap("tab10")(i % 10) for i, line in enumerate(lines)}
    for ax, task in zip(axes.flat, tasks, strict=False):
        task_groups = [g for g in groups if g.task == task]
        for g in task_groups:
            steps, mean, std = _mean_curve([curve_of(r) for r in g.runs])
            if steps.size == 0:
                continue
            style: dict[str, Any] = {
                "color": colours[g.line],
                "lw": 2 if g.variant == TRUE_VARIANT else 1.6,
            }
            if g.variant == TRUE_VARIANT:
                style["ls"] = "--"
            n = sum(1 for r in g.runs if len(curve_of(r)))
            ax.plot(steps, mean, label=f"{g.line} (n={n})", **style)
            if len(g.runs) > 1:
                ax.fill_between(steps, mean - std, mean + std, color=colours[g.line], alpha=0.18)
        random = _random_return([r for g in task_groups for r in g.runs])
        if random_line and math.isfinite(random):
            ax.axhline(random, color="grey", ls=":", lw=1, label="random policy")
        ax.set_title(f"{task[0]} ({task[1]:,} steps)", fontsize=10)
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))
        ax.set_xlabel("env steps")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    for ax in list(axes.flat)[len(tasks) :]:
        ax.set_visible(False)
    if title:  # wrapped to the figure's width: one panel is narrow
        fig.suptitle(textwrap.fill(title, width=45 * ncols), fontsize=11)
    return _save(fig, path_stem)


def score_panels(
    rows: Sequence[dict[str, Any]], aggregate: Sequence[dict[str, Any]]
) -> list[tuple[str, list[dict[str, Any]], str]]:
    """The panels of the score-vs-labels figure: ``(title, rows, score key)``, one per task with
    learned-reward rows, then one over all tasks with only the budgets every task has (a point
    from some of the tasks would join a line that is all of them elsewhere)."""
    learned = [r for r in rows if r["labels"] != "" and math.isfinite(r["normalised_score_iqm"])]
    panels: list[tuple[str, list[dict[str, Any]], str]] = []
    for task in sorted({(r["task"], r["env_steps"]) for r in learned}):
        task_rows = [r for r in learned if (r["task"], r["env_steps"]) == task]
        panels.append((f"{task[0]} ({task[1]:,} steps)", task_rows, "normalised_score_iqm"))
    every = [dict(r, task="all") for r in aggregate if r["tasks"] == len(panels)]
    if len(panels) > 1 and every:
        panels.append(("all tasks", every, "iqm"))
    return panels


def plot_score_vs_labels(
    rows: Sequence[dict[str, Any]],
    aggregate: Sequence[dict[str, Any]],
    path_stem: Path,
    goal: float | None = None,
    human_time: bool = False,
) -> list[Path]:
    """Normalised score (IQM with its 95% interval) against the label budget: one panel per
    task and one over all tasks, one line per variant; 1.0 is the true-reward baseline, a
    dotted line the ``goal`` where one is given. With ``human_time``, against a person's
    minutes for those labels instead (per task only: tasks' labels cost different times).
    Writes ``path_stem.png`` and ``.svg``; nothing (``[]``) without learned-reward rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = score_panels(rows, aggregate)
    if human_time:
        panels = [
            (title, [r for r in panel if math.isfinite(r.get("human_minutes_mean", math.nan))], key)
            for title, panel, key in panels
            if key != "iqm"
        ]
        panels = [p for p in panels if p[1]]
    if not panels:
        return []
    variants = sorted({r["variant"] for _, panel_rows, _ in panels for r in panel_rows})
    colours = {v: plt.get_cmap("tab10")(i % 10) for i, v in enumerate(variants)}
    fig, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 3.6), squeeze=False)
    for ax, (title, panel_rows, key) in zip(axes.flat, panels, strict=True):
        low_key, high_key = ("iqm_ci_low", "iqm_ci_high")
        for variant in variants:
            pts = sorted(
                (float(r["human_minutes_mean"]) if human_time else int(r["labels"]), r)
                for r in panel_rows
                if r["variant"] == variant
            )
            if not pts:
                continue
            x = np.array([p[0] for p in pts])
            y = np.array([p[1][key] for p in pts])
            lo = np.array([p[1][low_key] for p in pts])
            hi = np.array([p[1][high_key] for p in pts])
            ax.errorbar(x, y, yerr=[y - lo, hi - y], marker="o", capsize=3, lw=1.6,
                        color=colours[variant], label=variant)  # fmt: skip
        ax.axhline(1.0, color="black", ls="--", lw=1, label="true reward")
        ax.axhline(0.0, color="grey", ls=":", lw=1, label="random policy")
        if goal is not None:
            ax.axhline(goal, color="tab:red", ls=":", lw=1, label=f"goal {goal:g}")
        ax.set_xscale("log")
        if human_time:  # each run's minutes, as numbers (no powers of ten)
            minutes: list[float] = []
            for m in sorted(float(f"{r['human_minutes_mean']:.2g}") for r in panel_rows):
                if not minutes or m >= 1.15 * minutes[-1]:  # no two labels on one spot
                    minutes.append(m)
            ax.set_xticks(minutes, [f"{m:g}" for m in minutes])
            ax.minorticks_off()
            ax.set_xlabel("a person's minutes for the labels")
        else:
            budgets = sorted({int(r["labels"]) for r in panel_rows})
            ax.set_xticks(budgets, [str(b) for b in budgets])
            ax.minorticks_off()
            ax.set_xlabel("labels")
        ax.set_title(title, fontsize=10)
        ax.set_ylabel("normalised score (IQM, 95% CI)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return _save(fig, path_stem)


def _save(fig: Any, path_stem: Path) -> list[Path]:
    """Write a figure as ``path_stem.png`` and ``.svg`` and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    paths = [path_stem.with_suffix(".png"), path_stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=120)
    fig.savefig(paths[1])
    plt.close(fig)
    return paths


@dataclass
class ReportResult:
    """What ``make_report`` wrote and from how many runs."""

    figures: list[Path]
    table_csv: Path
    table_md: Path
    rows: list[dict[str, Any]]
    n_runs: int
    unfinished: list[Path]
    mixed_machines: bool = False


def make_report(
    dirs: Sequence[str | Path],
    out: str | Path,
    title: str = "",
    reps: int = BOOTSTRAP_REPS,
    goal: float = GOAL,
    renames: Mapping[str, str] | None = None,
    versus: str | None = None,
) -> ReportResult:
    """Find the runs under ``dirs`` and write the figure and the score table into ``out``.

    Writes ``learning_curves.png|.svg`` (and ``reward_correlation.png|.svg`` where runs recorded
    r̂'s correlation with the true reward at each evaluation), ``scores.csv`` and ``scores.md`` (per task, and over
    all tasks: ``aggregate.csv``), and ``scores_vs_labels.png|.svg`` and
    ``scores_vs_human_time.png|.svg`` (against a person's minutes for the labels:
    :mod:`rlhp.experiments.human_time`) where there are learned-reward runs; where a variant ran at two or more label budgets, the labels it needs
    to reach ``goal`` (``labels_to_goal.csv`` and a section of ``scores.md``); where the runs
    recorded more than one machine, a section naming them.

    ``renames`` maps variant names to others, so that cells a sweep named apart are one line
    (``{"trpo-init350": "trpo-half"}``: 350 of 700 labels on random clips is the curve's 700).
    ``versus`` names a variant (the full method of an ablation grid) to compare with every other
    learned-reward line of its task: the probability that it does better (a section of
    ``scores.md`` and ``improvement.csv``).

    Raises:
        RlhpError: if a directory is missing or holds no finished run, or a name to rename
            is no run's variant.
    """
    runs, unfinished = find_runs(dirs)
    if not runs:
        raise RlhpError(f"no finished runs (summary.json) under {', '.join(map(str, dirs))}")
    rename_variants(runs, renames or {})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    groups = group_runs(runs)
    figures = plot_curves(groups, out / "learning_curves", title)
    drifting = [g for g in groups if any(len(r.reward_curve) for r in g.runs)]
    if drifting:
        figures += plot_curves(
            drifting,
            out / "reward_correlation",
            title,
            curve_of=lambda run: run.reward_curve,
            ylabel="r̂–r correlation, policy's states",
            random_line=False,
        )
    rows = score_table(groups, reps)
    aggregate = aggregate_table(groups, reps)
    figures += plot_score_vs_labels(rows, aggregate, out / "scores_vs_labels", goal)
    figures += plot_score_vs_labels(
        rows, aggregate, out / "scores_vs_human_time", goal, human_time=True
    )
    to_goal = labels_to_goal(rows, goal)
    better = improvement_table(groups, versus, reps) if versus else []
    table_csv, table_md = out / "scores.csv", out / "scores.md"
    write_table_csv(rows, table_csv)
    _write_csv(out / "aggregate.csv", AGGREGATE_COLUMNS, aggregate)
    text = table_markdown(rows)
    if aggregate:
        text += "\n### Over all tasks\n\n" + aggregate_markdown(aggregate)
    if to_goal:
        text += f"\n### Labels to reach {goal:g}\n\n" + goal_markdown(to_goal, goal)
        with (out / "labels_to_goal.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=GOAL_COLUMNS)
            writer.writeheader()
            for row in to_goal:
                budgets = " ".join(f"{b}:{_csv_value(x)}" for b, x in row["budgets"])
                writer.writerow({**row, "budgets": budgets})
    if better:
        text += f"\n### Probability that {versus} does better\n\n" + improvement_markdown(better)
        _write_csv(out / "improvement.csv", list(better[0]), better)
    mixed = machines_markdown(groups)
    if mixed:
        text += "\n### Machines\n\n" + mixed
    table_md.write_text(text)
    return ReportResult(figures, table_csv, table_md, rows, len(runs), unfinished, bool(mixed))


def machine_label(summary: Mapping[str, Any]) -> str | None:
    """One line for where a run ran (its ``summary.json``'s ``machine``), or None if it does
    not say (runs before 2026-12-20)."""
    m = summary.get("machine")
    if not isinstance(m, dict) or not m.get("cpu"):
        return None
    return (
        f"{m['cpu']}, torch {m.get('torch', '?')} ({m.get('torch_cpu_capability', '?')}), "
        f"Python {m.get('python', '?')}"
    )


def machines_markdown(groups: Sequence[Group]) -> str:
    """A section naming the machines of the groups' runs, empty unless they ran on more than one.

    A ``--sync`` run is the same for a seed only on one CPU and software stack (another CPU's
    float kernels can give another run), so a table whose runs ran on several is flagged, with
    how many runs of each task ran where.
    """
    where: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    unknown = 0
    for g in groups:
        env, steps = g.task
        for run in g.runs:
            label = machine_label(run.summary)
            if label is None:
                unknown += 1
            else:
                where[label][f"{env} {steps:,}"] += 1
    if len(where) < 2:
        return ""
    lines = [
        f"These runs ran on {len(where)} machines or software stacks; a seed's `--sync` run "
        "is the same only on one, so compare scores across them with care.\n"
    ]
    for label, tasks in sorted(where.items()):
        counts = ", ".join(f"{task}: {n}" for task, n in sorted(tasks.items()))
        lines.append(f"- {label}: {counts}")
    if unknown:
        lines.append(f"- not recorded: {unknown} run(s)")
    return "\n".join(lines) + "\n"


def _mean_curve(curves: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    curves = [c for c in curves if len(c)]
    if not curves:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    grid = np.unique(np.concatenate([c[:, 0] for c in curves]))
    # Only where every seed has data: beyond a seed's last evaluation it says nothing.
    grid = grid[(grid >= max(c[0, 0] for c in curves)) & (grid <= min(c[-1, 0] for c in curves))]
    if grid.size == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    values = np.stack([np.interp(grid, c[:, 0], c[:, 1]) for c in curves])
    return grid, values.mean(axis=0), values.std(axis=0)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def _num(value: Any) -> float:
    try:
        return float(value) if value is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def _mean(values: Iterable[Any]) -> float:
    xs = [x for x in map(_num, values) if math.isfinite(x)]
    return float(np.mean(xs)) if xs else math.nan


def _std(values: Iterable[Any]) -> float:
    xs = [x for x in map(_num, values) if math.isfinite(x)]
    return float(np.std(xs)) if len(xs) > 1 else math.nan


def _fmt(x: float, digits: int) -> str:
    return f"{x:,.{digits}f}" if math.isfinite(x) else "—"


def _ci(point: float, low: float, high: float, digits: int = 2) -> str:
    if not math.isfinite(point):
        return "—"
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def _pm(mean: float, std: float, digits: int) -> str:
    if not math.isfinite(mean):
        return "—"
    return _fmt(mean, digits) + (f" ± {std:.{digits}f}" if math.isfinite(std) else "")


def _csv_value(x: Any) -> Any:
    if isinstance(x, float):
        return "" if not math.isfinite(x) else round(x, 6)
    return x
