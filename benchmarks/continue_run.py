"""Would a finished off-policy run have caught up with more steps? Its agent, trained on.

    python benchmarks/continue_run.py runs/hopper-pebble/Hopper-v5/labels700-pebble-seg25-s3 \\
        --steps 50000 --out benchmarks/results/hopper-pebble-700/continue-700-s3.json

Two learned-reward runs can end far apart at the same step while their reward models rank the
same behaviours alike (``benchmarks/cross_reward.py``): one agent may only be late. This loads
a run's newest checkpoint whole (the policy, its optimisers and entropy coefficient, the replay
buffer as it was relabelled last, the final r̂), and trains the agent ``--steps`` more env steps
on that r̂ held fixed (no labels, no refits; the buffer already holds that r̂, so nothing is
relabelled). It evaluates the loaded policy first, which should reproduce the run's last
evaluation, then every ``--eval-every`` steps, ``--eval-episodes`` episodes seeded as the run's
own evaluations continue (``rlhp.core.rng.eval_seed``, k counted on from the run's).

Only for SAC runs (their replay buffer is in the checkpoint); an on-policy run has nothing to
carry over but its policy.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from common import evaluating_callback, learned_reward_venv, machine, write_result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished learned-reward SAC run directory")
    parser.add_argument("--steps", type=int, default=50_000, help="env steps to train on")
    parser.add_argument("--eval-every", type=int, default=25_000)
    parser.add_argument("--eval-episodes", type=int, default=None, help="default: the run's final")
    parser.add_argument("--out", type=Path, default=None, help="write the curve as JSON here")
    args = parser.parse_args()

    import torch
    from stable_baselines3 import SAC

    from rlhp.loop.checkpoints import Checkpoints
    from rlhp.readers.api import find_checkpoint, latest_reward_path, open_run

    rundir, cfg = open_run(args.run)
    if cfg.reward != "learned" or cfg.algo != "sac":
        raise SystemExit(f"error: {args.run} is not a learned-reward SAC run")
    if args.steps <= 0:
        raise SystemExit(f"error: --steps must be positive, got {args.steps}")
    preset = cfg.preset()
    if preset.normalize_for(cfg.algo):
        raise SystemExit("error: runs under VecNormalize are not supported here")
    ckpt = find_checkpoint(rundir.root, None)
    reward_path = latest_reward_path(rundir.root)
    episodes = args.eval_episodes or cfg.final_eval_episodes
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)

    venv = learned_reward_venv(preset, args.run, reward_path)
    venv.seed(cfg.seed + 1)
    agent = SAC.load(ckpt / Checkpoints.POLICY, env=venv, device="cpu")
    agent.load_replay_buffer(ckpt / Checkpoints.REPLAY)
    start_steps = agent.num_timesteps
    # The run evaluated at eval_every, 2·eval_every, ... as k = 0, 1, ...: the loaded policy's
    # evaluation repeats the run's last one (k of start_steps), the later ones count on.
    first_k = max(0, start_steps // cfg.eval_every - 1)

    def policy(obs: np.ndarray) -> np.ndarray:
        return agent.predict(obs, deterministic=cfg.eval_deterministic)[0]

    curve: list[dict[str, float]] = []
    evaluating = evaluating_callback(
        preset, policy, episodes, cfg.seed, args.eval_every, curve, start_steps, first_k
    )

    print(f"sac on {cfg.env_id}, seed {cfg.seed}, from {ckpt.name}, r̂ fixed: {reward_path}")
    evaluating.record(start_steps)
    agent.learn(args.steps, callback=evaluating, reset_num_timesteps=False)
    result = {
        "run": str(args.run),
        "checkpoint": str(ckpt),
        "seed": cfg.seed,
        "from_steps": start_steps,
        "steps": args.steps,
        "eval_episodes": episodes,
        "curve": curve,
        "machine": machine(),
    }
    write_result(args.out, result)


if __name__ == "__main__":
    main()
