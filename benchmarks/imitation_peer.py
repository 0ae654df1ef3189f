"""Run one task and label budget with the ``imitation`` library's preference comparisons.

The peer comparison of issue 5: the same task, step budget, label budget and seed as an rlhp run,
trained by ``imitation.algorithms.preference_comparisons`` (HumanCompatibleAI, version 1.0.1), and
written as a run directory with the fields of rlhp's ``summary.json`` and ``evaluations.csv``, so
``rlhp report`` puts it in the same figure and table as variant ``imitation``.

imitation is not a dependency of rlhp: it pins ``gymnasium~=0.29`` and ``stable-baselines3~=2.2.1``
while rlhp needs gymnasium 1.x. This script therefore has two halves:

* the **driver** (run it with rlhp's Python) reads the rlhp env preset of the task — horizon,
  env kwargs that remove the control cost and the termination, segment length, action penalty,
  the tuned PPO hyperparameters — writes them to a JSON job, creates the imitation virtualenv if
  needed and runs the worker in it;
* the **worker** (``--worker JOB.json``, run by the driver in the imitation venv) imports only
  gymnasium 0.29, SB3 2.2.1, torch and imitation, never rlhp. It rebuilds the same env from the
  job's data with its own small fixed-horizon wrapper.

Known differences, all forced by imitation's pins or API:

* gymnasium 0.29 has the MuJoCo ``-v4`` tasks, not ``-v5``: ``HalfCheetah-v5`` runs as
  ``HalfCheetah-v4`` with the same kwargs (a kwarg that v4 does not take is an error, e.g.
  Reacher's ``reward_control_weight``). The v5 changes are small bug fixes (see Gymnasium's
  MuJoCo changelog) but the numbers are not bit-for-bit the same task. One of them matters under
  a fixed horizon: v4's pendulums pay the healthy reward even after the pole fell, so the worker
  subtracts it on the steps where the task reports its termination (v5's reward).
* imitation's loop trains the agent ``num_iterations + 1`` times ``total_timesteps //
  num_iterations`` steps (it overshoots its budget by one iteration); the worker passes a smaller
  ``total_timesteps`` so the agent's training steps match the budget, and counts every env step
  (including imitation's extra sampling steps) in ``env_steps``.
* The reward net is imitation's ``BasicRewardNet`` (2×64 ReLU on obs and action, running input
  normalisation) with normalised output, one network (no ensemble), random fragment pairs
  (no disagreement selection), a noiseless synthetic teacher (``temperature=0``) and the paper's
  10% random-answer term (``noise_prob=0.1``). Observations are not normalised for the agent.
* ``reward_val_accuracy`` is null: imitation reports the accuracy on its training set only
  (written as ``reward_train_accuracy``).

Usage (from the repository root, with rlhp's venv active)::

    python benchmarks/imitation_peer.py --env InvertedPendulum-v5 --steps 30000 --labels 700 \\
        --seed 0 --run-dir runs/laptop/InvertedPendulum-v5/labels700-imitation-s0
    rlhp report runs/laptop
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

# gymnasium 1.0 fixed the -v5 pendulums to pay their healthy reward only while healthy; the -v4
# tasks pay it on every step, which makes a fixed-horizon pendulum's true return constant. The
# worker takes it back on the steps where the task reports its termination (the v5 reward).
V4_HEALTHY_REWARD_ON_TERMINATION = {"InvertedPendulum-v5": 1.0, "InvertedDoublePendulum-v5": 10.0}
# mujoco is pinned because the newest MuJoCo (4.0.1, what pip picks unpinned) rejects the -v4 XML
# files of gymnasium 0.29 (Swimmer's `<option collision=...>`); gymnasium 0.29 sets no upper bound.
IMITATION_REQUIREMENTS = [
    "torch==2.13.0",
    "imitation==1.0.1",
    "gymnasium[mujoco]~=0.29.1",
    "mujoco==2.3.7",
]
DEFAULT_VENV = Path(__file__).resolve().parent.parent / ".venv-imitation"
EVAL_HEADER = ["env_steps", "labels_used", "true_return_mean", "true_return_std", "wall_seconds"]


# ----------------------------------------------------------------------------------------------
# Driver: runs with rlhp installed.


def ensure_venv(venv: Path) -> Path:
    """Create the imitation virtualenv at ``venv`` unless it exists; return its Python."""
    python = venv / "bin" / "python"
    if python.exists():
        return python
    print(f"creating {venv} with {' '.join(IMITATION_REQUIREMENTS)} (a few minutes)", flush=True)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    # Keep the venv out of git without touching the repository's .gitignore.
    (venv / ".gitignore").write_text("*\n")
    subprocess.run([str(python), "-m", "pip", "install", *IMITATION_REQUIREMENTS], check=True)
    return python


def peer_env_id(env_id: str) -> str:
    """The id gymnasium 0.29 knows for the task: MuJoCo ``-v5`` becomes ``-v4``."""
    return env_id[: -len("-v5")] + "-v4" if env_id.endswith("-v5") else env_id


def build_job(args: argparse.Namespace) -> dict[str, Any]:
    """The task as rlhp's preset sets it up, as plain JSON data for the worker."""
    from rlhp.envs.presets import get_preset

    preset = get_preset(args.env)
    return {
        "env": args.env,
        "peer_env_id": peer_env_id(args.env),
        "env_kwargs": preset.env_kwargs,
        "horizon": preset.horizon,
        "action_penalty": preset.action_penalty,
        "healthy_reward_on_termination": V4_HEALTHY_REWARD_ON_TERMINATION.get(args.env, 0.0),
        "segment_steps": args.segment_steps or preset.segment_steps,
        "n_envs": preset.n_envs,
        "ppo_kwargs": preset.algo_kwargs.get("ppo", {}),
        "steps": args.steps,
        "labels": args.labels,
        "seed": args.seed,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "final_eval_episodes": args.final_eval_episodes,
        "initial_label_fraction": 0.25,
        "run_dir": str(Path(args.run_dir).resolve()),
    }


def drive(args: argparse.Namespace) -> int:
    run_dir = Path(args.run_dir)
    if (run_dir / "summary.json").exists():
        print(f"{run_dir} already finished; skipping")
        return 0
    python = ensure_venv(Path(args.venv))
    run_dir.mkdir(parents=True, exist_ok=True)
    job = build_job(args)
    job_path = run_dir / "peer-job.json"
    job_path.write_text(json.dumps(job, indent=2))
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    # The worker must not see rlhp's site-packages.
    env.pop("PYTHONPATH", None)
    env.pop("VIRTUAL_ENV", None)
    return subprocess.run([str(python), __file__, "--worker", str(job_path)], env=env).returncode


# ----------------------------------------------------------------------------------------------
# Worker: runs in the imitation venv; imports nothing from rlhp.


def work(job_path: str) -> int:
    import gymnasium as gym
    import numpy as np
    import torch as th
    from imitation.algorithms import preference_comparisons as pc
    from imitation.rewards.reward_nets import BasicRewardNet, NormalizedRewardNet
    from imitation.util.networks import RunningNorm
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

    th.set_num_threads(1)
    job = json.loads(Path(job_path).read_text())
    run_dir = Path(job["run_dir"])
    horizon = int(job["horizon"])

    class FixedHorizon(gym.Wrapper):
        """Episodes of exactly ``horizon`` steps, the task's termination hidden (paper A.1)."""

        def __init__(self, env: gym.Env) -> None:
            super().__init__(env)
            self._t = 0

        def reset(self, **kwargs: Any):
            self._t = 0
            return self.env.reset(**kwargs)

        def step(self, action):
            obs, reward, terminated, _, info = self.env.step(action)
            self._t += 1
            reward = float(reward) + job["action_penalty"] * float(np.sum(np.square(action)))
            if terminated:
                reward -= job["healthy_reward_on_termination"]
            return obs, reward, False, self._t >= horizon, info

    def make_env() -> gym.Env:
        try:
            env = gym.make(
                job["peer_env_id"],
                max_episode_steps=horizon + 1,
                disable_env_checker=True,
                **job["env_kwargs"],
            )
        except TypeError as exc:
            raise SystemExit(
                f"imitation_peer: {job['peer_env_id']} (gymnasium 0.29) does not take the "
                f"rlhp preset's env kwargs {job['env_kwargs']}: {exc}"
            ) from None
        return FixedHorizon(env)

    class StepCounter(VecEnvWrapper):
        """Counts every env step, including those imitation takes only to sample fragments."""

        def __init__(self, venv):
            super().__init__(venv)
            self.steps = 0

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            self.steps += self.num_envs
            return self.venv.step_wait()

    seed = int(job["seed"])
    rng = np.random.default_rng(seed)
    th.manual_seed(seed)
    venv = StepCounter(DummyVecEnv([make_env for _ in range(int(job["n_envs"]))]))
    venv.seed(seed)
    eval_env = make_env()

    ppo_kwargs = dict(job["ppo_kwargs"])
    policy_kwargs = dict(ppo_kwargs.pop("policy_kwargs", {}))
    if isinstance(policy_kwargs.get("activation_fn"), str):
        policy_kwargs["activation_fn"] = {"relu": th.nn.ReLU, "tanh": th.nn.Tanh}[
            policy_kwargs["activation_fn"]
        ]
    agent = PPO("MlpPolicy", venv, seed=seed, policy_kwargs=policy_kwargs, **ppo_kwargs)

    reward_net = NormalizedRewardNet(
        BasicRewardNet(
            venv.observation_space,
            venv.action_space,
            hid_sizes=(64, 64),
            normalize_input_layer=RunningNorm,
        ),
        normalize_output_layer=RunningNorm,
    )
    trainer = pc.AgentTrainer(
        algorithm=agent, reward_fn=reward_net, venv=venv, exploration_frac=0.0, rng=rng
    )
    steps, eval_every = int(job["steps"]), int(job["eval_every"])
    iterations = max(2, round(steps / eval_every))
    comparisons = pc.PreferenceComparisons(
        trainer,
        reward_net,
        num_iterations=iterations,
        fragmenter=pc.RandomFragmenter(warning_threshold=0, rng=rng),
        preference_gatherer=pc.SyntheticGatherer(temperature=0, rng=rng),
        reward_trainer=pc.BasicRewardTrainer(
            preference_model=pc.PreferenceModel(reward_net, noise_prob=0.1),
            loss=pc.CrossEntropyRewardLoss(),
            epochs=3,
            rng=rng,
        ),
        fragment_length=int(job["segment_steps"]),
        transition_oversampling=1,
        initial_comparison_frac=float(job["initial_label_fraction"]),
        allow_variable_horizon=False,
        query_schedule="hyperbolic",
    )

    def evaluate(episodes: int, random: bool = False) -> tuple[list[float], list[tuple]]:
        returns, transitions = [], []
        for ep in range(episodes):
            obs, _ = eval_env.reset(seed=seed * 1000 + 10_000 + ep)
            total, done = 0.0, False
            while not done:
                if random:
                    action = eval_env.action_space.sample()
                else:
                    action, _ = agent.predict(obs, deterministic=True)
                next_obs, reward, terminated, truncated, _ = eval_env.step(action)
                transitions.append((obs, action, next_obs, reward))
                total += reward
                obs, done = next_obs, terminated or truncated
            returns.append(total)
        return returns, transitions

    start = time.perf_counter()
    eval_env.action_space.seed(seed)
    random_return = float(np.mean(evaluate(int(job["eval_episodes"]), random=True)[0]))
    rows: list[list[Any]] = []

    def record(returns: list[float]) -> None:
        rows.append(
            [
                venv.steps,
                len(comparisons.dataset),
                float(np.mean(returns)),
                float(np.std(returns)),
                round(time.perf_counter() - start, 2),
            ]
        )
        with (run_dir / "evaluations.csv").open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(EVAL_HEADER)
            writer.writerows(rows)

    record(evaluate(int(job["eval_episodes"]))[0])

    def after_iteration(iteration: int) -> None:
        if iteration < iterations:  # the last one is followed by the final evaluation
            record(evaluate(int(job["eval_episodes"]))[0])

    # imitation trains num_iterations + 1 rounds of total_timesteps // num_iterations steps;
    # ask for less so that the agent's training steps match the budget.
    metrics = comparisons.train(
        total_timesteps=steps * iterations // (iterations + 1),
        total_comparisons=int(job["labels"]),
        callback=after_iteration,
    )
    final_returns, transitions = evaluate(int(job["final_eval_episodes"]))
    record(final_returns)
    obs, acts, next_obs, true_r = (np.array(x) for x in zip(*transitions, strict=True))
    predicted = reward_net.predict_processed(
        obs, acts, next_obs, np.zeros(len(obs), dtype=bool), update_stats=False
    )
    wall = time.perf_counter() - start
    summary = {
        "env": job["env"],
        "peer_env_id": job["peer_env_id"],
        "variant": "imitation",
        "algo": "ppo",
        "reward": "learned",
        "seed": seed,
        "teacher": "oracle",
        "selection": "random",
        "ablation": None,
        "labels_budget": int(job["labels"]),
        "env_steps": int(venv.steps),
        "agent_steps": int(agent.num_timesteps),
        "labels_used": len(comparisons.dataset),
        "true_return": float(np.mean(final_returns)),
        "random_return": random_return,
        "wall_seconds": wall,
        "env_steps_per_second": venv.steps / wall,
        "reward_val_accuracy": None,
        "reward_train_accuracy": _float_or_none(metrics.get("reward_accuracy")),
        "reward_true_correlation": float(np.corrcoef(predicted, true_r)[0, 1]),
        "library": "imitation 1.0.1",
    }
    cell = {
        "env_id": job["env"],
        "variant": "imitation",
        "labels": int(job["labels"]),
        "seed": seed,
        "steps": steps,
    }
    (run_dir / "config.json").write_text(json.dumps(job, indent=2))
    (run_dir / "cell.json").write_text(json.dumps(cell, indent=2))
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(
        f"done: {job['env']} imitation, {venv.steps} env steps, {summary['labels_used']} labels, "
        f"true return {summary['true_return']:.1f} (random {random_return:.1f})"
    )
    return 0


def _float_or_none(x: Any) -> float | None:
    return None if x is None else float(x)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--worker", metavar="JOB", help=argparse.SUPPRESS)
    p.add_argument("--env", default="InvertedPendulum-v5")
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--labels", type=int, default=700)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--run-dir", default=None, help="default: runs/imitation/ENV/labelsN-imitation-sS"
    )
    p.add_argument("--segment-steps", type=int, default=None, help="default: the rlhp preset's")
    p.add_argument("--eval-every", type=int, default=25_000)
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--final-eval-episodes", type=int, default=10)
    p.add_argument("--venv", default=str(DEFAULT_VENV), help="imitation virtualenv")
    p.add_argument("--setup-only", action="store_true", help="create the venv and stop")
    args = p.parse_args(argv)
    if args.worker:
        return work(args.worker)
    if args.setup_only:
        ensure_venv(Path(args.venv))
        return 0
    if args.run_dir is None:
        args.run_dir = f"runs/imitation/{args.env}/labels{args.labels}-imitation-s{args.seed}"
    return drive(args)


if __name__ == "__main__":
    sys.exit(main())
