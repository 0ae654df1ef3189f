"""Is a learned-reward run's failure the reward's or the way it changed? A fresh agent trained on
the run's final r̂, held fixed from the first step.

    python benchmarks/frozen_reward.py runs/swimmer5/Swimmer-v5/labels700-full-s2 --reward-version 1

A run's agent learns on an r̂ that changes while it learns: fitted first on the random policy's
clips, then refitted as labels come. Where such a run settles into a poor behaviour while its
final r̂ ranks the better behaviour higher (``benchmarks/cross_reward.py``), two causes are left:
the final r̂ itself is harder to climb than the true reward (its shape), or the early r̂ led the
agent into a behaviour it did not leave (the path). This trains the run's algorithm, with the
preset's values, the run's seed and normalisation, on the run's newest r̂ alone (no labels, no
refits), or on one of its earlier versions (``--reward-version``), and prints its true return at
each evaluation. A run that reaches the better behaviour here points at the path; one that
settles as the original did, at the shape.

Evaluations use the run's own scheme (``rlhp.core.rng.eval_seed``): ``--eval-episodes``
episodes seeded ``seed + 100,000 + 1,000 k`` at evaluation k (0 for the first), the run's
deterministic or sampled actions.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from common import evaluating_callback, learned_reward_venv, machine, write_result
from cross_reward import reward_versions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a learned-reward run directory")
    parser.add_argument("--steps", type=int, default=None, help="env steps (default: the run's)")
    parser.add_argument("--seed", type=int, default=None, help="default: the run's seed")
    parser.add_argument("--eval-every", type=int, default=25_000)
    parser.add_argument("--eval-episodes", type=int, default=None, help="default: the run's")
    parser.add_argument(
        "--reward-version",
        default="last",
        help="which of the run's saved reward versions: a number, or last (default)",
    )
    parser.add_argument("--out", type=Path, default=None, help="write the curve as JSON here")
    args = parser.parse_args()

    import torch
    from stable_baselines3.common.vec_env import VecEnv, VecNormalize

    from rlhp.agents.factory import make_agent
    from rlhp.readers.api import latest_reward_path, open_run

    _, cfg = open_run(args.run)
    if cfg.reward != "learned":
        raise SystemExit(f"error: {args.run} is a true-reward run; it has no r̂ to hold fixed")
    preset = cfg.preset()
    steps = args.steps or cfg.steps
    seed = cfg.seed if args.seed is None else args.seed
    episodes = args.eval_episodes or cfg.eval_episodes
    model_path = reward_versions(args.run, args.reward_version)[0] or latest_reward_path(args.run)
    torch.set_num_threads(1)
    torch.manual_seed(seed)

    base = learned_reward_venv(preset, args.run, model_path)
    base.seed(seed)
    venv: VecEnv = base
    if preset.normalize_for(cfg.algo):
        gamma = preset.algo_kwargs.get(cfg.algo, {}).get("gamma", 0.99)
        venv = VecNormalize(base, gamma=gamma)
    agent = make_agent(cfg.algo, venv, preset, seed)

    def policy(obs: np.ndarray) -> np.ndarray:
        seen = venv.normalize_obs(obs) if isinstance(venv, VecNormalize) else obs
        return agent.predict(seen, deterministic=cfg.eval_deterministic)[0]

    curve: list[dict[str, float]] = []
    evaluating = evaluating_callback(preset, policy, episodes, seed, args.eval_every, curve)

    print(f"{cfg.algo} on {cfg.env_id}, seed {seed}, r̂ fixed: {model_path}")
    agent.learn(steps, callback=evaluating)
    result = {
        "run": str(args.run),
        "reward_model": str(model_path),
        "algo": cfg.algo,
        "seed": seed,
        "steps": steps,
        "curve": curve,
        "machine": machine(),
    }
    write_result(args.out, result)


if __name__ == "__main__":
    main()
