"""Does a run's r̂ rank other behaviours as the true reward does? Policies of several runs,
each scored by the true reward and by one learned-reward run's final r̂.

    python benchmarks/cross_reward.py runs/hopper-long/Hopper-v5/labels700-full-s0 \\
        runs/hopper-long/Hopper-v5/true-s0 runs/hopper-long/Hopper-v5/labels700-full-s0

The first run gives r̂ (its newest checkpoint's reward model); every run after it gives a
policy (its newest checkpoint), which plays ``--episodes`` episodes of the task's horizon
(episode ``k`` from seed ``--seed + k``, the same seeds for every policy). Per policy: the mean
true return, the mean r̂ return (r̂ as the agent received it: normalised to the run's scale),
r̂'s agreement with the true reward per step, and the share of steps after the task's own
termination or unhealthy (a fallen Hopper: ``info["task_terminated"]``, or no healthy reward).

A learned-reward agent that scores low on the true reward can have found what its r̂ pays
for (r̂ then ranks its behaviour above a better one's: the reward is wrong off the labels'
data), or failed to find what r̂ pays for (r̂ ranks the better behaviour higher: the agent is
the problem). This tells the two apart.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from common import machine, write_result

if TYPE_CHECKING:
    from rlhp.reward import RewardModel


def rollouts(run_dir: Path, episodes: int, seed: int) -> list[dict[str, np.ndarray]]:
    """``episodes`` episodes of a run's newest policy: observations, actions, true rewards."""
    from rlhp.readers.api import load

    run = load(run_dir)
    env = run.preset.make_env()
    out = []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            o, a, r, fallen = [], [], [], []
            done = False
            while not done:
                action = run.predict(obs)
                o.append(obs)
                a.append(action)
                obs, _, terminated, truncated, info = env.step(action)
                r.append(info["true_reward"])
                # The task's own end (a fall), whether or not the env is set to end there:
                # MuJoCo's walkers pay no healthy reward while unhealthy.
                fallen.append(
                    bool(info.get("task_terminated", False)) or info.get("reward_survive", 1) == 0
                )
                done = terminated or truncated
            out.append(
                {
                    "obs": np.stack(o),
                    "actions": np.stack(a),
                    "r": np.array(r),
                    "fallen": np.array(fallen),
                }
            )
    finally:
        env.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("reward_run", type=Path, help="the learned-reward run whose r̂ scores")
    p.add_argument("policy_runs", nargs="+", type=Path, help="runs whose policies are scored")
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=555_000)
    p.add_argument(
        "--reward-versions",
        type=str,
        default=None,
        help="score with these reward versions of the reward run (e.g. 1,10,last) instead of its "
        "newest checkpoint's",
    )
    p.add_argument("--out", type=Path, default=None, help="write the table as JSON here")
    a = p.parse_args()
    if a.episodes < 1:
        raise SystemExit(f"--episodes must be positive, got {a.episodes}")
    from rlhp.core.errors import RlhpError
    from rlhp.readers.api import load

    try:
        model = load(a.reward_run).reward_model
        if model is None:
            raise SystemExit(
                f"{a.reward_run} trained on the true reward: it has no r̂ to score with"
            )
        versions = reward_versions(a.reward_run, a.reward_versions)
        episodes = {run_dir: rollouts(run_dir, a.episodes, a.seed) for run_dir in a.policy_runs}
    except RlhpError as exc:
        raise SystemExit(str(exc)) from None
    rows = []
    print(f"r̂ of {a.reward_run}")
    print("| policy | r̂ version | true return | r̂ return | r̂–r per step | steps fallen |")
    print("|---|---|---:|---:|---:|---:|")
    for version in versions:
        if version is not None:
            model.load(version)
        for run_dir, eps in episodes.items():
            rows.append(score(model, run_dir, eps, version))
    result = {"reward_run": str(a.reward_run), "episodes": a.episodes, "rows": rows}
    write_result(a.out, {**result, "machine": machine()})


def reward_versions(run_dir: Path, words: str | None) -> list[Path | None]:
    """The saved versions named by ``words`` ("1,10,last"); ``[None]``: the newest checkpoint's."""
    if not words:
        return [None]
    saved = sorted((run_dir / "models").glob("reward-v*.pt"))
    if not saved:
        raise SystemExit(f"{run_dir} has no saved reward versions (models/reward-v*.pt)")
    by_number = {int(path.stem.split("-v")[1]): path for path in saved}
    versions: list[Path | None] = []
    for word in words.split(","):
        if word != "last" and not word.isdigit():
            raise SystemExit(
                f"--reward-versions takes numbers or 'last' (e.g. 1,10,last), got {word!r}"
            )
        number = max(by_number) if word == "last" else int(word)
        if number not in by_number:
            raise SystemExit(f"no reward version {number}: there are 1 to {max(by_number)}")
        versions.append(by_number[number])
    return versions


def score(
    model: RewardModel, run_dir: Path, eps: list[dict[str, np.ndarray]], version: Path | None
) -> dict:
    """One policy's episodes under the true reward and under ``model``; prints the row."""
    r_hat = [model.predict(e["obs"], e["actions"]).astype(np.float64) for e in eps]
    r = np.concatenate([e["r"] for e in eps])
    flat = np.concatenate(r_hat)
    corr = float(np.corrcoef(flat, r)[0, 1]) if flat.std() > 0 and r.std() > 0 else float("nan")
    row = {
        "policy": str(run_dir),
        "reward_version": version.stem if version else "newest checkpoint",
        "true_return": float(np.mean([e["r"].sum() for e in eps])),
        "r_hat_return": float(np.mean([x.sum() for x in r_hat])),
        "per_step": corr,
        "fallen": float(np.concatenate([e["fallen"] for e in eps]).mean()),
    }
    print(
        f"| {run_dir} | {row['reward_version']} | {row['true_return']:.1f} | "
        f"{row['r_hat_return']:.1f} | {corr:.2f} | {row['fallen']:.2f} |",
        flush=True,
    )
    return row


if __name__ == "__main__":
    main()
