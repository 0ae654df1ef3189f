"""What PEBBLE's parts cost on this machine (issue 13): SAC's speed, what limits it, relabelling.

Three measurements, one after the other in one process and then as runs:

1. **Where SAC's time goes**, per env step of SB3's SAC with the task's preset (one gradient step
   per env step, batch 256, 256×256 networks): the env step, r̂ for it (PEBBLE's 3×128 tanh
   reward model, the fused NumPy path) and the gradient step, each timed alone.
2. **Relabelling cost**: one relabel of a replay buffer of N transitions with that r̂, for
   N = 10⁴, 10⁵ and 10⁶ (random transitions of the task's shapes).
3. With ``--runs``: ``rlhp train`` on the true reward and with ``--method pebble`` at the same
   steps (``--sync``), their env steps/s and the relabels' cost as the run measured them.

Prints and writes ``--out/pebble.json``:

    python benchmarks/pebble.py --env HalfCheetah-v5 --runs --steps 30000 --labels 100
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from common import machine, train
from rlhp.agents.factory import make_agent
from rlhp.config import TrainConfig
from rlhp.loop.consumers import relabel_buffer
from rlhp.reward import make_reward_model

REPEATS = 200


def per_step_costs(env_id: str) -> dict:
    cfg = TrainConfig.for_env(env_id, method="pebble")
    preset = cfg.preset()
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([preset.make_env])
    agent = make_agent("sac", venv, preset, seed=0, device="cpu")
    model = make_reward_model(venv.observation_space, venv.action_space, cfg.fit, seed=0)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    act = np.array([venv.action_space.sample()])
    model.update_normalization(
        rng.normal(size=(100, obs.shape[1])), rng.normal(size=(100, act.shape[1]))
    )
    started = time.perf_counter()
    for _ in range(REPEATS):
        obs, *_ = venv.step(act)
    env_ms = (time.perf_counter() - started) / REPEATS * 1e3
    started = time.perf_counter()
    for _ in range(REPEATS):
        model.predict(obs, act)
    reward_ms = (time.perf_counter() - started) / REPEATS * 1e3
    agent.learning_starts = 0
    agent.learn(300)  # fill the buffer past one batch
    started = time.perf_counter()
    agent.train(gradient_steps=REPEATS, batch_size=agent.batch_size)
    grad_ms = (time.perf_counter() - started) / REPEATS * 1e3
    venv.close()
    total = env_ms + reward_ms + grad_ms
    return {
        "env_step_ms": round(env_ms, 3),
        "reward_ms": round(reward_ms, 3),
        "gradient_step_ms": round(grad_ms, 3),
        "bound_steps_per_second": round(1e3 / total, 1),
        "gradient_share": round(grad_ms / total, 3),
        "torch_threads": torch.get_num_threads(),
        "gradient_step_ms_by_net": gradient_step_by_net(env_id),
    }


def gradient_step_by_net(env_id: str) -> dict[str, float]:
    """One SAC gradient step's time for smaller networks and batches: does the arithmetic
    limit it, or the per-step work of the update around it?"""
    from stable_baselines3 import SAC

    env = gym.make(env_id)
    out = {}
    for arch, batch in (((256, 256), 256), ((256, 256), 64), ((64, 64), 256), ((64, 64), 64)):
        kwargs = {"net_arch": list(arch)}
        agent = SAC("MlpPolicy", env, learning_starts=0, batch_size=batch, seed=0,
                    policy_kwargs=kwargs, device="cpu")  # fmt: skip
        agent.learn(300)
        started = time.perf_counter()
        agent.train(gradient_steps=REPEATS // 2, batch_size=batch)
        ms = (time.perf_counter() - started) / (REPEATS // 2) * 1e3
        out[f"{arch[0]}x{arch[1]}, batch {batch}"] = round(ms, 2)
    env.close()
    return out


def relabel_costs(env_id: str, sizes: list[int]) -> list[dict]:
    from stable_baselines3 import SAC

    cfg = TrainConfig.for_env(env_id, method="pebble")
    env = gym.make(env_id)
    model = make_reward_model(env.observation_space, env.action_space, cfg.fit, seed=0)
    rng = np.random.default_rng(0)
    d_obs, d_act = env.observation_space.shape[0], env.action_space.shape[0]
    model.update_normalization(rng.normal(size=(100, d_obs)), rng.normal(size=(100, d_act)))
    out = []
    for n in sizes:
        agent = SAC("MlpPolicy", env, buffer_size=n, learning_starts=n, device="cpu")
        buf = agent.replay_buffer
        buf.observations[:] = rng.normal(size=buf.observations.shape).astype(np.float32)
        buf.actions[:] = rng.uniform(-1, 1, size=buf.actions.shape).astype(np.float32)
        buf.full = True
        started = time.perf_counter()
        relabel_buffer(agent, model)
        seconds = time.perf_counter() - started
        out.append({"transitions": n, "seconds": round(seconds, 4), "us_per_transition":
                    round(seconds / n * 1e6, 3)})  # fmt: skip
        print(f"relabel {n:>9,} transitions: {seconds:.3f} s", flush=True)
        del agent
    env.close()
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--runs", action="store_true", help="also time true-reward and pebble runs")
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--labels", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    p.add_argument("--out", default="runs/pebble-compute")
    args = p.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result: dict = {"machine": machine(), "env": args.env, "date": time.strftime("%Y-%m-%d")}
    result["per_step"] = per_step_costs(args.env)
    print(json.dumps(result["per_step"]), flush=True)
    result["relabel"] = relabel_costs(args.env, args.sizes)
    if args.runs:
        base = ["--env", args.env, "--steps", str(args.steps), "--labels", str(args.labels),
                "--seed", str(args.seed), "--sync", "--eval-every", str(args.steps)]  # fmt: skip
        runs = {}
        for name, extra in (
            ("sac-true", ["--algo", "sac", "--reward", "true"]),
            ("pebble", ["--method", "pebble"]),
        ):
            run_dir = out / f"{args.env}-{name}-s{args.seed}"
            if run_dir.exists():
                raise SystemExit(f"{run_dir} exists; choose another --out")
            s = train([*base, *extra], run_dir).summary
            runs[name] = {k: s.get(k) for k in (
                "env_steps", "env_steps_per_second", "wall_seconds", "true_return",
                "relabels", "relabel_seconds_mean", "relabel_seconds_total", "labels_used")}  # fmt: skip
            print(name, json.dumps(runs[name]), flush=True)
        result["runs"] = runs
        result["steps_per_second_ratio"] = round(
            runs["pebble"]["env_steps_per_second"] / runs["sac-true"]["env_steps_per_second"], 3
        )
    (out / "pebble.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
