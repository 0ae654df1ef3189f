"""Learned-reward runs on games, without the learned reward: what the setting itself allows.

    python benchmarks/reward_controls.py --env MinAtar/SpaceInvaders-v1 --pay living --seed 0
    python benchmarks/reward_controls.py --env MinAtar/SpaceInvaders-v1 --pay label --seed 0

Two controls for a game's learned-reward runs, each the preset's agent with no labels and no r̂:

* ``--pay living`` (the control for ``--show-game-ends``): each game is an episode, as the
  true-reward baseline plays it, and the reward is ``--reward-per-step`` for every step alive,
  nothing else. With ``--show-game-ends`` a learned-reward agent sees a game's end, and the end
  is itself information about the reward (losing stops every later reward) that the labels did
  not give; what this agent scores is what the end alone teaches. Where staying alive needs the
  score (SpaceInvaders' aliens end the game when they land) that can be a lot.
* ``--pay label``: the paper's endless play (no game end reaches the agent), paid exactly what
  synthetic teachers judge (the score, and the end penalty for a lost game): what r̂'s agent
  would get were r̂ the teacher's reward itself. (Not a bound: a learned r̂ is normalised and
  squeezes the penalty, and on MinAtar's Breakout its agents beat this one.)

Evaluations: ``--eval-episodes`` games every ``--eval-every`` steps (seeded as a run's,
:func:`rlhp.core.rng.eval_seed`), then the final policy on ``--final-episodes`` games from
seed ``--final-seed`` (``benchmarks/eval_policy.py``'s default: the same games as the runs it
evaluates), both sampled as the MinAtar presets evaluate. Writes the curve with ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from common import evaluating_callback, machine, write_result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="MinAtar/SpaceInvaders-v1")
    parser.add_argument("--steps", type=int, default=500_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--pay", choices=("living", "label"), default="living")
    parser.add_argument("--reward-per-step", type=float, default=0.1, help="--pay living")
    parser.add_argument(
        "--end-penalty", type=float, default=None, help="--pay label (default: the preset's)"
    )
    parser.add_argument("--eval-every", type=int, default=100_000)
    parser.add_argument("--eval-episodes", type=int, default=8)
    parser.add_argument("--final-episodes", type=int, default=30)
    parser.add_argument("--final-seed", type=int, default=777_000)
    parser.add_argument("--out", type=Path, default=None, help="write the curve as JSON here")
    args = parser.parse_args()

    import torch
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs

    from rlhp.agents.factory import make_agent
    from rlhp.config import TrainConfig
    from rlhp.envs.reward_wrapper import LearnedRewardVecEnv
    from rlhp.loop.evaluation import evaluate

    class LabelReward(VecEnvWrapper):
        """Endless play (the env's own dones) paid ``info["label_reward"]``."""

        def reset(self) -> VecEnvObs:
            return self.venv.reset()

        def step_wait(self):
            obs, _, dones, infos = self.venv.step_wait()
            paid = [info.get("label_reward", info["true_reward"]) for info in infos]
            return obs, np.asarray(paid, dtype=np.float32), dones, infos

    cfg = TrainConfig.for_env(
        args.env, algo=args.algo, show_game_ends=True, end_penalty=args.end_penalty
    )
    preset = cfg.preset()  # refuses an env without endless play, as the option does
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)

    base = DummyVecEnv([lambda: Monitor(preset.make_env()) for _ in range(preset.n_envs)])
    base.seed(args.seed)
    venv: VecEnv
    if args.pay == "living":

        def living(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
            return np.full(len(obs), args.reward_per_step, dtype=np.float32)

        venv = LearnedRewardVecEnv(base, living, preset.segment_steps, show_game_ends=True)
    else:
        venv = LabelReward(base)
    agent = make_agent(cfg.algo, venv, preset, args.seed)

    def policy(obs: np.ndarray) -> np.ndarray:
        return agent.predict(obs, deterministic=cfg.eval_deterministic)[0]

    curve: list[dict[str, float]] = []
    start = time.perf_counter()
    evaluating = evaluating_callback(
        preset, policy, args.eval_episodes, args.seed, args.eval_every, curve
    )

    paid = f"{args.reward_per_step} a step alive" if args.pay == "living" else "the label reward"
    print(f"{cfg.algo} on {args.env}, seed {args.seed}: {paid}")
    agent.learn(args.steps, callback=evaluating)
    final = evaluate(preset, policy, args.final_episodes, args.final_seed)
    print(f"final policy, {args.final_episodes} games: {np.mean(final):.2f}")
    result = {
        "command": "python benchmarks/reward_controls.py "
        f"--env {args.env} --steps {args.steps} --seed {args.seed} --pay {args.pay}"
        + (f" --reward-per-step {args.reward_per_step}" if args.pay == "living" else "")
        + (f" --end-penalty {args.end_penalty:g}" if args.end_penalty is not None else ""),
        "pay": args.pay,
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
    write_result(args.out, result)


if __name__ == "__main__":
    main()
