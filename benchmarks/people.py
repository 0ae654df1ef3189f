"""Issue 12's comparisons, read from the cells of ``benchmarks/specs/people.yaml``.

Three tables (normalised score: 0 the random policy, 1 the true-reward baseline of the same task,
steps and seeds; IQM with its stratified-bootstrap 95% interval, as ``rlhp report``):

1. **Ranking 4 clips vs pairs** at the same number of clips watched. Cost models side by side:
   clips watched (a ranking of 4 shows 4, a pair 2) and a person's effort counted in pairs, a
   ranking of 4 taken as 2.5 pairs (the issue's "about 2-3"). Labels-to-0.8: the smallest budget
   of the grid from which the IQM is at least 0.8 at every larger budget, per cost model.
2. **Three labellers, one random**: reliability-weighted (rlhp's default) vs unweighted
   (``--equal-labellers``) vs one perfect labeller, and each member's estimated error rate (the
   final reward model's) against the truth (an oracle answers at random never: ε = 0; the random
   member always: ε = 1).
3. **Demonstrations + 350 labels** vs 350 and 700 labels alone, per task; and the same
   demonstrations as preferences only (``--bc-epochs 0``: no behaviour cloning).

    python benchmarks/people.py runs/ablations --out docs/img/people
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from rlhp.experiments.report import (
    TRUE_VARIANT,
    fewest_reaching,
    find_runs,
    goal_cell,
    group_runs,
    intervals,
    run_scores,
)
from rlhp.store import Store

# A person's effort for one ranking of 4, in pairs (the issue: "about as much as 2-3 pairs").
RANKING_4_IN_PAIRS = 2.5
GOAL = 0.8


def _iqm(scores: list[float]) -> tuple[float, float, float]:
    finite = np.array([s for s in scores if math.isfinite(s)])
    if finite.size == 0:
        return (math.nan,) * 3
    return intervals(finite[:, None])["iqm"]


def _fmt(ci: tuple[float, float, float]) -> str:
    if not math.isfinite(ci[0]):
        return "–"
    return f"{ci[0]:.2f} [{ci[1]:.2f}, {ci[2]:.2f}]"


def _rows(root: Path, env: str) -> dict[tuple[str, int | None], dict]:
    """Every finished variant × budget of one task: seeds, returns, scores."""
    runs, _ = find_runs([root / env])
    groups = group_runs(runs)
    scores = run_scores(groups)
    out = {}
    for g in groups:
        s = scores[(g.task, g.line)]
        out[(g.variant, g.labels)] = {
            "seeds": len(g.runs),
            "scores": s,
            "iqm": _iqm(s),
            "returns": [float(r.summary["true_return"]) for r in g.runs],
            "paths": [r.path for r in g.runs],
        }
    return out


def ranking_table(rows: dict) -> tuple[str, list[dict]]:
    lines = [
        "| method | queries | clips watched | effort (pairs) | seeds | normalised score IQM [95% CI] | per seed |",
        "|---|---|---|---|---|---|---|",
    ]
    data = []
    for variant, per_query, effort in (("full", 2, 1.0), ("rank-4", 4, RANKING_4_IN_PAIRS)):
        for (v, labels), row in sorted(rows.items(), key=lambda kv: kv[0][1] or 0):
            if v != variant:
                continue
            entry = {
                "method": "pairs" if v == "full" else "rank 4",
                "queries": labels,
                "clips": labels * per_query,
                "effort_pairs": labels * effort,
                "seeds": row["seeds"],
                "iqm": row["iqm"],
                "scores": row["scores"],
            }
            data.append(entry)
            seeds = ", ".join(f"{s:.2f}" for s in row["scores"])
            lines.append(
                f"| {entry['method']} | {labels} | {entry['clips']} | {entry['effort_pairs']:g} "
                f"| {row['seeds']} | {_fmt(row['iqm'])} | {seeds} |"
            )
    lines += [
        "",
        f"| method | IQM ≥ {GOAL} from (clips watched) | from (effort in pairs) |",
        "|---|---|---|",
    ]
    for method in ("pairs", "rank 4"):
        mine = sorted((d for d in data if d["method"] == method), key=lambda d: d["clips"])
        if mine:
            lines.append(
                f"| {method} | {_fewest(mine, 'clips')} | {_fewest(mine, 'effort_pairs')} |"
            )
    lines.append(
        f"\nThe fewest clips (or pairs' worth of effort) from which the IQM is ≥ {GOAL} at that "
        "budget and every larger one of the grid (as `rlhp report --goal`); ≤ N: already at "
        "the smallest budget N; > N: not at the largest."
    )
    return "\n".join(lines), data


def _fewest(line: list[dict], cost: str) -> str:
    """The smallest budget of ``line`` (sorted) from which every larger one reaches the goal,
    by ``rlhp report``'s rule."""
    found = fewest_reaching([(d[cost], d["iqm"][0]) for d in line], GOAL)
    return goal_cell(found, line[0][cost], line[-1][cost])


def labeller_table(rows: dict) -> tuple[str, list[dict]]:
    lines = [
        "| labellers | labels | seeds | normalised score IQM [95% CI] | per seed | estimated ε per member (mean over seeds) |",
        "|---|---|---|---|---|---|",
    ]
    data = []
    names = {
        "full": "one perfect labeller",
        "crowd": "oracle, oracle, random: weighted",
        "crowd-unweighted": "oracle, oracle, random: unweighted",
    }
    for variant, name in names.items():
        budgets = [k for k in rows if k[0] == variant and k[1] == 700]
        if not budgets:
            continue
        row = rows[budgets[0]]
        rates: dict[str, list[float]] = {}
        for path in row["paths"]:
            with Store(path, create=False) as store:
                model = store.latest_model()
            for member in (model or {}).get("metrics", {}).get("labellers", []):
                rates.setdefault(member["labeller"], []).append(float(member["error_rate"]))
        eps = ", ".join(f"{m} {np.mean(v):.2f}" for m, v in sorted(rates.items())) or "–"
        seeds = ", ".join(f"{s:.2f}" for s in row["scores"])
        lines.append(f"| {name} | 700 | {row['seeds']} | {_fmt(row['iqm'])} | {seeds} | {eps} |")
        data.append({"variant": variant, "iqm": row["iqm"], "scores": row["scores"],
                     "error_rates": rates})  # fmt: skip
    lines.append("\nTruth: an oracle member's ε is 0, the random member's 1.")
    return "\n".join(lines), data


def demos_table(rows_by_env: dict[str, dict]) -> tuple[str, list[dict]]:
    lines = [
        "| task | training signal | seeds | normalised score IQM [95% CI] | per seed |",
        "|---|---|---|---|---|",
    ]
    data = []
    for env, rows in rows_by_env.items():
        for key, name in (
            (("full", 350), "350 labels"),
            (("demos", 350), "10 demos + 350 labels"),
            (("demos-no-bc", 350), "10 demos, preferences only (no cloning) + 350 labels"),
            (("full", 700), "700 labels"),
        ):
            row = rows.get(key)
            if row is None:
                continue
            seeds = ", ".join(f"{s:.2f}" for s in row["scores"])
            lines.append(f"| {env} | {name} | {row['seeds']} | {_fmt(row['iqm'])} | {seeds} |")
            data.append({"env": env, "signal": name, "iqm": row["iqm"], "scores": row["scores"]})
    return "\n".join(lines), data


def plot_ranking(data: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for ax, cost, label in ((axes[0], "clips", "clips watched"),
                            (axes[1], "effort_pairs", "effort, in pairs (rank 4 = 2.5)")):  # fmt: skip
        for method, colour in (("pairs", "tab:blue"), ("rank 4", "tab:orange")):
            mine = sorted((d for d in data if d["method"] == method), key=lambda d: d[cost])
            if not mine:
                continue
            x = [d[cost] for d in mine]
            y = np.array([d["iqm"] for d in mine])
            ax.plot(x, y[:, 0], "o-", color=colour, label=method)
            ax.fill_between(x, y[:, 1], y[:, 2], color=colour, alpha=0.15)
        ax.axhline(1.0, color="grey", lw=0.8, ls="--")
        ax.axhline(GOAL, color="grey", lw=0.8, ls=":")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("normalised score (IQM, 95% CI)")
    axes[0].legend()
    fig.suptitle("HalfCheetah-v5, 150k steps: ranking 4 clips vs pairs")
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(path.with_suffix(f".{ext}"), dpi=120)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path, help="the sweep's --out (runs/ablations)")
    ap.add_argument("--out", type=Path, default=Path("docs/img/people"))
    args = ap.parse_args()
    envs = [p.name for p in sorted(args.root.iterdir()) if p.is_dir() and p.name != "logs"]
    rows_by_env = {env: _rows(args.root, env) for env in envs}
    rows_by_env = {e: r for e, r in rows_by_env.items() if (TRUE_VARIANT, None) in r}
    cheetah = rows_by_env.get("HalfCheetah-v5", {})
    text_r, data_r = ranking_table(cheetah)
    text_l, data_l = labeller_table(cheetah)
    text_d, data_d = demos_table(rows_by_env)
    args.out.mkdir(parents=True, exist_ok=True)
    if data_r:
        plot_ranking(data_r, args.out / "ranking_vs_pairs")
    report = "\n\n".join(
        ["## Ranking 4 clips vs pairs (HalfCheetah-v5)", text_r,
         "## Three labellers, one random (HalfCheetah-v5)", text_l,
         "## Demonstrations + labels", text_d]
    )  # fmt: skip
    (args.out / "people.md").write_text(report + "\n")
    payload = {"ranking": data_r, "labellers": data_l, "demos": data_d}
    (args.out / "people.json").write_text(json.dumps(payload, indent=2, default=str) + "\n")
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
