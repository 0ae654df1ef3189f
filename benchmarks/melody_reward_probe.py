"""How well a reward model learns the melody's taste offline, from judgements of random clips.

Random-policy melodies are cut into segments of SEG steps; PAIRS pairs of them are judged by
the taste oracle; rlhp's reward model (hidden layers HIDDEN) is fitted for EPOCHS passes. Printed:
its accuracy on the held-out third of the pairs, and the correlation of its per-step r̂ with the
taste score on fresh random steps.

    python benchmarks/melody_reward_probe.py --seg 16 --pairs 600 --hidden 64,64 --epochs 200
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
from rlhp.envs import melody as m  # noqa: E402
from rlhp.envs.presets import get_preset  # noqa: E402
from rlhp.reward import PreferenceData, make_reward_model  # noqa: E402
from rlhp.reward.config import RewardFitConfig  # noqa: E402
from segment_helpers import step_segment  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seg", type=int, default=16)
    ap.add_argument("--pairs", type=int, default=600)
    ap.add_argument("--hidden", default="64,64")
    ap.add_argument("--epochs", type=int, default=200)
    args = ap.parse_args()
    env = get_preset(m.ENV_ID).make_env()
    env.action_space.seed(0)
    segments = []
    while len(segments) < 2 * args.pairs:
        env.reset(seed=len(segments))
        for _ in range(m.LENGTH // args.seg):
            segments.append(step_segment(env, args.seg))
    pairs = []
    for k in range(args.pairs):
        left, right = segments[2 * k], segments[2 * k + 1]
        a, b = left.true_rewards.sum(), right.true_rewards.sum()
        pairs.append((left, right, 1.0 if a > b else 0.0 if a < b else 0.5, k))
    hidden = tuple(int(x) for x in args.hidden.split(","))
    cfg = replace(RewardFitConfig(), hidden=hidden)
    model = make_reward_model(env.observation_space, env.action_space, cfg, 1.0, 0)
    data = PreferenceData.build(pairs, 1 / np.e)
    started = time.time()
    model.fit(data, args.epochs)
    obs, actions, scores = [], [], []
    for episode in range(40):
        o, _ = env.reset(seed=10_000 + episode)
        for _ in range(m.LENGTH):
            a = env.action_space.sample()
            obs.append(o)
            actions.append(a)
            o, r, *_ = env.step(a)
            scores.append(r)
    predicted = model.predict(np.array(obs), np.array(actions))
    accuracy = model.accuracy(data, np.flatnonzero(data.is_val))
    print(
        f"segments of {args.seg} steps, {args.pairs} pairs, hidden {hidden}, {args.epochs} "
        f"epochs: held-out accuracy {accuracy:.3f}, per-step correlation "
        f"{np.corrcoef(predicted, scores)[0, 1]:.3f} ({time.time() - started:.0f} s)"
    )


if __name__ == "__main__":
    main()
