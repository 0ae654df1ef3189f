"""Peak memory and time of one reward-model fitting step on Atari frames, whole minibatch vs
micro-batches (``RewardFitConfig.micro_batch``), each in a fresh process.

The paper's CNN (3 members) on Pong's observations (4 stacked 84×84 uint8 frames), 25-step
segments, the paper's minibatch of 64 pairs; the frames are random (memory and time do not
depend on what they show). Peak RSS is the process's ``ru_maxrss``; "before" is after the data
and the model are built, so the difference is what the step itself holds.

    python benchmarks/fit_memory.py --micro 0 16 8
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def one(micro: int, pairs: int, batch: int, env_id: str) -> dict:
    import numpy as np
    import torch

    from rlhp.core.segments import Segment
    from rlhp.envs.presets import get_preset
    from rlhp.reward import PreferenceData, make_reward_model
    from rlhp.reward.config import RewardFitConfig

    torch.set_num_threads(1)
    env = get_preset(env_id).make_env()
    shape, length = env.observation_space.shape, 25
    rng = np.random.default_rng(0)
    segs = [
        Segment(
            rng.integers(0, 256, (length, *shape), dtype=np.uint8),
            rng.integers(0, env.action_space.n, length),
            rng.normal(size=length).astype(np.float32),
        )
        for _ in range(2 * pairs)
    ]
    data = PreferenceData.build(
        [(segs[2 * q], segs[2 * q + 1], float(q % 2), q + 1) for q in range(pairs)], 0.0
    )
    cfg = RewardFitConfig(batch_size=batch, micro_batch=micro or None)
    model = make_reward_model(env.observation_space, env.action_space, cfg, 0.05, seed=0)
    env.close()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    started = time.perf_counter()
    result = model.fit(data, epochs=1, max_steps=2)
    seconds = (time.perf_counter() - started) / result.steps
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"micro_batch": micro or None, "batch": batch, "steps": result.steps,
            "seconds_per_step": round(seconds, 2), "rss_before_mb": round(before),
            "peak_rss_mb": round(peak), "step_mb": round(peak - before)}  # fmt: skip


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--micro", type=int, nargs="+", default=[0, 16, 8],
                   help="pairs per piece; 0: the whole minibatch")  # fmt: skip
    p.add_argument("--pairs", type=int, default=128)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--env", default="ALE/Pong-v5")
    p.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.one is not None:
        print(json.dumps(one(a.one, a.pairs, a.batch, a.env)))
        return 0
    rows = []
    for micro in a.micro:
        cmd = [sys.executable, __file__, "--one", str(micro), "--pairs", str(a.pairs),
               "--batch", str(a.batch), "--env", a.env]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), flush=True)
    print("\n| pairs per piece | peak RSS (MB) | of which the step (MB) | s per step |")
    print("|---|---:|---:|---:|")
    for r in rows:
        print(f"| {r['micro_batch'] or 'whole (' + str(r['batch']) + ')'} | {r['peak_rss_mb']:,} "
              f"| {r['step_mb']:,} | {r['seconds_per_step']} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
