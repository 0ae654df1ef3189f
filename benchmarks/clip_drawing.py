"""How fast the labelling page draws clips: one thread against worker processes.

For each task, the same segments (random actions from the env's own reset) are drawn from
nothing (an empty clip folder) by a :class:`~rlhp.web.clips.ClipRenderer` with ``processes`` =
0 (one thread of this process, as before worker processes), 1 and 2, all submitted at once as
render-ahead submits them; and, for an env that can draw at the clip's size (Pendulum), by one
thread that draws at the env's own size and scales each frame down, as the page did before. Measured: clips a second over the batch (the workers' start-up
excluded: each renderer draws one clip first), and the time of one clip alone.

    python benchmarks/clip_drawing.py --clips 24 --out benchmarks/results/clip-drawing.json
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from common import machine, write_result
from rlhp.core.segments import Segment
from rlhp.envs.presets import get_preset
from rlhp.envs.wrappers import physics_state
from rlhp.web import clips
from rlhp.web.clips import ClipRenderer


def segments(env_id: str, n: int, first_id: int = 1) -> list[Segment]:
    """``n`` segments of the task's length, random actions, simulator states kept."""
    preset = get_preset(env_id)
    env = preset.make_env()
    env.action_space.seed(0)
    out = []
    for k in range(n):
        obs, _ = env.reset(seed=k)
        rows, actions, states = [], [], []
        for _ in range(preset.segment_steps):
            states.append(physics_state(env))
            action = env.action_space.sample()
            rows.append(obs)
            actions.append(action)
            obs, *_ = env.step(action)
        steps = len(rows)
        out.append(Segment(np.array(rows), np.array(actions), np.zeros(steps, np.float32),
                           np.array(states), 0, first_id + k))  # fmt: skip
    env.close()
    return out


def draw(env_id: str, batch: list[Segment], warm: Segment, processes: int) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        renderer = ClipRenderer(folder, env_id, processes=processes)
        try:
            started = time.perf_counter()
            renderer.clip(warm)  # the workers started and their simulators made
            first = time.perf_counter() - started
            started = time.perf_counter()
            jobs = [renderer.submit(s) for s in batch]
            for job in jobs:
                job.result(timeout=600)
            seconds = time.perf_counter() - started
        finally:
            renderer.close()
    return {
        "processes": processes,
        "clips": len(batch),
        "seconds": round(seconds, 2),
        "clips_per_second": round(len(batch) / seconds, 2),
        "ms_per_clip": round(1000 * seconds / len(batch), 1),
        "first_clip_seconds": round(first, 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", nargs="+", default=["Pendulum-v1", "HalfCheetah-v5"])
    ap.add_argument("--clips", type=int, default=24)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    rows = []
    for env_id in args.envs:
        made = segments(env_id, args.clips + 1)
        for processes in (0, 1, 2):
            row = {"env": env_id, **draw(env_id, made[1:], made[0], processes)}
            rows.append(row)
            print(row, flush=True)
        if env_id == "Pendulum-v1":
            at_size, clips.draw_at_size = clips.draw_at_size, lambda *_: None
            try:
                row = {"env": env_id, "scaled": True, **draw(env_id, made[1:], made[0], 0)}
            finally:
                clips.draw_at_size = at_size
            rows.append(row)
            print(row, flush=True)
    for env_id in args.envs:
        mine = {r["processes"]: r for r in rows if r["env"] == env_id and "scaled" not in r}
        mine[2]["speedup_over_one_thread"] = round(
            mine[2]["clips_per_second"] / mine[0]["clips_per_second"], 2
        )
    write_result(args.out, {
        "benchmark": "clip_drawing",
        "command": "python benchmarks/clip_drawing.py " + f"--clips {args.clips}",
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "rows": rows,
    })  # fmt: skip


if __name__ == "__main__":
    main()
