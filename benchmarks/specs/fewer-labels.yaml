# Issue 13: labels to reach 0.9 of the true-reward baseline at equal steps, the paper's method
# (PPO) against PEBBLE's (SAC with relabelling, state-entropy pre-training, 50-step segments),
# budgets 100 / 200 / 350 / 700, 3 seeds, each method beside its own agent on the true reward.
# 2 tasks × (2 baselines × 3 + 2 methods × 4 budgets × 3) = 60 cells. HalfCheetah's `true` and
# `full` 700-label cells are those of laptop-ablations.yaml (same steps and args): give both
# specs the same --out and they run once.
#   rlhp sweep benchmarks/specs/fewer-labels.yaml --out runs/ablations --workers 2
#   rlhp report runs/ablations/HalfCheetah-v5 runs/ablations/Hopper-v5 --out docs/img/fewer-labels
# SAC does a gradient step per env step: its cells take ~4× a PPO cell's time on a CPU core
# (benchmarks/pebble.py measures why); the grid is a job for several sessions or a Ray cluster.
name: fewer-labels
description: paper (PPO) vs PEBBLE (SAC) at 100-700 labels, HalfCheetah and Hopper, 3 seeds
envs:
  HalfCheetah-v5: {steps: 150000}
  # PPO, as when these cells were run and reported: Hopper's preset trains with TRPO since
  # 2026-12-17 (hopper-trpo.yaml).
  Hopper-v5: {steps: 150000, args: {algo: ppo}}
labels: [100, 200, 350, 700]
seeds: 3
variants:
  - true
  - {name: true-sac, args: {reward: true, algo: sac}}
  - {name: full, args: {initial-labels: 25%}}   # the paper's, as when run (HalfCheetah's preset has 50% since 2026-12-20)
  - {name: method-pebble, args: {method: pebble, algo: sac}}  # sac over the env's ppo
args: {sync: true, eval-every: 25000}
