"""How much of a game's score does staying alive buy? An agent paid only for living, no labels.

    python benchmarks/survival_control.py --env MinAtar/SpaceInvaders-v1 --steps 500000 --seed 0

The control for ``--show-game-ends``. With it, a learned-reward agent sees each game's end as
its episode's end, as the true-reward baseline does; but a game's end is itself information
about the reward (losing stops every later reward), which the labels did not give. This trains
the preset's agent with the same episodes on a reward of ``--reward-per-step`` for every step
and nothing else (no labels, no r̂), so what it scores is what the game's end alone teaches.
Where staying alive needs the score (SpaceInvaders' aliens end the game when they land), that
can be a lot; where it does not (Breakout's ball can be kept in play without aiming), little.

Evaluations: ``--eval-episodes`` games every ``--eval-every`` steps (seeded as a run's,
:func:`rlhp.evaluation.eval_seed`), then the final policy on ``--final-episodes`` games from
seed ``--final-seed`` (``benchmarks/eval_policy.py``'s default: the same games as the runs it
evaluates), both sampled as the MinAtar presets evaluate. Writes the curve with ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from common import machine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="MinAtar/SpaceInvaders-v1")
    parser.add_argument("--steps", type=int, default=500_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--reward-per-step", type=float, default=0.1)
    parser.add_argument("--eval-every", type=int, default=100_000)
    parser.add_argument("--eval-episodes", type=int, default=8)
    parser.add_argument("--final-episodes", type=int, default=30)
    parser.add_argument("--final-seed", type=int, default=777_000)
    parser.add_argument("--out", type=Path, default=None, help="write the curve as JSON here")
    args = parser.parse_args()

    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rlhp.agents import make_agent
    from rlhp.config import TrainConfig
    from rlhp.evaluation import eval_seed, evaluate
    from rlhp.reward_wrapper import LearnedRewardVecEnv
    from rlhp.training import run_preset

    cfg = TrainConfig.for_env(args.env, algo=args.algo, show_game_ends=True)
    preset = run_preset(cfg)  # refuses an env without endless play, as the option does
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)

    def living(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return np.full(len(obs), args.reward_per_step, dtype=np.float32)

    base = DummyVecEnv([lambda: Monitor(preset.make_env()) for _ in range(preset.n_envs)])
    base.seed(args.seed)
    venv = LearnedRewardVecEnv(base, living, preset.segment_steps, show_game_ends=True)
    agent = make_agent(cfg.algo, venv, preset, args.seed)

    def policy(obs: np.ndarray) -> np.ndarray:
        return agent.predict(obs, deterministic=cfg.eval_deterministic)[0]

    curve: list[dict[str, float]] = []
    start = time.perf_counter()

    class Evaluate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = args.eval_every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                returns = evaluate(
                    preset, policy, args.eval_episodes, eval_seed(args.seed, len(curve))
                )
                row = {
                    "env_steps": self.num_timesteps,
                    "true_return_mean": float(np.mean(returns)),
                    "wall_seconds": round(time.perf_counter() - start, 1),
                }
                curve.append(row)
                print(f"{row['env_steps']:>9,}  score {row['true_return_mean']:7.2f}", flush=True)
                self.next += args.eval_every
            return True

    print(f"{cfg.algo} on {args.env}, seed {args.seed}: {args.reward_per_step} a step alive")
    agent.learn(args.steps, callback=Evaluate())
    final = evaluate(preset, policy, args.final_episodes, args.final_seed)
    print(f"final policy, {args.final_episodes} games: {np.mean(final):.2f}")
    result = {
        "command": "python benchmarks/survival_control.py "
        f"--env {args.env} --steps {args.steps} --seed {args.seed} "
        f"--reward-per-step {args.reward_per_step}",
        "env": args.env,
        "algo": cfg.algo,
        "seed": args.seed,
        "steps": args.steps,
        "curve": curve,
        "final": {
            "episodes": args.final_episodes,
            "seed": args.final_seed,
            "true_return": float(np.mean(final)),
            "true_return_std": float(np.std(final)),
        },
        "wall_seconds": round(time.perf_counter() - start, 1),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
    }
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
