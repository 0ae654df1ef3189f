"""A crowd with bad members, read from the cells of ``benchmarks/specs/crowd.yaml``.

Two tables:

1. **Score** (normalised: 0 the random policy, 1 the true-reward baseline of the same seed and
   steps; IQM with its stratified-bootstrap 95% interval, as ``rlhp report``): the crowd
   weighted by rlhp's crowd model, unweighted, one perfect labeller with the same labels, and
   the two careful members alone with their share; the probability that weighted beats each.
2. **Each member as the crowd model saw them** at the end of each weighted run: its confusion
   (α: says left when left is better; β: says right when right is better), error rate and flag,
   against the truth (careful: α = β = 1; random: ½, ½; flipping: 0, 0; always left: 1, 0).

    python benchmarks/crowd.py runs/crowd --out benchmarks/results/crowd
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from rlhp.experiments.report import find_runs, group_runs, improvement, intervals, run_scores
from rlhp.store import Store

NAMES = {
    "full": "one perfect labeller",
    "crowd": "the crowd, weighted by the crowd model",
    "crowd-unweighted": "the crowd, unweighted",
    "good-alone": "the two careful members alone",
}
# What each simulated member's confusion is (α, β) and what the crowd model should say of it.
TRUTH = {
    "oracle": ((1.0, 1.0), None),
    "random": ((0.5, 0.5), "answers at random"),
    "flip": ((0.0, 0.0), "flips answers"),
    "left": ((1.0, 0.0), "always answers left"),
}


def _fmt(ci: tuple[float, float, float]) -> str:
    return "–" if not math.isfinite(ci[0]) else f"{ci[0]:.2f} [{ci[1]:.2f}, {ci[2]:.2f}]"


def read(root: Path) -> dict:
    runs, _ = find_runs(sorted(p for p in root.iterdir() if p.is_dir()))
    groups = group_runs(runs)
    scores = run_scores(groups)
    out: dict = {"variants": {}, "members": []}
    for g in groups:
        s = [float(v) for v in scores[(g.task, g.line)]]
        seeds = [int(r.summary.get("seed", -1)) for r in g.runs]
        out["variants"][g.variant] = {
            "task": g.task[0], "labels": g.labels, "seeds": seeds, "scores": s,
            "iqm": intervals(np.asarray(s)[:, None])["iqm"] if s else (math.nan,) * 3,
        }  # fmt: skip
        if g.variant != "crowd":
            continue
        for r in g.runs:
            with Store(r.path, create=False) as store:
                latest = store.latest_model()
            for m in (latest or {}).get("metrics", {}).get("labellers", []):
                kind = m["labeller"].rsplit("-", 1)[0]
                out["members"].append({"seed": int(r.summary.get("seed", -1)), "kind": kind, **m})
    return out


def markdown(data: dict) -> str:
    v = data["variants"]
    lines = [
        "| labellers | labels | seeds | normalised score IQM [95% CI] | per seed | P(weighted better) |",
        "|---|---|---|---|---|---|",
    ]
    weighted = v.get("crowd", {}).get("scores", [])
    for key in ("full", "crowd", "crowd-unweighted", "good-alone"):
        if key not in v:
            continue
        row = v[key]
        p = (
            "–"
            if key == "crowd" or not weighted
            else f"{improvement(weighted, row['scores'])[0]:.2f}"
        )
        per = ", ".join(f"{s:.2f}" for s in row["scores"])
        lines.append(
            f"| {NAMES[key]} | {row['labels']} | {len(row['scores'])} | {_fmt(row['iqm'])} "
            f"| {per} | {p} |"
        )
    lines += [
        "",
        "| member | truth (α, β) | estimated α | estimated β | error rate | flagged as (per seed) |",
        "|---|---|---|---|---|---|",
    ]
    kinds: dict[str, list[dict]] = {}
    for m in data["members"]:
        kinds.setdefault(m["kind"], []).append(m)
    for kind, ms in kinds.items():
        (ta, tb), _ = TRUTH.get(kind, ((math.nan, math.nan), None))
        ms = sorted(ms, key=lambda m: (m["seed"], m["labeller"]))

        def each(key: str, ms: list[dict] = ms) -> str:
            return ", ".join("–" if m.get(key) is None else f"{m[key]:.2f}" for m in ms)

        flags = ", ".join(m.get("flag") or "none" for m in ms)
        lines.append(
            f"| {kind} | {ta:g}, {tb:g} | {each('p_left_when_left')} | "
            f"{each('p_right_when_right')} | {each('error_rate')} | {flags} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path, help="the sweep's --out")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/crowd"))
    args = ap.parse_args()
    data = read(args.root)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "crowd.json").write_text(json.dumps(data, indent=1, default=float) + "\n")
    text = markdown(data)
    (args.out / "crowd.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
